//! The MCAP log of a run: protobuf messages with their descriptor sets as
//! schemas, chunked, compressed and indexed, so generic MCAP tools (the `mcap`
//! CLI, Foxglove, Python's `mcap-protobuf-support`) read it without our code.
//!
//! | topic                       | schema                 | when                      |
//! |-----------------------------|------------------------|---------------------------|
//! | `/durian/run`               | `durian.v1.RunInfo`    | once, first               |
//! | `/durian/observables`       | `durian.v1.Observables`| every observable interval |
//! | `/durian/frames`            | `durian.v1.Frame`      | every frame interval      |
//! | `/durian/results/<analyzer>`| `durian.v1.Result`     | as analyzers emit them    |
//! | `/durian/end`               | `durian.v1.RunEnd`     | once, when the run stops  |
//!
//! The `RunInfo` is also stored as MCAP metadata named `durian.run`, and its
//! message is alone in the first chunk, so a log cut anywhere after that
//! chunk still names its run.
//!
//! Log time is the simulation time: `log_time = round(time / tau_D * 1e9)`,
//! so one tau_D shows as one second in generic viewers, and log time grows
//! with strain (`strain = initial_strain + shear_rate * time`), which is what
//! seeking to a strain relies on.

mod inspect;
mod progress;
mod reader;
mod records;
mod thin;
mod writer;

pub use inspect::{ChannelSummary, Inspection, inspect};
pub use progress::{LogProgress, Progress};
pub use reader::{Entry, LogReader};
pub use thin::drop_frames;
pub use writer::{LogWriter, WriterOptions, WriterStats};

use crate::v1::{Frame, Observables, Result as AnalysisResult, RunEnd, RunInfo};
use std::{fmt, path::PathBuf, str::FromStr};

pub const TOPIC_RUN: &str = "/durian/run";
pub const TOPIC_OBSERVABLES: &str = "/durian/observables";
pub const TOPIC_FRAMES: &str = "/durian/frames";
pub const TOPIC_END: &str = "/durian/end";
pub const TOPIC_RESULTS_PREFIX: &str = "/durian/results/";
/// Name of the MCAP metadata record that repeats the run's `RunInfo`.
pub const METADATA_RUN: &str = "durian.run";

/// One message of a durian log.
#[derive(Clone, Debug, PartialEq)]
pub enum LogMessage {
    Run(RunInfo),
    Observables(Observables),
    Frame(Frame),
    Result(AnalysisResult),
    End(RunEnd),
}

impl LogMessage {
    /// Simulation time of the message (the run info refers to time 0).
    pub fn time(&self) -> f64 {
        match self {
            LogMessage::Run(_) => 0.0,
            LogMessage::Observables(m) => m.time,
            LogMessage::Frame(m) => m.time,
            LogMessage::Result(m) => m.time,
            LogMessage::End(m) => m.time,
        }
    }

    /// Total strain of the message, where it has one.
    pub fn strain(&self) -> Option<f64> {
        match self {
            LogMessage::Run(_) => None,
            LogMessage::Observables(m) => Some(m.strain),
            LogMessage::Frame(m) => Some(m.strain),
            LogMessage::Result(m) => Some(m.strain),
            LogMessage::End(m) => Some(m.strain),
        }
    }

    /// The topic this message is logged on.
    pub fn topic(&self) -> String {
        match self {
            LogMessage::Run(_) => TOPIC_RUN.into(),
            LogMessage::Observables(_) => TOPIC_OBSERVABLES.into(),
            LogMessage::Frame(_) => TOPIC_FRAMES.into(),
            LogMessage::Result(r) => format!("{TOPIC_RESULTS_PREFIX}{}", r.analyzer),
            LogMessage::End(_) => TOPIC_END.into(),
        }
    }

    pub(crate) fn schema_name(&self) -> &'static str {
        match self {
            LogMessage::Run(_) => SCHEMA_RUN,
            LogMessage::Observables(_) => SCHEMA_OBSERVABLES,
            LogMessage::Frame(_) => SCHEMA_FRAME,
            LogMessage::Result(_) => SCHEMA_RESULT,
            LogMessage::End(_) => SCHEMA_END,
        }
    }
}

pub(crate) const SCHEMA_RUN: &str = "durian.v1.RunInfo";
pub(crate) const SCHEMA_OBSERVABLES: &str = "durian.v1.Observables";
pub(crate) const SCHEMA_FRAME: &str = "durian.v1.Frame";
pub(crate) const SCHEMA_RESULT: &str = "durian.v1.Result";
pub(crate) const SCHEMA_END: &str = "durian.v1.RunEnd";

/// Simulation time (tau_D) to MCAP log time (ns).
pub fn log_time(time: f64) -> u64 {
    if time.is_finite() && time > 0.0 {
        (time * 1e9).round() as u64
    } else {
        0
    }
}

