#!/usr/bin/env python3
"""stress_stats: a durian analyzer in Python (the `durian` package, python/).

The steady-state means (from <= strain <= to) of sigma_xy, the pressure
p = -(sigma_xx + sigma_yy) / 2 (positive when jammed: the virial is
tensile-positive), N1 = sigma_xx - sigma_yy, mu = <sigma_xy> / <p> and the
viscosity eta = <sigma_xy> / gdot, with block-averaged errors:

    pip install ./python
    python stress_stats.py --live RUN_ID --out DIR [--param from=0.5] [--param to=1.5]
    python stress_stats.py --log runs/NAME/frames.mcap
"""

import math

import durian


def ratio(a, b):
    return a / b if b else math.nan


class StressStats(durian.Analyzer):
    name = "stress_stats"
    frames = False  # the observables are enough
    defaults = {"from": 0.5, "to": math.inf}

    def start(self, run):
        self.rate = run.shear_rate
        self.steady = durian.Blocks(["sigma_xy", "pressure", "n1"])

    def observables(self, o, out):
        # rheology's window test, so that both average the same samples.
        if self.params["from"] <= o.strain <= self.params["to"]:
            self.steady.add(o.sigma_xy, -(o.sigma_xx + o.sigma_yy) / 2.0, o.sigma_xx - o.sigma_yy)

    def means(self):
        s = self.steady
        m = {q: (s.mean(q), s.error(q)) for q in s.names}
        m["mu"] = (ratio(s.mean("sigma_xy"), s.mean("pressure")), s.ratio_error("sigma_xy", "pressure"))
        m["eta"] = (ratio(s.mean("sigma_xy"), self.rate), ratio(s.error("sigma_xy"), abs(self.rate)))
        return m

    def report(self, out):
        if self.steady.n >= 16:  # as rheology: no mean of a handful of samples
            for q, (mean, error) in self.means().items():
                out.scalar(f"steady/{q}", mean, error, label=q)

    def summary(self):
        window = {"window": [self.params["from"], self.params["to"]], "samples": self.steady.n}
        return {**window, "shear_rate": self.rate,
                **{q: {"mean": m, "error": e} for q, (m, e) in self.means().items()}}


if __name__ == "__main__":
    StressStats.main()
