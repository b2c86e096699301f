//! Any analyzer's generic results in Rerun, drawn from the result alone
//! (the only analyzer names known here are those of the two field analyzers
//! in [`Selection`], whose hundreds of entities are cut to their headlines
//! by default): the entity is `results/<result path>`; scalars and series
//! points against strain become time series; curves, histograms, growing
//! series and 2D fields become plots rendered by the report's plotting code
//! (Rerun's own views draw no axes for an x-y curve and no colour bar for an
//! image): axes with ticks and the analyzer's labels, log axes where the
//! result says so, fits with their exponents, maps with a colour bar. Tables
//! become Markdown.

use durian_analyzers::displacement_field::{self, DisplacementField};
use durian_analyzers::framework::Analyzer;
use durian_analyzers::velocity_field::{self, VelocityField};
use durian_report::plots::{self, Map, Plot, Series};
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
const HEAVY: [(&str, &[&str]); 2] = [
    (VelocityField::NAME, &velocity_field::HEADLINES),
    (DisplacementField::NAME, &displacement_field::HEADLINES),
];

impl Selection {
    pub fn wants(&self, path: &str) -> bool {
        if !self.show.is_empty() {
            return self.show.iter().any(|p| path.starts_with(p.as_str()));
        }
        let below = |name: &str| path.strip_prefix(name)?.strip_prefix('/');
        match HEAVY
            .iter()
            .find_map(|(name, heads)| Some((below(name)?, heads)))
        {
            None => true,
            Some((rest, heads)) => heads.iter().any(|h| rest.starts_with(h)),
        }
    }
}

/// The pixel size of a rendered plot (the views scale it to their panel).
const PLOT_SIZE: (u32, u32) = (720, 480);

/// Series points whose x is not the strain are drawn as growing curves.
#[derive(Default)]
pub struct Logger {
    points: BTreeMap<String, Vec<(f64, f64)>>,
    /// The latest rendering of each plotted result, by result path.
    latest: BTreeMap<String, Vec<u8>>,
    pub logged: u64,
}

/// A curve as a plot: its points, and its power-law fit (if the analyzer
/// made one) as a dashed line over the fitted range, labelled with the
/// exponent and its error.
pub fn curve_plot<'a>(path: &'a str, c: &'a v1::Curve) -> Plot<'a> {
    let mut series = vec![Series {
        label: if c.label.is_empty() {
            c.y_label.clone()
        } else {
            c.label.clone()
        },
        points: c.x.iter().copied().zip(c.y.iter().copied()).collect(),
        ..Default::default()
    }];
    if let Some(f) = &c.fit {
        let line = |x: f64| (x, f.prefactor * x.powf(f.exponent));
        let x_name = c.x_label.split(" [").next().unwrap_or("x");
        series.push(Series {
            label: format!("fit: {x_name}^({:.2} ± {:.2})", f.exponent, f.error),
            points: vec![line(f.x_min), line(f.x_max)],
            color: Some((214, 39, 40)),
            dashed: true,
            ..Default::default()
        });
    }
    Plot {
        title: path,
        x_label: &c.x_label,
        y_label: &c.y_label,
        log_x: c.log_x,
        log_y: c.log_y,
        series,
    }
}

/// A histogram as a plot of its density at the bin centres (geometric
/// centres on log bins, which are then drawn log-log).
pub fn histogram_plot<'a>(path: &'a str, h: &'a v1::Histogram) -> Plot<'a> {
    let centre = |e: &[f64]| {
        if h.log_bins {
            (e[0] * e[1]).sqrt()
        } else {
            0.5 * (e[0] + e[1])
        }
    };
    let points = h
        .edges
        .windows(2)
        .map(centre)
        .zip(h.counts.iter().copied())
        .filter(|&(_, y)| !h.log_bins || y > 0.0)
        .collect();
    Plot {
        title: path,
        x_label: &h.x_label,
        y_label: &h.y_label,
        log_x: h.log_bins,
        log_y: h.log_bins,
        series: vec![Series {
            label: format!("{} ({} samples)", h.y_label, h.samples),
            points,
            markers: true,
            ..Default::default()
        }],
    }
}

/// A field as a colour map with a colour bar.
pub fn field_map<'a>(path: &'a str, f: &'a v1::Field2D) -> Map<'a> {
    Map {
        title: path,
        x_label: &f.x_label,
        y_label: &f.y_label,
        value_label: &f.label,
        nx: f.nx as usize,
        ny: f.ny as usize,
        values: &f.values,
        origin: (f.origin_x, f.origin_y),
        e1: (f.e1_x, f.e1_y),
        e2: (f.e2_x, f.e2_y),
    }
}

fn image(png: &[u8]) -> rerun::EncodedImage {
    rerun::EncodedImage::new(png.to_vec()).with_media_type(rerun::components::MediaType::png())
}

/// Why a result could not be shown.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error(transparent)]
    Rerun(#[from] rerun::RecordingStreamError),
    #[error("drawing {0}: {1}")]
    Plot(String, String),
}