/// Chunk compression of a log.
#[derive(
    Clone,
    Copy,
    Debug,
    Default,
    PartialEq,
    Eq,
    serde::Serialize,
    serde::Deserialize,
    clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
pub enum Compression {
    #[default]
    Zstd,
    Lz4,
    None,
}

impl FromStr for Compression {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "zstd" => Ok(Compression::Zstd),
            "lz4" => Ok(Compression::Lz4),
            "none" => Ok(Compression::None),
            other => Err(format!(
                "unknown compression {other:?}: expected zstd, lz4 or none"
            )),
        }
    }
}

impl fmt::Display for Compression {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Compression::Zstd => "zstd",
            Compression::Lz4 => "lz4",
            Compression::None => "none",
        })
    }
}

/// Everything that can go wrong with a log; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("{path}: {error}")]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{path}: the file is empty, not an MCAP log")]
    Empty { path: PathBuf },
    #[error("{path}: not an MCAP file (it does not start with the MCAP magic bytes)")]
    NotMcap { path: PathBuf },
    #[error(
        "{path}: not a durian log: channel {topic:?} (in the record at byte {offset}) has schema {schema:?} (encoding {encoding:?}); durian logs hold only durian.v1.* protobuf messages"
    )]
    Foreign {
        path: PathBuf,
        /// Where the record that declares (or uses) the channel starts.
        offset: u64,
        topic: String,
        schema: String,
        encoding: String,
    },
    #[error(
        "{path}: a message on {topic:?} (in the record at byte {offset}) does not decode as {schema}: {error}"
    )]
    Decode {
        path: PathBuf,
        /// Where the message's record (or the chunk that holds it) starts.
        offset: u64,
        topic: String,
        schema: &'static str,
        error: prost::DecodeError,
    },
    #[error(
        "{path}: the log holds no RunInfo (no /durian/run message in its first {read} bytes{why})"
    )]
    NoRunInfo {
        path: PathBuf,
        /// Bytes read whole.
        read: u64,
        why: &'static str,
    },
    #[error("{path}: cannot seek to strain {strain}: {why}")]
    Seek {
        path: PathBuf,
        strain: f64,
        why: String,
    },
    // The OS's own words ("No space left on device") are the I/O error's,
    // one level below the MCAP error's.
    #[error("{path}: MCAP error: {}", with_causes(error))]
    Mcap {
        path: PathBuf,
        error: mcap::McapError,
    },
    #[error("{path}: the log writer stopped: {why}")]
    WriterStopped { path: PathBuf, why: String },
    /// An operation that needs the whole log met one cut off or damaged.
    #[error("{path}: not complete ({why})")]
    Incomplete { path: PathBuf, why: String },
}

impl LogError {
    /// The kind of the OS's error below this one, if it is one.
    pub fn io_kind(&self) -> Option<std::io::ErrorKind> {
        match self {
            Self::Io { error, .. }
            | Self::Mcap {
                error: mcap::McapError::Io(error),
                ..
            } => Some(error.kind()),
            _ => None,
        }
    }
}

/// The `RunInfo`'s scalar fields as MCAP metadata (string to string), for tools
/// that list metadata without decoding protobuf.
pub fn run_metadata(run: &RunInfo) -> std::collections::BTreeMap<String, String> {
    let mut m = std::collections::BTreeMap::new();
    let mut put = |k: &str, v: String| {
        m.insert(k.to_owned(), v);
    };
    put("run_id", run.run_id.clone());
    put("n", run.n.to_string());
    put("lx", run.lx.to_string());
    put("ly", run.ly.to_string());
    put("phi", run.phi.to_string());
    put("drag", run.drag.clone());
    put("contact", run.contact.clone());
    put("k", run.k.to_string());
    put("b", run.b.to_string());
    put("mass", run.mass.to_string());
    put("dt", run.dt.to_string());
    put("integrator", run.integrator.clone());
    put("shear_rate", run.shear_rate.to_string());
    put("target_strain", run.target_strain.to_string());
    put("seed", run.seed.to_string());
    put("frame_strain", run.frame_strain.to_string());
    put("frame_interval", run.frame_interval.to_string());
    put("observable_interval", run.observable_interval.to_string());
    put("threads", run.threads.to_string());
    put("software_version", run.software_version.clone());
    put("start_time_unix_ns", run.start_time_unix_ns.to_string());
    put("radius_small", run.radius_small.to_string());
    put("radius_large", run.radius_large.to_string());
    put("fraction_large", run.fraction_large.to_string());
    put("initial_strain", run.initial_strain.to_string());
    put("packing", run.packing.clone());
    put("skin", run.skin.to_string());
    m
}

#[cfg(test)]
mod tests;

/// `e` and every error below it, as "outer: inner: innermost".
pub fn with_causes(e: &(dyn std::error::Error + 'static)) -> String {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        text += &format!(": {c}");
        cause = c.source();
    }
    text
}
