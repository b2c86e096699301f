//! The analyzer framework: an [`Analyzer`] sees the run info, then the
//! observables and frames of a [`FrameSource`] (live or replayed: it cannot
//! tell), emits generic results through an [`Emitter`], and ends with a
//! JSON summary. [`run`] drives one analyzer and records its results into
//! `<dir>/<name>.mcap` and `<dir>/<name>.json`.

mod command_line;
mod drive;
pub mod params;
pub mod summary;

pub use command_line::{
    AnalyzerArgs, CommandError, EXIT_DEGRADED, EXIT_NO_DATA, main, plug_in_command, run_from_args,
};
pub use drive::{AnalyzeError, Missed, Outcome, RunOptions, run};
pub use params::{ParamError, Params};
pub use summary::{SHARED_UNITS, Units};

use durian_schema::v1::{self, Frame, Observables, RunInfo, result::Value};
use serde::Serialize;
use serde::de::DeserializeOwned;

/// Collects the results an analyzer emits, stamped with where the stream is.
pub struct Emitter {
    analyzer: String,
    pub(crate) step: u64,
    pub(crate) time: f64,
    pub(crate) strain: f64,
    pub(crate) last: bool,
    /// Set once items of the stream were missed: results are marked partial.
    pub(crate) partial: bool,
    /// Reports asked of the analyzer so far, this one included.
    pub(crate) reports: u64,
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
            partial: false,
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
            partial: self.partial,
            value: Some(value),
        });
    }

    /// True for the results emitted once the stream has ended.
    pub fn is_final(&self) -> bool {
        self.last
    }

    /// Whether this report is the first of every `n` (or the final one;
    /// with `n = 0` only the final one): the cadence for bulky results such
    /// as 2D maps, which are most of the bytes, while curves and scalars go
    /// out at every report.
    pub fn every(&self, n: u64) -> bool {
        self.is_final() || (n > 0 && self.reports.saturating_sub(1).is_multiple_of(n))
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

/// An analyzer, and the contract of its output: the name it is registered
/// and recorded under, the parameters it reads and the summary it writes.
/// Readers name the analyzer by its type (`summary::read::<Rheology>(dir)`,
/// `result_path::<Dissipation>(P_GAMMA)`), so that a rename is a compile
/// error rather than a file not found.
pub trait Analyzer: Sized + 'static {
    /// The registered name: launch files' `name`, `<NAME>.json` and
    /// `<NAME>.mcap`, and the root of its results' paths.
    const NAME: &'static str;
    /// Its `[[analyzer]]` keys (`#[serde(deny_unknown_fields, default)]`).
    type Parameters: DeserializeOwned + params::Documented;
    /// The keys of `<NAME>.json` it owns; the framework adds the envelope
    /// ([`summary::Recorded`]).
    type Summary: Serialize + DeserializeOwned;
    /// The analyzer these parameters make, or the key that cannot be used.
    fn new(p: Self::Parameters) -> Result<Self, ParamError>;
    fn start(&mut self, _run: &RunInfo) {}
    fn observables(&mut self, _o: &Observables, _out: &mut Emitter) {}
    fn frame(&mut self, _f: &Frame, _out: &mut Emitter) {}
    /// Results summarising the stream so far: emitted periodically while
    /// the run goes and once more at its end.
    fn report(&mut self, out: &mut Emitter);
    /// The machine-readable summary, written into `<NAME>.json`.
    fn summary(&self) -> Self::Summary;
    /// The unit or meaning of the summary's keys (a key inside an object by
    /// its own name), written with it as `"units"`; [`SHARED_UNITS`] holds
    /// the keys several summaries share.
    fn units(&self) -> Units {
        Vec::new()
    }
    /// What the analyzer averaged over its strain window: a window with
    /// fewer than [`MIN_SAMPLES`] samples is reported as holding no data.
    fn coverage(&self) -> Option<Coverage> {
        None
    }
}

/// The path of result `path` of analyzer `A`, as its results carry it
/// (`dissipation/p_gamma`).
pub fn result_path<A: Analyzer>(path: &str) -> String {
    format!("{}/{path}", A::NAME)
}

/// Analyzer `A`'s results log in run directory `dir`.
pub fn results_log<A: Analyzer>(dir: &std::path::Path) -> std::path::PathBuf {
    dir.join(format!("{}.mcap", A::NAME))
}

/// What the driver sees of an analyzer, whatever its types: the object-safe
/// face of [`Analyzer`], for every type that implements it.
pub trait Driven {
    fn name(&self) -> &'static str;
    fn start(&mut self, run: &RunInfo);
    fn observables(&mut self, o: &Observables, out: &mut Emitter);
    fn frame(&mut self, f: &Frame, out: &mut Emitter);
    fn report(&mut self, out: &mut Emitter);
    fn coverage(&self) -> Option<Coverage>;
    /// The summary inside `envelope`, as `<NAME>.json` holds it.
    fn recorded(&self, envelope: summary::Envelope) -> serde_json::Value;
}

impl<A: Analyzer> Driven for A {
    fn name(&self) -> &'static str {
        A::NAME
    }
    fn start(&mut self, run: &RunInfo) {
        Analyzer::start(self, run);
    }
    fn observables(&mut self, o: &Observables, out: &mut Emitter) {
        Analyzer::observables(self, o, out);
    }
    fn frame(&mut self, f: &Frame, out: &mut Emitter) {
        Analyzer::frame(self, f, out);
    }
    fn report(&mut self, out: &mut Emitter) {
        Analyzer::report(self, out);
    }
    fn coverage(&self) -> Option<Coverage> {
        Analyzer::coverage(self)
    }
    fn recorded(&self, envelope: summary::Envelope) -> serde_json::Value {
        summary::record(A::NAME, envelope, self.summary(), self.units())
    }
}

/// The samples an analyzer's strain window `from..to` held.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Coverage {
    pub from: f64,
    pub to: f64,
    pub samples: usize,
    /// What one sample is ("observables records", "frames").
    pub sample: &'static str,
}

/// Fewer samples than this make no block-averaged error.
pub const MIN_SAMPLES: usize = 16;

/// One entry of the registry: a new analyzer is a file plus one of these.
pub struct Registration {
    pub name: &'static str,
    pub about: &'static str,
    pub build: fn(&Params) -> Result<Box<dyn Driven>, ParamError>,
    /// Its parameters' keys, with their units and meanings.
    pub keys: &'static [params::Key],
    /// Its default parameters.
    pub defaults: fn() -> Params,
}

impl Registration {
    /// The entry of analyzer `A`, under its own name.
    pub const fn of<A: Analyzer>(about: &'static str) -> Self {
        Self {
            name: A::NAME,
            about,
            build: build::<A>,
            keys: <A::Parameters as params::Documented>::KEYS,
            defaults: params::default_table::<A::Parameters>,
        }
    }

    /// Each parameter with its default, as the guide's tables show them.
    pub fn parameters(&self) -> Vec<(params::Key, String)> {
        params::documented(self.keys, &(self.defaults)())
    }
}

/// Analyzer `A` from the TOML table of its parameters.
fn build<A: Analyzer>(p: &Params) -> Result<Box<dyn Driven>, ParamError> {
    Ok(Box::new(A::new(params::parse(p)?)?))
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

    #[test]
    fn with_n_zero_bulky_results_go_out_at_the_last_report_only() {
        let mut out = Emitter::new("test");
        for k in 1..=9 {
            out.reports = k;
            assert!(!out.every(0), "report {k}");
        }
        out.last = true;
        assert!(out.every(0));
    }
}
