//! vacf: the temporal autocorrelation of the non-affine velocity along the
//! gradient, `C'_vy(dt) = <dv_y(t) dv_y(t + dt)> / <dv_y^2>`, over
//! multi-origin windows, against dt and against the strain window
//! `dgamma = gdot dt`, and the strain `dgamma*` where it falls to 1/e
//! (thesis Fig 4.5). This follows particles (Lagrangian); velocity_field
//! measures the thesis's own Eulerian form, eq. 4.1, at fixed positions
//! with the same [`Autocorrelation`].

use crate::framework::params::STEADY_FROM;
use crate::framework::params::{Documented, FROM, Key, TO_OPEN};
use crate::framework::{Analyzer, Coverage, Emitter, ParamError, Units};
use crate::nan_as_null::nans_if_null;
use crate::windows::MultiTau;
use durian_schema::v1::{Curve, Frame, RunInfo};
use serde::{Deserialize, Serialize};

pub struct Vacf {
    from: f64,
    /// Frames after this strain are not used.
    to: f64,
    max_window: f64,
    frame_strain: f64,
    /// Frames of the window used.
    frames: u64,
    frame_time: f64,
    correlation: Option<Autocorrelation>,
}

/// `<a(t) a(t + dt)> / <a^2>` of a column of values (particles, or nodes
/// fixed in space) over every time origin, by a multiple-tau ladder. NaN
/// entries (a node no particle covered) are left out of the sums.
pub struct Autocorrelation {
    ladder: MultiTau,
    /// Per lag (pushes): sum of products and samples.
    acc: std::collections::BTreeMap<u64, (f64, u64)>,
    zero: (f64, u64),
}

impl Autocorrelation {
    /// Lags up to at least `max_lag` pushes.
    pub fn new(max_lag: u64) -> Self {
        Self {
            ladder: MultiTau::new(16, max_lag.max(1)),
            acc: Default::default(),
            zero: (0.0, 0),
        }
    }

    pub fn push(&mut self, values: &[f64]) {
        let finite = values.iter().filter(|v| v.is_finite());
        self.zero.0 += finite.clone().map(|v| v * v).sum::<f64>();
        self.zero.1 += finite.count() as u64;
        let acc = &mut self.acc;
        self.ladder.push(values, |lag, then, now| {
            // Summed per origin and then added, as before NaN was allowed,
            // so that the particles' curve is bit for bit what it was.
            let (mut sum, mut n) = (0.0, 0);
            for p in then.iter().zip(now).map(|(a, b)| a * b) {
                if p.is_finite() {
                    sum += p;
                    n += 1;
                }
            }
            let e = acc.entry(lag).or_insert((0.0, 0));
            e.0 += sum;
            e.1 += n;
        });
    }

    /// (lag x `per_push`, C/C0) for every measured lag, (0, 1) first.
    pub fn curve(&self, per_push: f64) -> Vec<(f64, f64)> {
        let c0 = self.zero.0 / self.zero.1.max(1) as f64;
        std::iter::once((0.0, 1.0))
            .chain(
                self.acc
                    .iter()
                    .filter(|(_, a)| a.1 > 0)
                    .map(|(&lag, &(s, n))| (lag as f64 * per_push, s / n as f64 / c0)),
            )
            .collect()
    }
}

/// A correlation against the strain lag, as a result.
pub fn strain_lag_curve(c: &[(f64, f64)], y_label: &str) -> Curve {
    Curve {
        x: c.iter().map(|p| p.0).collect(),
        y: c.iter().map(|p| p.1).collect(),
        x_label: "strain lag dgamma".into(),
        y_label: y_label.into(),
        log_x: true,
        ..Default::default()
    }
}

/// The first lag of `curve` where it falls below 1/e, interpolated linearly.
pub fn crossing(curve: &[(f64, f64)]) -> Option<f64> {
    let target = (-1.0f64).exp();
    curve.windows(2).find(|w| w[1].1 < target).map(|w| {
        let ((x0, y0), (x1, y1)) = (w[0], w[1]);
        x0 + (y0 - target) / (y0 - y1) * (x1 - x0)
    })
}

/// vacf's parameters.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Parameters {
    /// Frames from this strain on are used.
    pub from: f64,
    /// Frames after this strain are not used.
    pub to: f64,
    /// The longest strain window measured.
    pub max_window: f64,
}

impl Default for Parameters {
    fn default() -> Self {
        Self {
            from: STEADY_FROM,
            to: f64::INFINITY,
            max_window: 0.5,
        }
    }
}

impl Documented for Parameters {
    const KEYS: &'static [Key] = &[
        FROM,
        TO_OPEN,
        Key::new(
            "max_window",
            "strain",
            "the longest strain window dgamma of C'_vy",
        ),
    ];
}

