//! The analyzer framework: an [`Analyzer`] sees the run info, then the
//! observables and frames of a [`FrameSource`] (live or replayed: it cannot
//! tell), emits generic results through an [`Emitter`], and ends with a
//! JSON summary. [`run`] drives one analyzer and records its results into
//! `<dir>/<name>.mcap` and `<dir>/<name>.json`.

use durian_schema::mcap_log::{LogMessage, LogWriter, WriterOptions};
use durian_schema::source::{FrameSource, Item, SourceError};
use durian_schema::v1::{self, Frame, Observables, RunEnd, RunInfo, result::Value};
use std::path::{Path, PathBuf};

/// Collects the results an analyzer emits, stamped with where the stream is.
pub struct Emitter {
    analyzer: String,
    step: u64,
    time: f64,
    strain: f64,
    last: bool,
    /// Reports asked of the analyzer so far, this one included.
    reports: u64,
    pub results: Vec<v1::Result>,
}

impl Emitter {
    /// An emitter for `analyzer` (the framework makes one per run; a
    /// summary may use its own to reuse the reporting code).
    pub fn new(analyzer: &str) -> Self {
        Self {
            analyzer: analyzer.into(),
            step: 0,
            time: 0.0,
            strain: 0.0,
            last: false,
            reports: 0,
            results: Vec::new(),
        }
    }

    fn push(&mut self, path: &str, value: Value) {
        self.results.push(v1::Result {
            analyzer: self.analyzer.clone(),
            path: format!("{}/{path}", self.analyzer),
            step: self.step,
            time: self.time,
            strain: self.strain,
            r#final: self.last,
            value: Some(value),
        });
    }

    /// True for the results emitted once the stream has ended.
    pub fn is_final(&self) -> bool {
        self.last
    }

    /// Whether this report is the first of every `n` (or the final one):
    /// the cadence for bulky results such as 2D maps, which are most of the
    /// bytes, while curves and scalars go out at every report.
    pub fn every(&self, n: u64) -> bool {
        self.is_final() || self.reports.saturating_sub(1).is_multiple_of(n.max(1))
    }

    pub fn scalar(&mut self, path: &str, value: f64, error: f64, label: &str) {
        self.push(
            path,
            Value::Scalar(v1::Scalar {
                value,
                error,
                label: label.into(),
                unit: String::new(),
            }),
        );
    }

    pub fn point(&mut self, path: &str, x: f64, y: f64, labels: (&str, &str)) {
        self.push(
            path,
            Value::Point(v1::SeriesPoint {
                x,
                y,
                error: 0.0,
                x_label: labels.0.into(),
                y_label: labels.1.into(),
            }),
        );
    }

    pub fn curve(&mut self, path: &str, curve: v1::Curve) {
        self.push(path, Value::Curve(curve));
    }

    pub fn field(&mut self, path: &str, field: v1::Field2D) {
        self.push(path, Value::Field(field));
    }

    pub fn log_histogram(&mut self, path: &str, h: &crate::stats::LogHistogram, x_label: &str) {
        self.push(
            path,
            Value::Histogram(v1::Histogram {
                edges: h.edges.clone(),
                counts: h.density.clone(),
                log_bins: true,
                density: true,
                samples: h.samples,
                x_label: x_label.into(),
                // The density of the quantity, without its unit: P(Gamma).
                y_label: format!("P({})", x_label.split(" [").next().unwrap_or(x_label)),
            }),
        );
    }
}

pub trait Analyzer {
    /// The registered name (also the results' entity-path root).
    fn name(&self) -> &'static str;
    fn start(&mut self, _run: &RunInfo) {}
    fn observables(&mut self, _o: &Observables, _out: &mut Emitter) {}
    fn frame(&mut self, _f: &Frame, _out: &mut Emitter) {}
    /// Results summarising the stream so far: emitted periodically while
    /// the run goes and once more at its end.
    fn report(&mut self, out: &mut Emitter);
    /// The machine-readable summary, written to `<name>.json`.
    fn summary(&self) -> serde_json::Value;
    /// The unit or meaning of the summary's keys (a key inside an object by
    /// its own name), written with it as `"units"`; [`SHARED_UNITS`] holds
    /// the keys several summaries share.
    fn units(&self) -> Units {
        Vec::new()
    }
}

