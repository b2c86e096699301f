//! dissipation: the distribution of the energy dissipated per unit strain,
//! `P(Gamma)` on logarithmic bins (thesis Fig 3.3), its moments, and the sum
//! rule `<Gamma> = L^2 <sigma_tot>` over the steady-state window
//! (`sigma_tot = sigma_xy + sigma_drag_xy`; the drag part is zero for mean drag).

use crate::framework::params::HistogramWindow;
use crate::framework::{Analyzer, Coverage, Emitter, ParamError, Units};
use crate::nan_as_null::nan_if_null;
use crate::stats::{BlockMean, block_mean, log_histogram};
use durian_schema::v1::{Observables, RunInfo};
use serde::{Deserialize, Serialize};

/// dissipation.json.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Summary {
    pub window: [f64; 2],
    pub gamma: BlockMean,
    #[serde(deserialize_with = "nan_if_null")]
    pub variance: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub skewness: f64,
    pub virial: BlockMean,
    #[serde(deserialize_with = "nan_if_null")]
    pub sum_rule_relative_difference: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub sum_rule_error: f64,
}

pub struct Dissipation {
    from: f64,
    to: f64,
    per_decade: usize,
    area: f64,
    gamma: Vec<f64>,
    /// `Gamma - L^2 sigma_tot`, whose mean the sum rule says vanishes.
    defect: Vec<f64>,
    virial: Vec<f64>,
}

/// The result P(Gamma), a histogram on log bins.
pub const P_GAMMA: &str = "p_gamma";

/// The parameters: the steady-state window and the bins per decade.
pub type Parameters = HistogramWindow;

impl Analyzer for Dissipation {
    const NAME: &'static str = "dissipation";
    type Parameters = Parameters;
    type Summary = Summary;

    fn new(c: Parameters) -> Result<Self, ParamError> {
        let HistogramWindow {
            from,
            to,
            bins_per_decade: per_decade,
        } = c.check()?;
        Ok(Dissipation {
            from,
            to,
            per_decade,
            area: 0.0,
            gamma: Vec::new(),
            defect: Vec::new(),
            virial: Vec::new(),
        })
    }

    fn start(&mut self, run: &RunInfo) {
        self.area = run.lx * run.ly;
    }

    fn observables(&mut self, o: &Observables, _out: &mut Emitter) {
        if o.strain >= self.from && o.strain <= self.to {
            let virial = self.area * (o.sigma_xy + o.sigma_drag_xy);
            self.gamma.push(o.gamma);
            self.virial.push(virial);
            self.defect.push(o.gamma - virial);
        }
    }

    fn report(&mut self, out: &mut Emitter) {
        if self.gamma.len() < 16 {
            return;
        }
        out.log_histogram(
            P_GAMMA,
            &log_histogram(&self.gamma, self.per_decade),
            "Gamma [k]",
        );
        let g = block_mean(&self.gamma);
        out.scalar("mean_gamma", g.mean, g.error, "<Gamma>");
        let (rel, err) = self.sum_rule();
        out.scalar("sum_rule", rel, err, "<Gamma>/(L^2 <sigma_tot>) - 1");
    }

    fn summary(&self) -> Summary {
        let g = block_mean(&self.gamma);
        let n = self.gamma.len().max(1) as f64;
        let m2 = self.gamma.iter().map(|v| (v - g.mean).powi(2)).sum::<f64>() / n;
        let m3 = self.gamma.iter().map(|v| (v - g.mean).powi(3)).sum::<f64>() / n;
        let (rel, err) = self.sum_rule();
        Summary {
            window: [self.from, self.to],
            gamma: g,
            variance: m2,
            skewness: m3 / m2.powf(1.5),
            virial: block_mean(&self.virial),
            sum_rule_relative_difference: rel,
            sum_rule_error: err,
        }
    }

    fn coverage(&self) -> Option<Coverage> {
        Some(Coverage {
            from: self.from,
            to: self.to,
            samples: self.gamma.len(),
            sample: "observables records",
        })
    }

    fn units(&self) -> Units {
        let mut u = BlockMean::units(
            "one observables record in the window (one per observable_interval steps)",
        );
        u.extend([
            ("gamma", "Gamma = Q / gdot, the energy dissipated per unit strain, in units of k; a block-averaged mean".into()),
            ("variance", "<(Gamma - <Gamma>)^2>, in k^2".into()),
            ("skewness", "<(Gamma - <Gamma>)^3> / variance^(3/2), dimensionless".into()),
            ("virial", "L^2 (sigma_xy + sigma_drag_xy), the extensive shear virial (cell area times the shear stress the boundary works against), in units of k; by the sum rule its mean equals <Gamma>; a block-averaged mean".into()),
            ("sum_rule_relative_difference", "<Gamma - virial> / <virial>, dimensionless: zero in steady state".into()),
            ("sum_rule_error", "the standard error of sum_rule_relative_difference".into()),
        ]);
        u
    }
}

