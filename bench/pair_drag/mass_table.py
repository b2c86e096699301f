"""The table of bench/pair_drag/mass_scan: pair drag's correlation lengths,
whole stress and flow exponent against the disk mass, from the runs'
digests (the massless runs are studies/thesis-protocol's).

    python3 bench/pair_drag/mass_table.py [DAMPING.md]

Only the standard library: it reads the committed digests."""
import glob, json, math, os, sys

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..')
MASSES = ['0', '1e-3', '1e-2', '1e-1', '1']
SIZES = [1240, 4960]
RATES = ['1e-2', '3e-3', '1e-3', '3e-4', '1e-4']


def digests(mass, n, rate):
    sweep = 'thesis-protocol' if mass == '0' else f'pair-mass-{mass}'
    pattern = f'{ROOT}/studies/runs/{sweep}/pair-n{n}-g{rate}-s[12]/digest.json'
    return [json.load(open(p)) for p in sorted(glob.glob(pattern))]


def num(v):
    """A digest's number: NaN is written as a string, or missing as null."""
    try:
        return float(v)
    except (TypeError, ValueError):
        return float('nan')


def mean_err(values):
    """The mean of the seeds and its standard error (half their spread for two);
    seeds without a value (xi with no minimum in the half box) left out."""
    values = [num(v) for v in values if num(v) == num(v)]
    if not values:
        return float('nan'), float('nan')
    m = sum(values) / len(values)
    if len(values) < 2:
        return m, float('nan')
    var = sum((v - m) ** 2 for v in values) / (len(values) - 1)
    return m, math.sqrt(var / len(values))


def xi_u(d, window=0.01):
    for w, xi in d.get('xi_u_windows') or []:
        if abs(w - window) < 1e-9:
            return num(xi)
    return float('nan')


def stress(ds):
    """The seeds' mean whole stress and its error (each seed's block error and
    the spread between seeds, whichever is larger)."""
    vals = [d['sigma_total'][0] for d in ds if d.get('sigma_total')]
    errs = [d['sigma_total'][1] for d in ds if d.get('sigma_total')]
    m, spread = mean_err(vals)
    within = math.sqrt(sum(e * e for e in errs)) / max(len(errs), 1)
    return m, max(within, spread if spread == spread else 0.0)


def fit_hb(points):
    """sigma = sigma_y + A gdot^beta by weighted least squares: a scan of beta
    with the linear (sigma_y, A) solved at each, then the beta of least chi2
    and its 1-sigma range (chi2 + 1)."""
    def solve(beta):
        s = [[0.0] * 3 for _ in range(3)]
        for g, y, e in points:
            w = 1 / (e * e)
            x = [1.0, g ** beta]
            for i in range(2):
                for j in range(2):
                    s[i][j] += w * x[i] * x[j]
                s[i][2] += w * x[i] * y
        det = s[0][0] * s[1][1] - s[0][1] * s[1][0]
        if det == 0:
            return float('inf'), 0, 0
        a = (s[0][2] * s[1][1] - s[0][1] * s[1][2]) / det
        b = (s[0][0] * s[1][2] - s[1][0] * s[0][2]) / det
        chi2 = sum(((y - a - b * g ** beta) / e) ** 2 for g, y, e in points)
        return chi2, a, b
    betas = [0.05 + 0.001 * k for k in range(1200)]
    chis = [solve(b)[0] for b in betas]
    k = min(range(len(betas)), key=lambda i: chis[i])
    inside = [b for b, c in zip(betas, chis) if c <= chis[k] + 1]
    return betas[k], min(inside), max(inside), solve(betas[k])[1], chis[k]


def main():
    print('### xi and the whole stress at the two rates of the scan (2 seeds: mean +- error)\n')
    print('| N | m | gdot | xi(C_vy) | xi(C_uy, 1%) | sigma_xy + sigma_drag_xy |')
    print('| --- | --- | --- | --- | --- | --- |')
    for n in SIZES:
        for m in MASSES:
            for rate in ['1e-2', '1e-3']:
                ds = digests(m, n, rate)
                if not ds:
                    print(f'| {n} | {m} | {rate} | (not run) | | |')
                    continue
                xv = mean_err([d['xi'] for d in ds])
                xu = mean_err([xi_u(d) for d in ds])
                s = stress(ds)
                show = lambda x: (f'{x[0]:.1f} +- {x[1]:.1f}' if x[1] == x[1]
                                  else f'{x[0]:.1f} (one seed; no minimum in the other)' if x[0] == x[0]
                                  else 'no minimum in the half box')
                print(f'| {n} | {m} | {rate} | {show(xv)} | {show(xu)} | {s[0]:.4e} +- {s[1]:.1e} |')
    print('\n### Herschel-Bulkley fit of the whole stress over gdot = 1e-2 .. 1e-4\n')
    print('| N | m | beta (1-sigma range) | sigma_y | chi2 / dof | rates |')
    print('| --- | --- | --- | --- | --- | --- |')
    for n in SIZES:
        for m in MASSES:
            points = []
            for rate in RATES:
                ds = digests(m, n, rate)
                if ds:
                    y, e = stress(ds)
                    points.append((float(rate), y, e))
            if len(points) < 4:
                print(f'| {n} | {m} | (too few rates: {len(points)}) | | | |')
                continue
            beta, lo, hi, sy, chi2 = fit_hb(points)
            print(f'| {n} | {m} | {beta:.3f} ({lo:.3f} .. {hi:.3f}) | {sy:.3e} '
                  f'| {chi2:.1f} / {len(points) - 3} | {len(points)} |')
    if len(sys.argv) > 1 and os.path.exists(sys.argv[1]):
        print('\n### Damping ratio zeta = c / (2 sqrt(m k)) of two modes (L = 40, 80; sheared to 0.3 at 1e-3)\n')
        print(''.join(l for l in open(sys.argv[1]) if l.startswith('|')))


if __name__ == '__main__':
    main()
