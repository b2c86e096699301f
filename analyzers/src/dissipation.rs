//! dissipation: the distribution of the energy dissipated per unit strain,
//! `P(Gamma)` on logarithmic bins (thesis Fig 3.3), its moments, and the sum
//! rule `<Gamma> = L^2 <sigma_tot>` over the steady-state window
//! (`sigma_tot = sigma_xy + sigma_drag_xy`; the drag part is zero for mean drag).

use crate::framework::params::HistogramWindow;
use crate::framework::summary::nan_if_null;
use crate::framework::{Analyzer, Coverage, Emitter, ParamError, Units};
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
