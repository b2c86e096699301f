//! Any analyzer's generic results in Rerun, with no knowledge of the
//! analyzer: the entity is `results/<result path>`; scalars and series
//! points against strain become time series, histograms bar charts, curves
//! line plots (in log10 coordinates where the curve says so), 2D fields
//! colour-mapped images, tables Markdown.

use crate::colormap::{diverging, quantile, viridis};
use durian_schema::v1::{self, result::Value};
use std::collections::BTreeMap;

/// Which results to show: the heavy field analyzers emit hundreds of
/// entities, so only their headline fields are shown unless asked;
/// everything else (plug-ins included) always is.
#[derive(Clone, Debug)]
pub struct Selection {
    pub show: Vec<String>,
}

/// The field analyzers and their headline results.
const HEAVY: [&str; 2] = ["velocity_field/", "displacement_field/"];
pub const HEADLINES: [&str; 6] = [
    "velocity_field/vy/",
    "velocity_field/eps/",
    "velocity_field/tau_0/spectrum",
    "displacement_field/dgamma_0.01/uy/",
    "displacement_field/dgamma_0.01/eps/",
    "displacement_field/dgamma_0.01/tau_0/spectrum",
];

impl Selection {
    pub fn wants(&self, path: &str) -> bool {
        if !self.show.is_empty() {
            return self.show.iter().any(|p| path.starts_with(p.as_str()));
        }
        !HEAVY.iter().any(|h| path.starts_with(h)) || HEADLINES.iter().any(|h| path.starts_with(h))
    }
}

/// Series points whose x is not the strain are drawn as growing curves.
#[derive(Default)]
pub struct Logger {
    points: BTreeMap<String, Vec<(f64, f64)>>,
    pub logged: u64,
}

fn plot_xy(x: f64, y: f64, log_x: bool, log_y: bool) -> Option<[f32; 2]> {
    let x = if log_x {
        (x > 0.0).then(|| x.log10())?
    } else {
        x
    };
    let y = if log_y {
        (y > 0.0).then(|| y.log10())?
    } else {
        y
    };
    (x.is_finite() && y.is_finite()).then_some([x as f32, -y as f32])
}

/// The points of a curve as strips, broken where a point cannot be drawn.
fn strips(x: &[f64], y: &[f64], log_x: bool, log_y: bool) -> Vec<Vec<[f32; 2]>> {
    let mut out = vec![Vec::new()];
    for (&a, &b) in x.iter().zip(y) {
        match plot_xy(a, b, log_x, log_y) {
            Some(p) => out.last_mut().expect("one").push(p),
            None if !out.last().expect("one").is_empty() => out.push(Vec::new()),
            None => {}
        }
    }
    out.retain(|s| s.len() > 1);
    out
}

/// A field as RGBA rows, top row first (the field's last row: y up).
pub fn field_image(f: &v1::Field2D) -> Vec<u8> {
    let (nx, ny) = (f.nx as usize, f.ny as usize);
    let positive = f.values.iter().filter(|v| v.is_finite()).all(|&v| v >= 0.0);
    let color: Box<dyn Fn(f64) -> [u8; 4]> = if positive {
        // Magnitudes (spectra) span decades: log scale, 1st to 99th percentile.
        let logs = || f.values.iter().filter(|v| **v > 0.0).map(|v| v.log10());
        let (lo, hi) = (quantile(logs(), 0.01), quantile(logs(), 0.99));
        Box::new(move |v: f64| {
            if v > 0.0 {
                viridis(v.log10(), lo, hi)
            } else {
                [0, 0, 0, 0]
            }
        })
    } else {
        let scale = quantile(f.values.iter().map(|v| v.abs()), 0.99);
        Box::new(move |v: f64| diverging(v, scale))
    };
    let mut rgba = Vec::with_capacity(nx * ny * 4);
    for j in (0..ny).rev() {
        for i in 0..nx {
            rgba.extend(color(f.values.get(j * nx + i).copied().unwrap_or(f64::NAN)));
        }
    }
    rgba
}

