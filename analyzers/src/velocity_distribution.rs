//! velocity: the distribution of the non-affine velocity, `P(|dv_y|)` on
//! logarithmic bins (thesis Fig 3.4a), the same in the scaled variable
//! `|dv_y| / gdot^(2/3)` that collapses the mean-drag rates (Fig 3.4b), and
//! the mean square non-affine velocity, over the steady-state window.

use crate::framework::params::HistogramWindow;
use crate::framework::{Analyzer, Coverage, Emitter, ParamError, Units};
use crate::nan_as_null::nan_if_null;
use crate::stats::{BlockMean, LogBins, block_mean};
use durian_schema::v1::{Frame, RunInfo};
use serde::{Deserialize, Serialize};

/// velocity.json.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Summary {
    pub window: [f64; 2],
    pub mean_square_velocity: BlockMean,
    #[serde(deserialize_with = "nan_if_null")]
    pub mean_abs_dvy: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub mean_abs_dvy_scaled: f64,
    pub samples: u64,
}

pub struct Velocity {
    from: f64,
    to: f64,
    shear_rate: f64,
    abs_vy: LogBins,
    scaled: LogBins,
    sum_abs: f64,
    /// <|dv|^2> per frame.
    mean_square: Vec<f64>,
}

/// The results P(|dv_y|) and P(|dv_y| / gdot^(2/3)), histograms on log bins.
pub const P_DVY: &str = "p_dvy";
pub const P_DVY_SCALED: &str = "p_dvy_scaled";

/// The parameters: the steady-state window and the bins per decade.
pub type Parameters = HistogramWindow;

impl Analyzer for Velocity {
    const NAME: &'static str = "velocity";
    type Parameters = Parameters;
    type Summary = Summary;

    fn new(c: Parameters) -> Result<Self, ParamError> {
        let HistogramWindow {
            from,
            to,
            bins_per_decade: per_decade,
        } = c.check()?;
        Ok(Velocity {
            from,
            to,
            shear_rate: 0.0,
            abs_vy: LogBins::new(per_decade),
            scaled: LogBins::new(per_decade),
            sum_abs: 0.0,
            mean_square: Vec::new(),
        })
    }

    fn start(&mut self, run: &RunInfo) {
        self.shear_rate = run.shear_rate;
    }

    fn frame(&mut self, f: &Frame, _out: &mut Emitter) {
        if f.strain < self.from || f.strain > self.to || f.vy.is_empty() {
            return;
        }
        let scale = self.shear_rate.powf(2.0 / 3.0);
        for v in &f.vy {
            self.abs_vy.add(v.abs());
            self.scaled.add(v.abs() / scale);
            self.sum_abs += v.abs();
        }
        let n = f.vx.len() as f64;
        let ms =
            f.vx.iter()
                .zip(&f.vy)
                .map(|(x, y)| x * x + y * y)
                .sum::<f64>()
                / n;
        self.mean_square.push(ms);
    }

    fn report(&mut self, out: &mut Emitter) {
        if self.mean_square.is_empty() {
            return;
        }
        out.log_histogram(P_DVY, &self.abs_vy.histogram(), "|dv_y| [D_S/tau_D]");
        out.log_histogram(P_DVY_SCALED, &self.scaled.histogram(), "|dv_y|/gdot^(2/3)");
        let ms = block_mean(&self.mean_square);
        out.scalar("mean_square", ms.mean, ms.error, "<|dv|^2>");
    }

    fn summary(&self) -> Summary {
        let h = self.abs_vy.histogram();
        let n = h.samples.max(1) as f64;
        Summary {
            window: [self.from, self.to],
            mean_square_velocity: block_mean(&self.mean_square),
            mean_abs_dvy: self.sum_abs / n,
            mean_abs_dvy_scaled: self.sum_abs / n / self.shear_rate.powf(2.0 / 3.0),
            samples: h.samples,
        }
    }

    fn coverage(&self) -> Option<Coverage> {
        Some(Coverage {
            from: self.from,
            to: self.to,
            samples: self.mean_square.len(),
            sample: "frames",
        })
    }

