//! diffusion: single-particle displacements along the gradient over
//! log-spaced strain windows, many time origins each (multiple-tau):
//! `<dy^2> / (2 dgamma)`, the non-Gaussian parameter `alpha = 3 <dy^2>^2 /
//! <dy^4>` (1 for a Gaussian), `P(|dy|)` at chosen windows, and the
//! effective diffusion constant `D_e` from the plateau (thesis Figs 4.1-4.3).
//! Displacements are the frames' cumulative non-affine `uy`, which along the
//! gradient is the whole displacement: no affine part to remove.

use crate::framework::params::STEADY_FROM;
use crate::framework::params::{Documented, FROM, Key, TO_OPEN};
use crate::framework::{Analyzer, Coverage, Emitter, ParamError, Units};
use crate::nan_as_null::{nan_if_null, nans_if_null};
use crate::stats::LogBins;
use crate::windows::MultiTau;
use durian_schema::v1::{Curve, Frame, RunInfo};
use serde::{Deserialize, Serialize};

pub struct Diffusion {
    from: f64,
    /// Frames after this strain are not used.
    to: f64,
    plateau_from: f64,
    max_window: f64,
    /// Windows whose displacement distribution is kept (strain).
    show: Vec<f64>,
    frame_strain: f64,
    /// Frames of the window used.
    frames: u64,
    ladder: Option<MultiTau>,
    /// Per lag (frames): sum dy^2, sum dy^4, samples.
    acc: std::collections::BTreeMap<u64, (f64, f64, u64)>,
    hist: Vec<(u64, LogBins)>,
}

/// diffusion's parameters.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Parameters {
    /// Frames from this strain on are used (time origins and ends).
    pub from: f64,
    /// Frames after this strain are not used.
    pub to: f64,
    /// The strain window from which <dy^2>/(2 dgamma) counts as the plateau.
    pub plateau_from: f64,
    /// The longest strain window measured.
    pub max_window: f64,
    /// Windows whose displacement distribution is kept (strain).
    pub windows: Vec<f64>,
}

impl Default for Parameters {
    fn default() -> Self {
        Self {
            from: STEADY_FROM,
            to: f64::INFINITY,
            plateau_from: 0.5,
            max_window: 3.0,
            windows: vec![0.01, 0.1, 1.0],
        }
    }
}

impl Documented for Parameters {
    const KEYS: &'static [Key] = &[
        FROM,
        TO_OPEN,
        Key::new(
            "plateau_from",
            "strain",
            "windows dgamma from this one on make the plateau of <dy^2>/(2 dgamma), D_e",
        ),
        Key::new(
            "max_window",
            "strain",
            "the longest strain window dgamma measured",
        ),
        Key::new(
            "windows",
            "strain",
            "the windows dgamma whose displacement distribution P(|dy|) is kept",
        ),
    ];
}

/// diffusion.json.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Summary {
    pub from: f64,
    pub plateau_from: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub d_e: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub d_e_error: f64,
    pub plateau_windows: usize,
    pub windows: Vec<f64>,
    #[serde(deserialize_with = "nans_if_null")]
    pub msd_over_2dgamma: Vec<f64>,
    #[serde(deserialize_with = "nans_if_null")]
    pub alpha: Vec<f64>,
    pub samples: Vec<u64>,
}

pub struct Point {
    pub window: f64,
    pub msd_over_2g: f64,
    pub alpha: f64,
    pub samples: u64,
}

impl Diffusion {
    pub fn points(&self) -> Vec<Point> {
        self.acc
            .iter()
            .filter(|(_, a)| a.2 > 0)
            .map(|(&lag, &(s2, s4, n))| {
                let window = lag as f64 * self.frame_strain;
                let m2 = s2 / n as f64;
                let m4 = s4 / n as f64;
                Point {
                    window,
                    msd_over_2g: m2 / (2.0 * window),
                    alpha: if m4 > 0.0 {
                        3.0 * m2 * m2 / m4
                    } else {
                        f64::NAN
                    },
                    samples: n,
                }
            })
            .collect()
    }

    /// `D_e` as the mean of `<dy^2>/(2 dgamma)` over the windows at or
    /// beyond `plateau_from`, with their spread as the error.
    pub fn plateau(&self) -> (f64, f64, usize) {
        let p: Vec<f64> = self
            .points()
            .iter()
            .filter(|p| p.window >= self.plateau_from)
            .map(|p| p.msd_over_2g)
            .collect();
        if p.is_empty() {
            return (f64::NAN, f64::NAN, 0);
        }
        let mean = p.iter().sum::<f64>() / p.len() as f64;
        let sd = (p.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / p.len() as f64).sqrt();
        (mean, sd, p.len())
    }
}

impl Analyzer for Diffusion {
    const NAME: &'static str = "diffusion";
    type Parameters = Parameters;
    type Summary = Summary;

