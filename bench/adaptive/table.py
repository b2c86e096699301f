"""The fidelity table of bench/adaptive/fidelity (fixed-step Heun against
adaptive RKC, mean drag) and of bench/pair_drag/fidelity (fixed-step Euler
against RKC, pair drag, with DURIAN_FIDELITY_DRAG=pair), N = 1240 or
$DURIAN_FIDELITY_N, from the runs in $DURIAN_FIDELITY_DIR: one column per
adaptive method of $DURIAN_FIDELITY_ADAPTIVE (default "rkc"; "rkc-rms" is RKC
under the RMS error norm), each with its difference from the reference."""
import json, os, sys, glob, math
import numpy as np
from scipy import stats
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

DIR = os.environ.get('DURIAN_FIDELITY_DIR', '/tmp/durian-fidelity')
PAIR = os.environ.get('DURIAN_FIDELITY_DRAG', 'mean') == 'pair'
N = int(os.environ.get('DURIAN_FIDELITY_N', '1240'))
# The reference (fixed step) and the adaptive runs, as the run folders name them.
REF = 'euler' if PAIR else 'heun'
ADAS = os.environ.get('DURIAN_FIDELITY_ADAPTIVE', 'rkc').split()
REF_NAME = 'Euler, default dt' if PAIR else 'Heun dt = 0.1'


def gammas(log, frm=0.3):
    out = []
    with open(log, 'rb') as f:
        r = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, ch, _, m in r.iter_decoded_messages(topics=['/durian/observables']):
            if m.strain >= frm - 1e-12:
                out.append(m.gamma)
    return np.array(out)

def runs(m, rate):
    """The finished run folders of method m at the rate, seeds in order."""
    found = glob.glob(f'{DIR}/{m}-r{rate}-s*/done')
    return sorted((os.path.dirname(p) for p in found), key=lambda d: int(d.rsplit('-s', 1)[1]))


def get(d, path):
    """A summary's value by its dotted path; `curve@x` reads a curve of
    (x, value) pairs at x, linearly between its points."""
    path, _, at = path.partition('@')
    for k in path.split('.'):
        d = d[k]
    if at:
        xs, ys = zip(*d)
        return float(np.interp(float(at), xs, ys))
    return d

rows = [('sigma_xy', 'rheology', 'sigma_xy.mean')]
if PAIR:
    rows += [('sigma_drag_xy', 'rheology', 'sigma_drag_xy.mean'),
             ('sigma_xy + sigma_drag_xy', 'rheology', 'sigma_total_xy.mean')]
rows += [('<Gamma>', 'dissipation', 'gamma.mean'),
        ('sum rule (rel.)', 'dissipation', 'sum_rule_relative_difference'),
        ('D_e', 'diffusion', 'd_e'), ('xi (v_y)', 'velocity_field', 'fields.vy.xi'),
        # The curve xi is read from, where a minimum beyond half the box
        # leaves xi undefined (slow pair drag at L = 40).
        ('C_vy(x = 5) / C_vy(1)', 'velocity_field', 'fields.vy.correlation_x@5'),
        ('C_vy(x = 10) / C_vy(1)', 'velocity_field', 'fields.vy.correlation_x@10'),
        ('C_vy(x = 19.5) / C_vy(1)', 'velocity_field', 'fields.vy.correlation_x@19.5')]
def mean_se(a):
    return f"{a.mean():.4g} ± {a.std(ddof=1)/math.sqrt(len(a)):.2g}"


for rate in sys.argv[1:]:
    seeds = min(len(runs(m, rate)) for m in ADAS + [REF])
    print(f"\n### gdot = {rate}, N = {N}, {seeds} seeds each, steady window strain 0.3 .. 1.0\n")
    heads = ''.join(f" {a.upper()} | difference / combined SE |" for a in ADAS)
    print(f"| quantity | {REF_NAME} |{heads}")
    print("| --- | --- |" + " --- | --- |" * len(ADAS))
    for name, an, path in rows:
        vals = {}
        for m in [REF] + ADAS:
            v = []
            for d in runs(m, rate):
                try:
                    v.append(float(get(json.load(open(f'{d}/{an}.json')), path)))
                except (KeyError, FileNotFoundError, TypeError):
                    pass
            vals[m] = np.array(v)
        h = vals[REF]
        cells = [mean_se(h) if len(h) >= 2 else f"{h}"]
        for a in ADAS:
            k = vals[a]
            if len(h) < 2 or len(k) < 2:
                cells += [f"{k}", "n/a"]
                continue
            se = math.sqrt(h.var(ddof=1) / len(h) + k.var(ddof=1) / len(k))
            z = (k.mean() - h.mean()) / se if se > 0 else float('nan')
            cells += [mean_se(k), f"{z:+.2f}"]
        print(f"| {name} | " + " | ".join(cells) + " |")
    # P(Gamma): pooled samples at the same instants, log bins, chi^2 on
    # counts divided by the statistical inefficiency 1 + 2 tau of Gamma.
    print()
    for ada in ADAS:
        g = {m: np.concatenate([gammas(f'{d}/frames.mcap') for d in runs(m, rate)]) for m in [REF, ada]}
        taus = [json.load(open(f'{d}/dissipation.json'))['gamma']['tau'] for m in [REF, ada] for d in runs(m, rate)]
        ineff = 1 + 2 * float(np.mean(taus))
        lo = max(min(g[REF][g[REF] > 0].min(), g[ada][g[ada] > 0].min()), 1e-6)
        # As many log bins (at most 20, at least 4) as hold about 10
        # independent samples each.
        bins = int(np.clip((len(g[REF]) + len(g[ada])) / ineff / 10, 4, 20))
        edges = np.logspace(np.log10(lo), np.log10(max(g[REF].max(), g[ada].max())) + 1e-9, bins + 1)
        a, _ = np.histogram(g[REF], edges); b, _ = np.histogram(g[ada], edges)
        keep = (a + b) >= 10 * ineff
        a, b = a[keep] / ineff, b[keep] / ineff
        na, nb = a.sum(), b.sum()
        chi2 = float(np.sum((math.sqrt(nb / na) * a - math.sqrt(na / nb) * b) ** 2 / (a + b)))
        dof = int(keep.sum()) - 1
        p = 1 - stats.chi2.cdf(chi2, dof)
        ks = stats.ks_2samp(g[REF], g[ada])
        print(f"P(Gamma), {ada.upper()}: {len(g[REF])} vs {len(g[ada])} samples, {dof + 1} log bins with enough counts, "
              f"counts / (1 + 2 tau) = /{ineff:.1f}: chi2 = {chi2:.1f} for {dof} dof, p = {p:.2f} "
              f"(KS on raw samples, ignoring correlation: D = {ks.statistic:.3f})")
