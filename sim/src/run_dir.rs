//! A run directory: `frames.mcap` (the log) and `checkpoint.bin` (the
//! latest checkpoint), created by [`start`] and continued by [`resume`].

use crate::SimParams;
use crate::checkpoint;
use crate::run::{Control, LogSink, Outcome, RunError, Simulation, Sink, Tee};
use durian_schema::mcap_log::{Compression, LogMessage, LogReader, LogWriter, WriterOptions};
use std::path::{Path, PathBuf};

pub const LOG: &str = "frames.mcap";
/// The log a resumed run writes until it is finished (then it replaces
/// [`LOG`]): where a resumed run's progress is.
pub const RESUMING_LOG: &str = "frames.mcap.resuming";
pub const CHECKPOINT: &str = "checkpoint.bin";

fn writer(path: &Path, compression: Compression) -> Result<LogWriter, RunError> {
    Ok(LogWriter::create(
        path,
        WriterOptions {
            compression,
            ..Default::default()
        },
    )?)
}

fn create_dir(dir: &Path) -> Result<(), RunError> {
    std::fs::create_dir_all(dir).map_err(|e| RunError::Setup(format!("{}: {e}", dir.display())))
}

/// Runs `sim` into `dir`, with `extra` sinks beside the log.
pub fn start(
    sim: &mut Simulation,
    dir: &Path,
    control: &mut Control,
    extra: &mut [&mut dyn Sink],
) -> Result<Outcome, RunError> {
    create_dir(dir)?;
    let log = LogSink {
        writer: writer(&dir.join(LOG), sim.res.compression)?,
    };
    control.checkpoint = Some(dir.join(CHECKPOINT));
    run_into(sim, log, control, extra)
}

/// Runs `sim` into `log` and the `extra` sinks, then finishes the log
/// whatever happened to the run: it holds all there is.
fn run_into(
    sim: &mut Simulation,
    mut log: LogSink,
    control: &Control,
    extra: &mut [&mut dyn Sink],
) -> Result<Outcome, RunError> {
    let outcome = sim.run(
        &mut Tee {
            first: &mut log,
            rest: extra,
        },
        control,
    );
    let finished = log.writer.finish();
    let outcome = outcome?;
    finished?;
    Ok(outcome)
}

/// Continues the run in `dir` from its checkpoint. The new log holds the
/// old log's messages up to the checkpoint, then the continuation; it
/// replaces the old log only once it is finished, so nothing recorded is
/// ever lost.
pub fn resume(
    dir: &Path,
    control: &mut Control,
    extra: &mut [&mut dyn Sink],
) -> Result<Outcome, RunError> {
    let ck_path = dir.join(CHECKPOINT);
    let ck = checkpoint::read(&ck_path)?;
    let old_path = dir.join(LOG);
    let mut old = LogReader::open(&old_path)?;
    let info = old.run_info()?.clone();
    if info.run_id != ck.header.run_id {
        return Err(RunError::Setup(format!(
            "{} belongs to run {} but {} to run {}: the folder mixes two runs, and a run resumes from its own log and checkpoint",
            ck_path.display(),
            ck.header.run_id,
            old_path.display(),
            info.run_id
        )));
    }
    let step = ck.header.step;
    let params: SimParams = serde_json::from_value(ck.header.params.clone())
        .map_err(|e| RunError::Setup(format!("{}: parameters: {e}", ck_path.display())))?;
    let res = params.resolve()?;
    let new_path: PathBuf = dir.join(RESUMING_LOG);
    let mut log = LogSink {
        writer: writer(&new_path, res.compression)?,
    };
    while let Some(entry) = old.next_entry() {
        let message = entry?.message;
        let keep = match &message {
            LogMessage::Run(_) => true,
            LogMessage::Observables(o) => o.step < step,
            LogMessage::Frame(f) => f.step < step,
            // Results belong to analyzers' own logs; an old end record is replaced.
            LogMessage::Result(_) | LogMessage::End(_) => false,
        };
        if keep {
            log.writer.send(message)?;
        }
    }
    if let Some(why) = old.truncation() {
        eprintln!("durian: {why}");
    }
    let mut sim = Simulation::from_resolved_checkpoint(res, ck, info)?;
    control.checkpoint = Some(ck_path);
    let outcome = run_into(&mut sim, log, control, extra)?;
    std::fs::rename(&new_path, &old_path)
        .map_err(|e| RunError::Setup(format!("{}: {e}", old_path.display())))?;
    Ok(outcome)
}