/// vacf.json.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Summary {
    pub from: f64,
    /// None where C'_vy does not fall to 1/e within max_window.
    pub dgamma_star: Option<f64>,
    pub windows: Vec<f64>,
    #[serde(deserialize_with = "nans_if_null")]
    pub c_vy: Vec<f64>,
}

impl Vacf {
    /// (dgamma, C/C0) for every measured window.
    pub fn curve(&self) -> Vec<(f64, f64)> {
        self.correlation
            .as_ref()
            .map_or_else(|| vec![(0.0, 1.0)], |c| c.curve(self.frame_strain))
    }

    /// The first window where C falls below 1/e, interpolated linearly.
    pub fn crossing(&self) -> Option<f64> {
        crossing(&self.curve())
    }
}

impl Analyzer for Vacf {
    const NAME: &'static str = "vacf";
    type Parameters = Parameters;
    type Summary = Summary;

    fn new(c: Parameters) -> Result<Self, ParamError> {
        Ok(Vacf {
            from: c.from,
            to: c.to,
            max_window: c.max_window,
            frame_strain: 0.0,
            frames: 0,
            frame_time: 0.0,
            correlation: None,
        })
    }

    fn start(&mut self, run: &RunInfo) {
        self.frame_strain = run.frame_strain;
        self.frame_time = run.frame_interval as f64 * run.dt;
        let max_lag = if run.frame_strain > 0.0 {
            (self.max_window / run.frame_strain).ceil() as u64
        } else {
            1
        };
        self.correlation = Some(Autocorrelation::new(max_lag));
    }

    fn frame(&mut self, f: &Frame, _out: &mut Emitter) {
        if f.strain < self.from || f.strain > self.to || f.vy.is_empty() {
            return;
        }
        self.frames += 1;
        self.correlation.as_mut().expect("started").push(&f.vy);
    }

    fn report(&mut self, out: &mut Emitter) {
        let c = self.curve();
        if c.len() < 2 {
            return;
        }
        let scale = self.frame_time / self.frame_strain.max(1e-300);
        out.curve("c_vy_strain", strain_lag_curve(&c, "C'_vy"));
        out.curve(
            "c_vy_time",
            Curve {
                x: c.iter().map(|p| p.0 * scale).collect(),
                y: c.iter().map(|p| p.1).collect(),
                x_label: "time lag dt [tau_D]".into(),
                y_label: "C'_vy".into(),
                log_x: true,
                ..Default::default()
            },
        );
        if let Some(g) = self.crossing() {
            out.scalar("dgamma_star", g, 0.0, "dgamma*");
        }
    }

    fn summary(&self) -> Summary {
        let c = self.curve();
        Summary {
            from: self.from,
            dgamma_star: self.crossing(),
            windows: c.iter().map(|p| p.0).collect(),
            c_vy: c.iter().map(|p| p.1).collect(),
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
        vec![
            ("from", "strain from which frames are used".into()),
            ("dgamma_star", "the strain window dgamma = gdot dt at which C'_vy falls to 1/e (null if it does not within max_window)".into()),
            ("windows", "strain windows dgamma = gdot dt of c_vy, whole numbers of frame intervals (0 first)".into()),
            ("c_vy", "C'_vy = <dv_y(t) dv_y(t + dt)> / <dv_y^2> at each window, dimensionless".into()),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_exponential_curve_crosses_one_over_e_at_its_decay_strain() {
        let c: Vec<(f64, f64)> = (0..200)
            .map(|k| {
                let g = k as f64 * 1e-3;
                (g, (-g / 0.02).exp())
            })
            .collect();
        let star = crossing(&c).unwrap();
        // Linear interpolation between samples 1e-3 apart: off by < 1e-5.
        assert!((star - 0.02).abs() < 1e-5, "{star}");
        assert_eq!(crossing(&c[..15]), None, "no crossing before 0.015");
    }

    #[test]
    fn the_autocorrelation_of_an_alternating_column_alternates_exactly() {
        // v_t = (-1)^t (2, -3): C(lag) / C(0) = (-1)^lag at every lag.
        let mut a = Autocorrelation::new(40);
        for t in 0..200 {
            let s = if t % 2 == 0 { 1.0 } else { -1.0 };
            a.push(&[2.0 * s, -3.0 * s, f64::NAN]);
        }
        let curve = a.curve(1e-3);
        assert!(curve.len() > 20, "{} lags", curve.len());
        for &(dgamma, c) in &curve {
            let lag = (dgamma / 1e-3).round() as i64;
            let want = if lag % 2 == 0 { 1.0 } else { -1.0 };
            assert!((c - want).abs() < 1e-12, "lag {lag}: {c}");
        }
    }
}