impl Logger {
    pub fn log(
        &mut self,
        rec: &rerun::RecordingStream,
        r: &v1::Result,
    ) -> rerun::RecordingStreamResult<()> {
        let entity = format!("results/{}", r.path);
        crate::set_strain(rec, r.strain);
        match &r.value {
            Some(Value::Scalar(s)) => rec.log(entity, &rerun::Scalars::single(s.value))?,
            Some(Value::Point(p)) if p.x_label == "strain" => {
                crate::set_strain(rec, p.x);
                rec.log(entity, &rerun::Scalars::single(p.y))?
            }
            Some(Value::Point(p)) => {
                let pts = self.points.entry(entity.clone()).or_default();
                pts.push((p.x, p.y));
                let (x, y): (Vec<f64>, Vec<f64>) = pts.iter().copied().unzip();
                rec.log(
                    entity,
                    &rerun::LineStrips2D::new(strips(&x, &y, false, false)),
                )?
            }
            Some(Value::Histogram(h)) => {
                let axis = |v: f64| if h.log_bins { v.log10() } else { v };
                let centres: Vec<f64> = h
                    .edges
                    .windows(2)
                    .map(|e| 0.5 * (axis(e[0]) + axis(e[1])))
                    .collect();
                // Bars as wide as their bins (on the drawn axis), not 1.
                let widths: Vec<f32> = h
                    .edges
                    .windows(2)
                    .map(|e| (axis(e[1]) - axis(e[0])) as f32)
                    .collect();
                rec.log(
                    entity,
                    &rerun::BarChart::new(h.counts.clone())
                        .with_abscissa(centres)
                        .with_widths(widths),
                )?
            }
            Some(Value::Curve(c)) => {
                let s = strips(&c.x, &c.y, c.log_x, c.log_y);
                rec.log(
                    entity,
                    &rerun::LineStrips2D::new(s).with_colors([[31u8, 119, 180, 255]]),
                )?
            }
            Some(Value::Field(f)) => rec.log(
                entity,
                &rerun::Image::from_rgba32(field_image(f), [f.nx, f.ny]),
            )?,
            Some(Value::Table(t)) => {
                let mut md = String::from("|");
                for c in &t.columns {
                    md += &format!(" {} |", c.name);
                }
                md += "\n|";
                md += &" --- |".repeat(t.columns.len());
                for row in 0..t.rows as usize {
                    md += "\n|";
                    for c in &t.columns {
                        let cell = c
                            .text
                            .get(row)
                            .cloned()
                            .or_else(|| c.values.get(row).map(|v| format!("{v:.6e}")))
                            .unwrap_or_default();
                        md += &format!(" {cell} |");
                    }
                }
                rec.log(entity, &rerun::TextDocument::from_markdown(md))?
            }
            None => return Ok(()),
        }
        self.logged += 1;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_selection_keeps_headlines_and_plugins() {
        let s = Selection { show: vec![] };
        assert!(s.wants("dissipation/p_gamma"));
        assert!(s.wants("my_plugin/anything"));
        assert!(s.wants("velocity_field/vy/correlation"));
        assert!(!s.wants("velocity_field/psi/correlation"));
        assert!(!s.wants("displacement_field/dgamma_0.001/uy/map"));
        let only = Selection {
            show: vec!["rheology/".into()],
        };
        assert!(only.wants("rheology/sigma_xy") && !only.wants("dissipation/p_gamma"));
    }

    #[test]
    fn curves_break_where_log_scales_cannot_draw() {
        let s = strips(
            &[1.0, 10.0, 100.0, 1000.0, 1e4],
            &[1.0, 0.1, -1.0, 0.01, 0.001],
            true,
            true,
        );
        // The negative density splits the curve in two.
        assert_eq!(s.len(), 2, "{s:?}");
        assert_eq!(s[0], vec![[0.0, -0.0], [1.0, 1.0]]);
        assert_eq!(s[1], vec![[3.0, 2.0], [4.0, 3.0]]);
    }

    #[test]
    fn fields_are_drawn_with_y_up_and_nan_transparent() {
        let f = v1::Field2D {
            nx: 2,
            ny: 2,
            values: vec![-1.0, 1.0, f64::NAN, 0.0],
            ..Default::default()
        };
        let img = field_image(&f);
        assert_eq!(img.len(), 16);
        assert_eq!(img[3], 0); // top-left is (0, 1): NaN
        assert_eq!(&img[8..12], &[33, 102, 172, 255]); // bottom-left is (0, 0) = -1
    }
}