    fn new(c: Parameters) -> Result<Self, ParamError> {
        Ok(Diffusion {
            from: c.from,
            to: c.to,
            plateau_from: c.plateau_from,
            max_window: c.max_window,
            show: c.windows,
            frame_strain: 0.0,
            frames: 0,
            ladder: None,
            acc: Default::default(),
            hist: Vec::new(),
        })
    }

    fn start(&mut self, run: &RunInfo) {
        self.frame_strain = run.frame_strain;
        let max_lag = if run.frame_strain > 0.0 {
            (self.max_window / run.frame_strain).ceil() as u64
        } else {
            1
        };
        let ladder = MultiTau::new(16, max_lag.max(1));
        // The measured lags nearest to the windows to show.
        let lags = ladder.lags();
        for w in &self.show {
            let target = w / run.frame_strain.max(1e-300);
            if let Some(&lag) = lags.iter().min_by(|a, b| {
                ((**a as f64 - target).abs()).total_cmp(&(**b as f64 - target).abs())
            }) {
                self.hist.push((lag, LogBins::new(10)));
            }
        }
        self.ladder = Some(ladder);
    }

    fn frame(&mut self, f: &Frame, _out: &mut Emitter) {
        if f.strain < self.from || f.strain > self.to {
            return;
        }
        self.frames += 1;
        let (acc, hist) = (&mut self.acc, &mut self.hist);
        self.ladder
            .as_mut()
            .expect("started")
            .push(&f.uy, |lag, then, now| {
                let e = acc.entry(lag).or_insert((0.0, 0.0, 0));
                let h = hist.iter_mut().find(|(l, _)| *l == lag).map(|(_, h)| h);
                let mut h = h;
                for (a, b) in then.iter().zip(now) {
                    let d = b - a;
                    let d2 = d * d;
                    e.0 += d2;
                    e.1 += d2 * d2;
                    if let Some(h) = h.as_deref_mut() {
                        h.add(d.abs());
                    }
                }
                e.2 += then.len() as u64;
            });
    }

    fn report(&mut self, out: &mut Emitter) {
        let points = self.points();
        if points.is_empty() {
            return;
        }
        let curve = |y: Vec<f64>, label: &str| Curve {
            x: points.iter().map(|p| p.window).collect(),
            y,
            x_label: "strain window dgamma".into(),
            y_label: label.into(),
            log_x: true,
            log_y: true,
            ..Default::default()
        };
        out.curve(
            "msd",
            curve(
                points.iter().map(|p| p.msd_over_2g).collect(),
                "<dy^2>/(2 dgamma) [D_S^2]",
            ),
        );
        let mut alpha = curve(points.iter().map(|p| p.alpha).collect(), "alpha");
        alpha.log_y = false;
        out.curve("alpha", alpha);
        for (lag, h) in &self.hist {
            let w = *lag as f64 * self.frame_strain;
            out.log_histogram(&format!("p_dy/{w:.3}"), &h.histogram(), "|dy| [D_S]");
        }
        let (d, err, _) = self.plateau();
        if d.is_finite() {
            out.scalar("d_e", d, err, "D_e");
        }
    }

    fn summary(&self) -> Summary {
        let (d, err, n) = self.plateau();
        let points = self.points();
        Summary {
            from: self.from,
            plateau_from: self.plateau_from,
            d_e: d,
            d_e_error: err,
            plateau_windows: n,
            windows: points.iter().map(|p| p.window).collect(),
            msd_over_2dgamma: points.iter().map(|p| p.msd_over_2g).collect(),
            alpha: points.iter().map(|p| p.alpha).collect(),
            samples: points.iter().map(|p| p.samples).collect(),
        }
    }

    fn coverage(&self) -> Option<Coverage> {
        Some(Coverage {
            from: self.from,
            to: self.to,
            samples: self.frames as usize,
            sample: "frames",
        })
    }

    fn units(&self) -> Units {
        let per_strain = "small diameters^2 per unit strain";
        vec![
            ("from", "strain from which frames are used".into()),
            (
                "plateau_from",
                "the strain window from which <dy^2>/(2 dgamma) counts as the plateau".into(),
            ),
            (
                "d_e",
                format!(
                    "D_e, the mean of msd_over_2dgamma over the plateau windows, in {per_strain}"
                ),
            ),
            (
                "d_e_error",
                format!("the standard deviation of those values, in {per_strain}"),
            ),
            (
                "plateau_windows",
                "the number of windows in the plateau".into(),
            ),
            (
                "windows",
                "strain windows dgamma, whole numbers of frame intervals".into(),
            ),
            (
                "msd_over_2dgamma",
                format!(
                    "<dy^2>/(2 dgamma) at each window (dy along the gradient), in {per_strain}"
                ),
            ),
            (
                "alpha",
                "3 <dy^2>^2 / <dy^4> at each window, dimensionless (1 for a Gaussian)".into(),
            ),
            (
                "samples",
                "displacements averaged at each window (particles x time origins)".into(),
            ),
        ]
    }
}
