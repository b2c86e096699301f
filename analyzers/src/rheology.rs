//! rheology: the stress against strain, and its steady-state mean.
//!
//! Series of `sigma_xy` (and `sigma_xx`, `sigma_yy`, pressure, energy)
//! against strain; the mean of each over the steady-state window (default
//! strain 0.5 to 1.5, the thesis's) with a block-averaged standard error.

use crate::framework::params::{Documented, FROM, Key, TO};
use crate::framework::params::{STEADY_FROM, STEADY_TO, check_window};
use crate::framework::{Analyzer, Coverage, Emitter, ParamError, Units};
use crate::stats::{BlockMean, block_mean};
use durian_schema::v1::{Observables, RunInfo};
use serde::{Deserialize, Serialize};

/// rheology's parameters.
#[derive(Clone, Debug, Deserialize, Serialize)]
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

impl Documented for Parameters {
    const KEYS: &'static [Key] = &[
        FROM,
        TO,
        Key::new(
            "every",
            "",
            "one point of the stress series per this many observables records",
        ),
    ];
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
    const NAME: &'static str = "rheology";
    type Parameters = Parameters;
    type Summary = Summary;

    fn new(c: Parameters) -> Result<Self, ParamError> {
        check_window(c.from, c.to)?;
        Ok(Rheology {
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
        })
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

    fn summary(&self) -> Summary {
        let [sigma_xy, sigma_xx, sigma_yy, pressure, energy] = self.stats().map(|s| s.1);
        Summary {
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
        }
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The summary of rheology over observables `(strain, sigma_xy,
    /// sigma_drag_xy)`, with sigma_xx = 2 sigma_xy and sigma_yy = 1.
    fn summary_of(series: &[(f64, f64, f64)]) -> Summary {
        let mut a = Rheology::new(Parameters::default()).unwrap();
        let mut out = Emitter::new(Rheology::NAME);
        for &(strain, sxy, drag) in series {
            let o = Observables {
                strain,
                sigma_xy: sxy,
                sigma_xx: 2.0 * sxy,
                sigma_yy: 1.0,
                sigma_drag_xy: drag,
                energy: 0.5,
                ..Default::default()
            };
            a.observables(&o, &mut out);
        }
        a.summary()
    }

    #[test]
    fn a_constant_stress_is_its_own_mean_with_no_error_over_the_window_only() {
        // 2001 records over strain 0 .. 2; the window 0.5 .. 1.5 holds 1001.
        let series: Vec<(f64, f64, f64)> = (0..=2000)
            .map(|k| {
                let strain = k as f64 * 1e-3;
                // Outside the window the stress is something else.
                let sxy = if (0.5..=1.5).contains(&strain) {
                    2.5e-3
                } else {
                    9.0
                };
                (strain, sxy, 1e-4)
            })
            .collect();
        let s = summary_of(&series);
        assert_eq!(s.sigma_xy.samples, 1001);
        assert!((s.sigma_xy.mean - 2.5e-3).abs() < 1e-15, "{:?}", s.sigma_xy);
        assert!(s.sigma_xy.error.abs() < 1e-15, "{:?}", s.sigma_xy);
        assert!((s.pressure.mean - -(5e-3 + 1.0) / 2.0).abs() < 1e-12);
        let total = s.sigma_total_xy.unwrap();
        assert!((total.mean - 2.6e-3).abs() < 1e-15, "{total:?}");
        assert_eq!(s.window, [0.5, 1.5]);
    }

    #[test]
    fn the_block_error_of_uncorrelated_noise_is_its_standard_error() {
        // sigma_xy = 1e-3 + noise of standard deviation 1e-4, uncorrelated
        // (a fixed LCG, so the test is the same every time).
        let mut state = 12345u64;
        let mut uniform = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let n = 8001;
        let series: Vec<(f64, f64, f64)> = (0..n)
            .map(|k| {
                // Uniform on [-a, a] has standard deviation a / sqrt(3).
                let noise = (2.0 * uniform() - 1.0) * 1e-4 * 3f64.sqrt();
                (0.5 + k as f64 / (n - 1) as f64, 1e-3 + noise, 0.0)
            })
            .collect();
        let s = summary_of(&series);
        let expected = 1e-4 / (n as f64).sqrt();
        assert!(
            (s.sigma_xy.error / expected - 1.0).abs() < 0.3,
            "error {} against sigma / sqrt(n) = {expected}",
            s.sigma_xy.error
        );
        assert!(
            (s.sigma_xy.mean - 1e-3).abs() < 3.0 * expected,
            "{:?}",
            s.sigma_xy
        );
    }
}
