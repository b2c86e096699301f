"""Writes a durian log as a LAMMPS text dump, as LAMMPS would have written
the same run (tests/tests/e2e/lammps_interop.rs), and the non-affine
displacement that the dissertation's appendix-A rule gives on the log's own
frames, for the importer to be checked against.

    python durian_to_dump.py LOG DUMP RULE.npz [--total-velocities] [--shuffle] [--gzip]

The box is LAMMPS's: origin (-L/2, -L/2), tilt xy = the frame's tilt (which
flips where LAMMPS's `fix deform ... flip yes` does), positions wrapped into
it. LAMMPS's affine flow vanishes at the bottom of its box and durian's at
mid-height, so the same motion seen from LAMMPS's frame is durian's plus a
uniform drift: a point of durian's cell at r is at r + (L + strain L) / 2
+ origin, wrapped. With --total-velocities vx gets LAMMPS's streaming
velocity gdot (y - ylo). Atom ids are 1..N in durian's order, written in a
shuffled order with --shuffle (LAMMPS writes atoms in processor order).
This is an implementation independent of durian's importer, in numpy.
"""

import argparse
import gzip

import numpy as np

import durian


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("log")
    ap.add_argument("dump")
    ap.add_argument("rule")
    ap.add_argument("--total-velocities", action="store_true")
    ap.add_argument("--shuffle", action="store_true")
    ap.add_argument("--gzip", action="store_true")
    args = ap.parse_args()
    log = durian.open(args.log)
    run = log.run
    rng = np.random.default_rng(7)
    kinds = np.where(np.asarray(run.radii) > 0.6, 1, 2).tolist()
    out = gzip.open(args.dump, "wt") if args.gzip else open(args.dump, "w")
    prev = None
    u = None
    rule = []
    with out:
        for f in log.frames():
            L = f.lx
            n = len(f.x)
            lo = -0.5 * L
            # The physical point seen from LAMMPS's frame, wrapped into its box.
            x = f.x + 0.5 * (L + f.strain * L) + lo
            y = f.y + 0.5 * L + lo
            k = np.floor((y - lo) / L)
            y = y - k * L
            x = x - k * f.tilt
            f2 = (y - lo) / L
            f1 = (x - lo - f2 * f.tilt) / L
            x = x - np.floor(f1) * L
            vx = np.array(f.vx)
            if args.total_velocities:
                vx = vx + f.shear_rate * (y - lo)
            order = rng.permutation(n) if args.shuffle else np.arange(n)
            step = int(round(f.time / run.dt))
            out.write(f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{n}\n")
            xy = float(f.tilt)
            out.write("ITEM: BOX BOUNDS xy xz yz pp pp pp\n")
            out.write(f"{lo + min(0.0, xy)!r} {lo + L + max(0.0, xy)!r} {xy!r}\n")
            out.write(f"{lo!r} {lo + L!r} 0.0\n-0.5 0.5 0.0\n")
            out.write("ITEM: ATOMS id type x y vx vy\n")
            for i in order:
                out.write(f"{i + 1} {kinds[i]} {float(x[i])!r} {float(y[i])!r} {float(vx[i])!r} {float(f.vy[i])!r}\n")
            # Appendix A on the log's own (durian-frame) positions.
            if prev is None:
                u = np.zeros((2, n))
            else:
                dx = f.x - prev.x
                dy = f.y - prev.y
                kk = np.round(dy / L)
                dy = dy - kk * L
                dx = dx - kk * f.tilt
                dx = dx - L * np.round(dx / L)
                dt = f.time - prev.time
                u[0] += dx - f.shear_rate * dt * (prev.y + 0.5 * dy)
                u[1] += dy
            rule.append(u.copy())
            prev = f
    np.savez(args.rule, u=np.array(rule))


if __name__ == "__main__":
    main()