    fn units(&self) -> Units {
        let mut u = BlockMean::units("one frame in the window (one per frame_interval steps)");
        u.extend([
            ("mean_square_velocity", "<|dv|^2>, the mean square non-affine velocity, in (small diameters / tau_D)^2; a block-averaged mean over frames".into()),
            ("mean_abs_dvy", "<|dv_y|>, in small diameters / tau_D".into()),
            ("mean_abs_dvy_scaled", "<|dv_y|> / gdot^(2/3) with gdot in 1/tau_D (the variable that collapses the mean-drag rates)".into()),
            ("samples", "at the top level: the |dv_y| values in the histograms (particles x frames in the window); inside mean_square_velocity: samples averaged, a sample being one frame in the window (one per frame_interval steps)".into()),
        ]);
        u
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use durian_schema::rng::Rng;
    use durian_schema::v1::{self, result::Value};

    #[test]
    fn laplace_velocities_give_their_mean_their_square_and_their_density() {
        // dv_y Laplace with scale s: |dv_y| exponential of mean s, <dv_y^2>
        // = 2 s^2; dv_x = 0. At gdot = 1e-3 the scaled variable is 100x.
        let (s, gdot, n) = (0.03, 1e-3, 2000);
        let mut a = Velocity::new(Parameters::default()).unwrap();
        Analyzer::start(
            &mut a,
            &RunInfo {
                shear_rate: gdot,
                ..Default::default()
            },
        );
        let mut rng = Rng::new(9);
        let mut out = Emitter::new(Velocity::NAME);
        for t in 0..=200 {
            let strain = t as f64 * 0.01;
            // Outside the window 0.5 .. 1.5 every particle moves at 10.
            let inside = (0.5..=1.5).contains(&strain);
            let vy: Vec<f64> = (0..n)
                .map(|_| {
                    let sign = if rng.uniform() < 0.5 { -1.0 } else { 1.0 };
                    if inside {
                        -sign * s * rng.uniform().ln()
                    } else {
                        10.0
                    }
                })
                .collect();
            let f = Frame {
                strain,
                vx: vec![0.0; n],
                vy,
                ..Default::default()
            };
            a.frame(&f, &mut out);
        }
        out.last = true;
        a.report(&mut out);
        let summary = a.summary();
        let samples = 101 * n as u64;
        assert_eq!(summary.samples, samples);
        // Standard errors: s / sqrt(2e5) and 2 s^2 sqrt(5 / 2e5).
        assert!(
            (summary.mean_abs_dvy / s - 1.0).abs() < 0.01,
            "{}",
            summary.mean_abs_dvy
        );
        assert!((summary.mean_abs_dvy_scaled / (s / gdot.powf(2.0 / 3.0)) - 1.0).abs() < 0.01);
        let ms = summary.mean_square_velocity.mean;
        assert!((ms / (2.0 * s * s) - 1.0).abs() < 0.03, "{ms}");
        let histogram = |path: &str| -> v1::Histogram {
            out.results
                .iter()
                .find_map(|r| match &r.value {
                    Some(Value::Histogram(h)) if r.path == format!("velocity/{path}") => {
                        Some(h.clone())
                    }
                    _ => None,
                })
                .expect("reported")
        };
        for (path, scale) in [(P_DVY, s), (P_DVY_SCALED, s / gdot.powf(2.0 / 3.0))] {
            let h = histogram(path);
            let mut checked = 0;
            for (w, &p) in h.edges.windows(2).zip(&h.counts) {
                let (lo, hi) = (w[0], w[1]);
                let mass = (-lo / scale).exp() - (-hi / scale).exp();
                if mass * samples as f64 > 400.0 {
                    let want = mass / (hi - lo);
                    assert!(
                        (p / want - 1.0).abs() < 0.1,
                        "{path} {lo}..{hi}: {p} against {want}"
                    );
                    checked += 1;
                }
            }
            assert!(checked >= 10, "{path}: {checked} bins checked");
        }
    }
}