impl Logger {
    /// Writes the latest rendering of every plot as `dir/<result path>.png`.
    pub fn write_plots(&self, dir: &std::path::Path) -> std::io::Result<()> {
        for (path, png) in &self.latest {
            let file = dir.join(format!("{path}.png"));
            if let Some(parent) = file.parent() {
                std::fs::create_dir_all(parent)?;
            }
            std::fs::write(&file, png)?;
        }
        Ok(())
    }

    /// Logs a batch of results in order. A plot is drawn only from the last
    /// result of its path in the batch: a later curve, histogram, field or
    /// table replaces an earlier one, and a growing series is drawn once
    /// with all its new points (rendering is what costs, and a burst of
    /// reports must not hold up the bus).
    pub fn log_batch(
        &mut self,
        rec: &rerun::RecordingStream,
        batch: &[v1::Result],
    ) -> Vec<LogError> {
        let mut last = BTreeMap::new();
        for (i, r) in batch.iter().enumerate() {
            last.insert(r.path.as_str(), i);
        }
        let mut errors = Vec::new();
        for (i, r) in batch.iter().enumerate() {
            let latest = last[r.path.as_str()] == i;
            if let Err(e) = self.log(rec, r, latest) {
                errors.push(e);
            }
        }
        errors
    }

    /// Logs one result; `latest: false` says a later one of the same path
    /// follows, so nothing is drawn (a series point is only kept).
    fn log(
        &mut self,
        rec: &rerun::RecordingStream,
        r: &v1::Result,
        latest: bool,
    ) -> Result<(), LogError> {
        let entity = format!("results/{}", r.path);
        // Plots are drawn; scalars and series against strain are not.
        let drawn = match &r.value {
            Some(Value::Scalar(_)) | None => false,
            Some(Value::Point(p)) => p.x_label != "strain",
            Some(_) => true,
        };
        if !latest && drawn {
            if let Some(Value::Point(p)) = &r.value {
                self.points.entry(entity).or_default().push((p.x, p.y));
            }
            return Ok(());
        }
        let latest = &mut self.latest;
        let mut plot = |png: Result<Vec<u8>, String>| {
            let png = png.map_err(|e| LogError::Plot(r.path.clone(), e))?;
            let img = image(&png);
            latest.insert(r.path.clone(), png);
            Ok::<_, LogError>(img)
        };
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
                let growing = Plot {
                    title: &r.path,
                    x_label: &p.x_label,
                    y_label: &p.y_label,
                    log_x: false,
                    log_y: false,
                    series: vec![Series {
                        label: p.y_label.clone(),
                        points: pts.clone(),
                        ..Default::default()
                    }],
                };
                rec.log(entity, &plot(plots::plot_png(&growing, PLOT_SIZE))?)?
            }
            Some(Value::Histogram(h)) => rec.log(
                entity,
                &plot(plots::plot_png(&histogram_plot(&r.path, h), PLOT_SIZE))?,
            )?,
            Some(Value::Curve(c)) => rec.log(
                entity,
                &plot(plots::plot_png(&curve_plot(&r.path, c), PLOT_SIZE))?,
            )?,
            Some(Value::Field(f)) => rec.log(
                entity,
                &plot(plots::map_png(&field_map(&r.path, f), (640, 520)))?,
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
    fn a_fitted_curve_is_drawn_with_its_power_law_over_the_fitted_range() {
        let c = v1::Curve {
            x: vec![0.5, 1.0, 2.0],
            y: vec![12.0, 3.0, 0.75],
            x_label: "k [1/D_S]".into(),
            y_label: "S_vy(k) along kx".into(),
            log_x: true,
            log_y: true,
            fit: Some(v1::PowerLawFit {
                exponent: -2.0,
                error: 0.05,
                prefactor: 3.0,
                x_min: 0.5,
                x_max: 2.0,
            }),
            ..Default::default()
        };
        let p = curve_plot("velocity_field/vy/spectrum_kx", &c);
        assert!(p.log_x && p.log_y);
        assert_eq!(p.series.len(), 2);
        assert_eq!(p.series[1].points, vec![(0.5, 12.0), (2.0, 0.75)]);
        assert_eq!(p.series[1].label, "fit: k^(-2.00 ± 0.05)");
    }

    #[test]
    fn log_binned_densities_sit_at_geometric_bin_centres_and_empty_bins_go() {
        let h = v1::Histogram {
            edges: vec![1.0, 10.0, 100.0, 1000.0],
            counts: vec![0.09, 0.0, 9e-5],
            log_bins: true,
            density: true,
            samples: 100,
            ..Default::default()
        };
        let p = histogram_plot("dissipation/p_gamma", &h);
        let xs: Vec<f64> = p.series[0].points.iter().map(|q| q.0).collect();
        assert_eq!(xs.len(), 2);
        assert!((xs[0] - 10f64.sqrt()).abs() < 1e-12 && (xs[1] - 1e5f64.sqrt()).abs() < 1e-9);
        assert!(p.log_x && p.log_y);
    }
}