impl Dissipation {
    /// `<Gamma> / (L^2 <sigma_tot>) - 1` and its block-averaged error.
    fn sum_rule(&self) -> (f64, f64) {
        let d = block_mean(&self.defect);
        let v = block_mean(&self.virial);
        (d.mean / v.mean, d.error / v.mean.abs())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use durian_schema::v1::{self, result::Value};

    /// Gamma exponentially distributed with mean `mu` over strain 0 .. 2
    /// (deterministic quantiles in a scrambled order), and a stress with
    /// `L^2 sigma_xy = stress_factor * Gamma` record by record. Records
    /// outside the window 0.5 .. 1.5 carry a Gamma of 1e3, which must not
    /// count.
    fn run(mu: f64, stress_factor: f64) -> (Summary, v1::Histogram) {
        let mut a = Dissipation::new(Parameters::default()).unwrap();
        let run = RunInfo {
            lx: 20.0,
            ly: 20.0,
            ..Default::default()
        };
        Analyzer::start(&mut a, &run);
        let area = 400.0;
        let (n, records) = (40_000usize, 80_000usize);
        let mut out = Emitter::new(Dissipation::NAME);
        let mut k = 0;
        for r in 0..=records {
            let strain = 2.0 * r as f64 / records as f64;
            let gamma = if (0.5..=1.5).contains(&strain) {
                // 7919 is prime to n: every quantile once, in no order.
                let q = (k * 7919 % n) as f64 + 0.5;
                k += 1;
                -mu * (1.0 - q / n as f64).ln()
            } else {
                1e3
            };
            let o = Observables {
                strain,
                gamma,
                sigma_xy: stress_factor * gamma / area,
                ..Default::default()
            };
            a.observables(&o, &mut out);
        }
        assert_eq!(k, records / 2 + 1, "records in the window");
        out.last = true;
        a.report(&mut out);
        let h = out
            .results
            .iter()
            .find_map(|r| match &r.value {
                Some(Value::Histogram(h)) if r.path == format!("dissipation/{P_GAMMA}") => {
                    Some(h.clone())
                }
                _ => None,
            })
            .expect("P(Gamma) reported");
        (a.summary(), h)
    }

    #[test]
    fn exponential_gamma_gives_its_moments_and_its_density() {
        let mu = 2.0;
        let (s, h) = run(mu, 1.0);
        // The exponential's mean, variance and skewness: mu, mu^2, 2.
        assert!((s.gamma.mean / mu - 1.0).abs() < 1e-3, "{:?}", s.gamma);
        assert!(
            (s.variance / (mu * mu) - 1.0).abs() < 0.01,
            "{}",
            s.variance
        );
        assert!((s.skewness / 2.0 - 1.0).abs() < 0.05, "{}", s.skewness);
        // The density on log bins, at each bin's geometric centre, against
        // the bin average of exp(-x/mu)/mu, for bins of mean count > 100.
        let mut checked = 0;
        for (w, &p) in h.edges.windows(2).zip(&h.counts) {
            let (a, b) = (w[0], w[1]);
            let want = ((-a / mu).exp() - (-b / mu).exp()) / (b - a);
            if want * (b - a) * 20_000.0 > 100.0 {
                assert!(
                    (p / want - 1.0).abs() < 0.05,
                    "P({a}..{b}) = {p}, want {want}"
                );
                checked += 1;
            }
        }
        assert!(checked >= 15, "{checked} bins checked");
        assert!(h.log_bins && h.density);
    }

    #[test]
    fn the_sum_rule_holds_when_the_virial_is_gamma_and_misses_by_the_factor_otherwise() {
        let (s, _) = run(2.0, 1.0);
        assert!(s.sum_rule_relative_difference.abs() < 1e-12);
        // L^2 sigma_xy = 1.25 Gamma: <Gamma> / <virial> - 1 = 1/1.25 - 1.
        let (s, _) = run(2.0, 1.25);
        assert!(
            (s.sum_rule_relative_difference - (1.0 / 1.25 - 1.0)).abs() < 1e-9,
            "{}",
            s.sum_rule_relative_difference
        );
        assert!((s.virial.mean / (1.25 * s.gamma.mean) - 1.0).abs() < 1e-12);
    }
}