/// (key, unit or meaning) of a summary's entries.
pub type Units = Vec<(&'static str, String)>;

/// Units of keys several summaries share, written where a summary has the
/// key (an analyzer's own entry for it wins). Lengths are in small
/// diameters, times in tau_D = b/k, energies in k (PHYSICS.md).
pub const SHARED_UNITS: &[(&str, &str)] = &[
    (
        "window",
        "strain interval [from, to] of the steady state the statistics are taken over",
    ),
    (
        "shear_rate",
        "the run's shear rate gdot, in 1/tau_D (tau_D = b/k)",
    ),
    ("stride", "every stride-th frame of the window is used"),
    ("frame_strain", "strain between frames"),
    (
        "grid",
        "the oblique grid: spacing (small diameters; L/spacing nodes per side), margin (periodic images, a fraction of the cell per side), fit_k (the wavenumber range of the power-law fits, 1/small diameter)",
    ),
    (
        "tau_angles",
        "the angles theta of the rotated shear fields tau_0, tau_pi8, tau_pi4, in radians",
    ),
    (
        "complete",
        "true if the analyzer read the run to its end record without an error",
    ),
    (
        "note",
        "what the source said about the stream (e.g. a truncated log)",
    ),
];

/// The `"units"` object of `summary`: the shared entries for its keys, then
/// the analyzer's own.
fn units_of(summary: &serde_json::Map<String, serde_json::Value>, own: Units) -> serde_json::Value {
    let mut units = serde_json::Map::new();
    for (key, text) in SHARED_UNITS {
        if summary.contains_key(*key) {
            units.insert((*key).into(), (*text).into());
        }
    }
    for (key, text) in own {
        units.insert(key.into(), text.into());
    }
    serde_json::Value::Object(units)
}

/// An analyzer's parameters: a TOML table (from a launch file or flags).
pub type Params = toml::Table;

/// One entry of the registry: a new analyzer is a file plus one of these.
pub struct Registration {
    pub name: &'static str,
    pub about: &'static str,
    pub build: fn(&Params) -> Result<Box<dyn Analyzer>, String>,
}

/// A float parameter with a default; a wrong type is an error naming the key.
pub fn param_f64(p: &Params, key: &str, default: f64) -> Result<f64, String> {
    match p.get(key) {
        None => Ok(default),
        Some(toml::Value::Float(v)) => Ok(*v),
        Some(toml::Value::Integer(v)) => Ok(*v as f64),
        Some(other) => Err(format!("{key} = {other}: expected a number")),
    }
}

/// The steady-state strain window `from`..`to` (default 0.5..1.5, the thesis's).
pub fn steady_window(p: &Params) -> Result<(f64, f64), String> {
    let from = param_f64(p, "from", 0.5)?;
    let to = param_f64(p, "to", 1.5)?;
    if to.partial_cmp(&from) != Some(std::cmp::Ordering::Greater) {
        return Err(format!(
            "the steady-state window from = {from} to = {to} is empty"
        ));
    }
    Ok((from, to))
}

/// `stride` (default 1): use every stride-th frame.
pub fn stride(p: &Params) -> Result<u64, String> {
    let v = param_f64(p, "stride", 1.0)?;
    match v.partial_cmp(&1.0) {
        Some(std::cmp::Ordering::Less) | None => Err(format!(
            "stride = {v}: use every stride-th frame, at least 1"
        )),
        _ => Ok(v as u64),
    }
}

/// Histogram bins per decade (`bins_per_decade`, default 10).
pub fn bins_per_decade(p: &Params) -> Result<usize, String> {
    let v = param_f64(p, "bins_per_decade", 10.0)?;
    if v.is_nan() || v < 1.0 {
        return Err(format!("bins_per_decade = {v}: need at least 1"));
    }
    Ok(v as usize)
}

/// Rejects keys an analyzer does not know.
pub fn known_keys(p: &Params, keys: &[&str]) -> Result<(), String> {
    match p.keys().find(|k| !keys.contains(&k.as_str())) {
        Some(k) => Err(format!(
            "unknown parameter {k:?} (known: {})",
            keys.join(", ")
        )),
        None => Ok(()),
    }
}

#[derive(Debug, thiserror::Error)]
pub enum AnalyzeError {
    #[error(transparent)]
    Source(#[from] SourceError),
    #[error(transparent)]
    Log(#[from] durian_schema::mcap_log::LogError),
    #[error("{path}: {error}")]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
}

/// What a run of an analyzer produced.
pub struct Outcome {
    pub summary: serde_json::Value,
    pub results: u64,
    pub log: PathBuf,
    pub json: PathBuf,
    /// The stream ended early (e.g. the publisher vanished); what was
    /// computed up to then is still written.
    pub error: Option<AnalyzeError>,
}

/// How a run of an analyzer is set up.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Strain between periodic reports.
    pub report_strain: f64,
    /// Also publish the results on the bus (`durian/<run>/results/<name>`).
    pub publish: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            report_strain: 0.05,
            publish: true,
        }
    }
}

