//! rheology: the stress against strain, and its steady-state mean.
//!
//! Series of `sigma_xy` (and `sigma_xx`, `sigma_yy`, pressure, energy)
//! against strain; the mean of each over the steady-state window (default
//! strain 0.5 to 1.5, the thesis's) with a block-averaged standard error.

use crate::framework::params::{self, STEADY_FROM, STEADY_TO, check_window};
use crate::framework::summary::to_object;
use crate::framework::{Analyzer, Coverage, Emitter, ParamError, Params, Units};
use crate::stats::{BlockMean, block_mean};
use durian_schema::v1::{Observables, RunInfo};
use serde::{Deserialize, Serialize};

/// rheology's parameters.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Parameters {
    /// The steady-state window, in strain.
    pub from: f64,
    pub to: f64,
    /// Every how many observables records one series point is emitted.
    pub every: u64,
}

impl Default for Parameters {
    fn default() -> Self {
        Self {
            from: STEADY_FROM,
            to: STEADY_TO,
            every: 10,
        }
    }
}

/// rheology.json.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Summary {
    pub window: [f64; 2],
    pub shear_rate: f64,
    pub sigma_xy: BlockMean,
    pub sigma_xx: BlockMean,
    pub sigma_yy: BlockMean,
    pub pressure: BlockMean,
    pub energy: BlockMean,
    pub sigma_drag_xy: BlockMean,
    /// sigma_xy + sigma_drag_xy, block-averaged as one series (its error
    /// keeps the two parts' correlation); absent from older summaries.
    #[serde(default)]
    pub sigma_total_xy: Option<BlockMean>,
}

pub struct Rheology {
    from: f64,
    to: f64,
    /// Every how many observables one series point is emitted.
    every: u64,
    seen: u64,
    sxy: Vec<f64>,
    sxx: Vec<f64>,
    syy: Vec<f64>,
    energy: Vec<f64>,
    drag_xy: Vec<f64>,
    shear_rate: f64,
}

pub fn build(p: &Params) -> Result<Box<dyn Analyzer>, ParamError> {
    let c: Parameters = params::parse(p)?;
    check_window(c.from, c.to)?;
    Ok(Box::new(Rheology {
        from: c.from,
        to: c.to,
        every: c.every.max(1),
        seen: 0,
        sxy: Vec::new(),
        sxx: Vec::new(),
        syy: Vec::new(),
        energy: Vec::new(),
        drag_xy: Vec::new(),
        shear_rate: 0.0,
    }))
}

impl Rheology {
    fn stats(&self) -> [(&'static str, BlockMean); 5] {
        let pressure: Vec<f64> = self
            .sxx
            .iter()
            .zip(&self.syy)
            .map(|(a, b)| -(a + b) / 2.0)
            .collect();
        [
            ("sigma_xy", block_mean(&self.sxy)),
            ("sigma_xx", block_mean(&self.sxx)),
            ("sigma_yy", block_mean(&self.syy)),
            ("pressure", block_mean(&pressure)),
            ("energy", block_mean(&self.energy)),
        ]
    }
}

impl Analyzer for Rheology {
    fn name(&self) -> &'static str {
        "rheology"
    }

    fn start(&mut self, run: &RunInfo) {
        self.shear_rate = run.shear_rate;
    }

    fn observables(&mut self, o: &Observables, out: &mut Emitter) {
        if self.seen.is_multiple_of(self.every) {
            let labels = ("strain", "sigma_xy");
            out.point("sigma_xy", o.strain, o.sigma_xy, labels);
            out.point("energy", o.strain, o.energy, ("strain", "energy"));
            out.point(
                "pressure",
                o.strain,
                -(o.sigma_xx + o.sigma_yy) / 2.0,
                ("strain", "pressure"),
            );
        }
        self.seen += 1;
        if o.strain >= self.from && o.strain <= self.to {
            self.sxy.push(o.sigma_xy);
            self.sxx.push(o.sigma_xx);
            self.syy.push(o.sigma_yy);
            self.energy.push(o.energy);
            self.drag_xy.push(o.sigma_drag_xy);
        }
    }

    fn report(&mut self, out: &mut Emitter) {
        if self.sxy.len() < 16 {
            return;
        }
        for (name, b) in self.stats() {
            out.scalar(&format!("steady/{name}"), b.mean, b.error, name);
        }
    }

    fn summary(&self) -> serde_json::Value {
        let [sigma_xy, sigma_xx, sigma_yy, pressure, energy] = self.stats().map(|s| s.1);
        to_object(&Summary {
            window: [self.from, self.to],
            shear_rate: self.shear_rate,
            sigma_xy,
            sigma_xx,
            sigma_yy,
            pressure,
            energy,
            sigma_drag_xy: block_mean(&self.drag_xy),
            sigma_total_xy: Some(block_mean(
                &self
                    .sxy
                    .iter()
                    .zip(&self.drag_xy)
                    .map(|(a, b)| a + b)
                    .collect::<Vec<_>>(),
            )),
        })
    }

    fn coverage(&self) -> Option<Coverage> {
        Some(Coverage {
            from: self.from,
            to: self.to,
            samples: self.sxy.len(),
            sample: "observables records",
        })
    }

    fn units(&self) -> Units {
        let stress = "k per unit area (2D)";
        let mut u = BlockMean::units(
            "one observables record in the window (one per observable_interval steps)",
        );
        u.extend([
            ("sigma_xy", format!("shear stress (contact virial, drag excluded), {stress}; a block-averaged mean")),
            ("sigma_xx", format!("normal stress along the flow, {stress}; a block-averaged mean")),
            ("sigma_yy", format!("normal stress along the gradient, {stress}; a block-averaged mean")),
            ("pressure", format!("-(sigma_xx + sigma_yy) / 2, {stress}; a block-averaged mean")),
            ("energy", "total contact energy U, in units of k; a block-averaged mean".into()),
            ("sigma_drag_xy", format!("the drag's shear stress (pair drag; zero for mean drag), {stress}; a block-averaged mean")),
            ("sigma_total_xy", format!("sigma_xy + sigma_drag_xy, the whole shear stress the walls would feel, {stress}; a block-averaged mean of the summed series")),
        ]);
        u
    }
}
