//! velocity: the distribution of the non-affine velocity, `P(|dv_y|)` on
//! logarithmic bins (thesis Fig 3.4a), the same in the scaled variable
//! `|dv_y| / gdot^(2/3)` that collapses the mean-drag rates (Fig 3.4b), and
//! the mean square non-affine velocity, over the steady-state window.

use crate::framework::params::HistogramWindow;
use crate::framework::summary::nan_if_null;
use crate::framework::{Analyzer, Coverage, Emitter, ParamError, Units};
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