/// Drives `analyzer` over `source`, recording into `dir` (and publishing on
/// the bus). Reports every `report_strain` of strain and at the end.
pub fn run(
    analyzer: &mut dyn Analyzer,
    source: &mut dyn FrameSource,
    dir: &Path,
    options: &RunOptions,
) -> Result<Outcome, AnalyzeError> {
    let report_strain = options.report_strain;
    let name = analyzer.name();
    std::fs::create_dir_all(dir).map_err(|error| AnalyzeError::Io {
        path: dir.into(),
        error,
    })?;
    let log_path = dir.join(format!("{name}.mcap"));
    let json_path = dir.join(format!("{name}.json"));
    let mut log = LogWriter::create(&log_path, WriterOptions::default())?;
    let info = source.run_info().clone();
    log.send(LogMessage::Run(info.clone()))?;
    analyzer.start(&info);
    let mut bus = if options.publish {
        Some(
            durian_schema::bus::ResultsPublisher::new(&source.bus_run_id(), name)
                .map_err(SourceError::from)?,
        )
    } else {
        None
    };
    let mut out = Emitter::new(name);
    let mut results = 0u64;
    let mut next_report = info.initial_strain + report_strain;
    let mut end: Option<RunEnd> = None;
    let mut flush = |out: &mut Emitter, log: &mut LogWriter| -> Result<(), AnalyzeError> {
        for r in out.results.drain(..) {
            results += 1;
            if let Some(bus) = bus.as_mut() {
                // The bus is for viewers: a failure there must not stop the analysis.
                let _ = bus.send(&r);
            }
            log.send(LogMessage::Result(r))?;
        }
        Ok(())
    };
    let error = loop {
        let item = match source.next_item() {
            Ok(Some(item)) => item,
            Ok(None) => break None,
            Err(e) => break Some(AnalyzeError::from(e)),
        };
        match item {
            Item::Observables(o) => {
                (out.step, out.time, out.strain) = (o.step, o.time, o.strain);
                analyzer.observables(&o, &mut out);
            }
            Item::Frame(f) => {
                (out.step, out.time, out.strain) = (f.step, f.time, f.strain);
                analyzer.frame(&f, &mut out);
                if f.strain >= next_report {
                    out.reports += 1;
                    analyzer.report(&mut out);
                    next_report += report_strain;
                }
            }
            Item::End(e) => end = Some(e),
        }
        flush(&mut out, &mut log)?;
    };
    out.last = true;
    out.reports += 1;
    analyzer.report(&mut out);
    flush(&mut out, &mut log)?;
    if let Some(e) = &end {
        log.send(LogMessage::End(e.clone()))?;
    }
    log.finish()?;
    if let Some(bus) = &bus {
        // Samples live in the publisher's memory: stay a moment so that a
        // viewer polling the service picks up the final results.
        bus.linger(std::time::Duration::from_millis(500));
    }
    let mut summary = analyzer.summary();
    if let serde_json::Value::Object(m) = &mut summary {
        m.insert("analyzer".into(), name.into());
        m.insert("run_id".into(), info.run_id.clone().into());
        m.insert("complete".into(), (error.is_none() && end.is_some()).into());
        if let Some(note) = source.note() {
            m.insert("note".into(), note.into());
        }
        let units = units_of(m, analyzer.units());
        m.insert("units".into(), units);
    }
    let text = serde_json::to_string_pretty(&summary).expect("summary serialises");
    std::fs::write(&json_path, text + "\n").map_err(|error| AnalyzeError::Io {
        path: json_path.clone(),
        error,
    })?;
    Ok(Outcome {
        summary,
        results,
        log: log_path,
        json: json_path,
        error,
    })
}

#[cfg(test)]
mod tests {
    use super::Emitter;

    #[test]
    fn bulky_results_go_out_at_the_first_of_every_n_reports_and_the_last() {
        let mut out = Emitter::new("test");
        let due: Vec<bool> = (1..=9)
            .map(|k| {
                out.reports = k;
                out.every(4)
            })
            .collect();
        assert_eq!(
            due,
            [true, false, false, false, true, false, false, false, true]
        );
        out.reports = 3;
        out.last = true;
        assert!(out.every(4));
    }
}
