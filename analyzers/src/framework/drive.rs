//! Driving one analyzer over a [`FrameSource`]: its results into
//! `<dir>/<name>.mcap` (and the bus, for viewers), its summary into
//! `<dir>/<name>.json`.

use super::summary::Envelope;
use super::{Driven, Emitter};
use durian_schema::mcap_log::{LogMessage, LogWriter, WriterOptions};
use durian_schema::source::{FrameSource, Gap, Item, SourceError, Stream};
use durian_schema::v1::RunEnd;
use std::path::{Path, PathBuf};

/// What an analyzer did not get of its lossless streams: written into its
/// summary as `missed` (and `complete: false`).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Missed {
    pub observables: u64,
    pub frames: u64,
    /// Each gap: the stream, how many items, and the strains it lies between.
    pub gaps: Vec<Gap>,
}

impl Missed {
    fn add(&mut self, gap: Gap) {
        match gap.stream {
            Stream::Observables => self.observables += gap.count,
            Stream::Frames => self.frames += gap.count,
        }
        self.gaps.push(gap);
    }

    pub fn is_empty(&self) -> bool {
        self.gaps.is_empty()
    }

    /// E.g. `5447 observables and 42 frames, at strain 0.1203..0.5000`.
    pub fn describe(&self) -> String {
        let mut what = Vec::new();
        if self.observables > 0 {
            what.push(format!("{} observables", self.observables));
        }
        if self.frames > 0 {
            what.push(format!("{} frames", self.frames));
        }
        let ranges: Vec<String> = self
            .gaps
            .iter()
            .map(|g| format!("{:.4}..{:.4}", g.after, g.before))
            .collect();
        format!("{}, at strain {}", what.join(" and "), ranges.join(", "))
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
    /// Items of the stream that never came (a live reader left behind).
    pub missed: Missed,
    /// What the source said about the stream (e.g. a truncated log).
    pub note: Option<String>,
    /// Why the analyzer's window holds too little to average (said in the
    /// summary as `no_data`).
    pub no_data: Option<String>,
}

/// Why `coverage` is too thin to average, naming the window and the strain
/// the run covered.
fn no_data(coverage: Option<super::Coverage>, covered: Option<(f64, f64)>) -> Option<String> {
    let c = coverage.filter(|c| c.samples < super::MIN_SAMPLES)?;
    let to = if c.to.is_finite() {
        format!("{}", c.to)
    } else {
        "the end".into()
    };
    let run = match covered {
        Some((a, b)) => format!("the run covers strain {a:.4}..{b:.4}"),
        None => "the run brought nothing".into(),
    };
    Some(format!(
        "the strain window {}..{to} holds {} {} (at least {} make a block-averaged error): {run}; choose from/to inside it",
        c.from,
        c.samples,
        c.sample,
        super::MIN_SAMPLES
    ))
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
    analyzer: &mut dyn Driven,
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
    let mut missed = Missed::default();
    // The strain of the first and the last item read.
    let mut covered: Option<(f64, f64)> = None;
    let error = loop {
        let item = match source.next_item() {
            Ok(Some(item)) => item,
            Ok(None) => break None,
            Err(e) => break Some(AnalyzeError::from(e)),
        };
        match item {
            Item::Observables(o) => {
                covered = Some(covered.map_or((o.strain, o.strain), |(a, _)| (a, o.strain)));
                (out.step, out.time, out.strain) = (o.step, o.time, o.strain);
                analyzer.observables(&o, &mut out);
            }
            Item::Frame(f) => {
                covered = Some(covered.map_or((f.strain, f.strain), |(a, _)| (a, f.strain)));
                (out.step, out.time, out.strain) = (f.step, f.time, f.strain);
                analyzer.frame(&f, &mut out);
                if f.strain >= next_report {
                    out.reports += 1;
                    analyzer.report(&mut out);
                    next_report += report_strain;
                }
            }
            Item::Gap(g) => {
                // Every result from here on is computed on partial data.
                out.partial = true;
                missed.add(g);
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
    let no_data = no_data(analyzer.coverage(), covered);
    let complete = error.is_none() && end.is_some() && missed.is_empty();
    let summary = analyzer.recorded(Envelope {
        run_id: info.run_id.clone(),
        complete,
        note: source.note(),
        missed: (!missed.is_empty()).then(|| missed.clone()),
        no_data: no_data.clone(),
    });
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
        missed,
        note: source.note(),
        no_data,
    })
}
