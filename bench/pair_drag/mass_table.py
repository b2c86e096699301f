"""The table of bench/pair_drag/mass_scan: pair drag's correlation lengths,
whole stress and flow exponent against the disk mass, from the reports
`durian report DIR --fit-rates 1e-4..1e-2` wrote for each mass (the seeds
combined and the Herschel-Bulkley fit of the whole stress are the report's
own, `report::yield_stress`).

    python3 bench/pair_drag/mass_table.py M=REPORT_DIR ... [DAMPING.md]

e.g. 0=/tmp/r0 1e-3=/tmp/r1e-3 (the massless runs are studies/thesis-protocol's).
Only the standard library."""
import json, os, sys

SIZES = [1240, 4960]


def pair(report, key, n):
    """The pair-drag entry for n particles of a report's list `key`."""
    return next((e for e in report[key] if e['drag'] == 'pair' and e['n'] == n), None)


def show_xi(x):
    """A combined xi [mean, error]: null where no seed's curve has a minimum
    inside the half box, no error where only one seed's has."""
    mean, err = x if x else (None, None)
    if mean is None:
        return 'no minimum in the half box'
    return f'{mean:.1f} +- {err:.1f}' if err is not None else f'{mean:.1f} (one seed; no minimum in the other)'


def main():
    reports = {}
    damping = None
    for a in sys.argv[1:]:
        m, sep, path = a.partition('=')
        if sep:
            reports[m] = json.load(open(os.path.join(path, 'report.json')))
        else:
            damping = a
    print('### xi and the whole stress at the two rates of the scan (2 seeds: mean +- error)\n')
    print('| N | m | gdot | xi(C_vy) | xi(C_uy, 1%) | sigma_xy + sigma_drag_xy |')
    print('| --- | --- | --- | --- | --- | --- |')
    for n in SIZES:
        for m, r in reports.items():
            family = pair(r, 'families', n)
            for rate in [1e-2, 1e-3]:
                p = next((p for p in family['points'] if abs(p['rate'] - rate) < 1e-12), None) if family else None
                if p is None:
                    print(f'| {n} | {m} | {rate:.0e} | (not run) | | |')
                    continue
                print(f"| {n} | {m} | {rate:.0e} | {show_xi(p['xi'])} | {show_xi(p['xi_u'])} "
                      f"| {p['sigma_total']:.4e} +- {p['sigma_total_error']:.1e} |")
    print('\n### Herschel-Bulkley fit of the whole stress over gdot = 1e-2 .. 1e-4 (the report\'s free fit)\n')
    print('| N | m | beta | sigma_y | chi2 / dof | rates |')
    print('| --- | --- | --- | --- | --- | --- |')
    for n in SIZES:
        for m, r in reports.items():
            t = pair(r, 'thesis_protocol', n)
            fit = (t or {}).get('yield_stress_total') or {}
            free = fit.get('free')
            rates = len([p for p in (pair(r, 'families', n) or {'points': []})['points']
                         if 1e-4 - 1e-12 <= p['rate'] <= 1e-2 + 1e-12])
            if not free:
                print(f'| {n} | {m} | (no fit: {rates} rates for 3 parameters) | | | {rates} |')
                continue
            print(f"| {n} | {m} | {free['beta']:.3f} +- {free['beta_error']:.3f} | {free['sigma_y']:.3e} "
                  f"| {free['chi2']:.1f} / {free['dof']} | {rates} |")
    if damping and os.path.exists(damping):
        print('\n### Damping ratio zeta = c / (2 sqrt(m k)) of two modes (L = 40, 80; sheared to 0.3 at 1e-3)\n')
        print(''.join(l for l in open(damping) if l.startswith('|')))


if __name__ == '__main__':
    main()
