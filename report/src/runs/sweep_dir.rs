//! A sweep's directory read run by run: finished runs from their digests
//! (or their files, where a digest is missing or older), unfinished and
//! degraded ones named.

use super::digest_file::{DIGEST, DIGEST_VERSION, DigestFile, RunSummary};
use super::from_files::digest;
use std::path::{Path, PathBuf};

/// What a run directory holds, for the report.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum State {
    Finished,
    Unfinished,
    /// Finished, but an analyzer missed items of the live stream (its
    /// summary lists them; the sweep marks the run `degraded`).
    Degraded,
}

/// A finished run has the sweep's `done` marker, or (for a run made by
/// `durian launch`) summaries that all say complete and a log whose shear
/// reached its target. A sweep's run (its launch file `<dir>.toml` beside
/// it) is finished only with `done`: a resumed one has complete summaries
/// of its last sitting and a complete log while its analyses are being
/// redone by replay.
fn state(d: &Path) -> State {
    /// Of any summary (a plug-in's too) only whether it is complete.
    #[derive(serde::Deserialize)]
    struct Complete {
        #[serde(default)]
        complete: bool,
        #[serde(default)]
        missed: Option<serde::de::IgnoredAny>,
    }
    let summaries: Vec<Complete> = std::fs::read_dir(d)
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .filter_map(|p| serde_json::from_str(&std::fs::read_to_string(p).ok()?).ok())
        .collect();
    let in_sweep = d.with_extension("toml").is_file();
    if d.join("degraded").exists() || summaries.iter().any(|s| s.missed.is_some()) {
        State::Degraded
    } else if d.join("done").exists()
        || (!in_sweep
            && !summaries.is_empty()
            && summaries.iter().all(|s| s.complete)
            // An interrupted run ends too, and its analyzers read it to
            // that end: complete summaries of a shear that stopped short.
            && durian_schema::mcap_log::inspect(d.join("frames.mcap"))
                .is_ok_and(|i| i.shear_completed()))
    {
        State::Finished
    } else {
        State::Unfinished
    }
}

/// The run directories of a sweep: those the report uses and those it
/// leaves out (and says so).
pub struct Runs {
    pub finished: Vec<RunSummary>,
    pub unfinished: Vec<PathBuf>,
    pub degraded: Vec<PathBuf>,
}

/// The run directories under `dir` (folders with frames.mcap or a digest),
/// sorted: the finished ones read, the unfinished and degraded ones named.
pub fn read(dir: &Path) -> Result<Runs, String> {
    let mut out = Vec::new();
    let entries = std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut all: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("frames.mcap").exists() || p.join(DIGEST).exists())
        .collect();
    all.sort();
    let (mut dirs, mut unfinished, mut degraded) = (Vec::new(), Vec::new(), Vec::new());
    for d in all {
        match state(&d) {
            State::Finished => dirs.push(d),
            State::Unfinished => unfinished.push(d),
            State::Degraded => degraded.push(d),
        }
    }
    let mut old = Vec::new();
    let outside = crate::cost::read_sweep_sittings(dir)?;
    for d in dirs {
        let mut run = digest_or_read(&d, &mut old)?;
        let name = d.file_name().and_then(|n| n.to_str()).unwrap_or_default();
        if let (Some(cost), Some(sittings)) = (run.cost.as_mut(), outside.get(name)) {
            cost.add_outside_sittings(sittings);
        }
        out.push(run);
    }
    if !old.is_empty() {
        eprintln!(
            "durian report: {} digests of an older version (current {DIGEST_VERSION}) and no log to read again, e.g. {}: what they lack is left out",
            old.len(),
            old[0].display()
        );
    }
    if out.is_empty() {
        let mut left = String::new();
        if !unfinished.is_empty() {
            left += &format!("; {} unfinished", unfinished.len());
        }
        if !degraded.is_empty() {
            left += &format!("; {} degraded", degraded.len());
        }
        return Err(format!(
            "{}: no finished run directories (folders with frames.mcap or {DIGEST}{left})",
            dir.display(),
        ));
    }
    Ok(Runs {
        finished: out,
        unfinished,
        degraded,
    })
}

/// A finished run's summary: its digest where that is current (or the
/// run's files are gone), else read from its files and the digest written.
/// A digest kept as it is for want of its logs is added to `old`.
fn digest_or_read(d: &Path, old: &mut Vec<PathBuf>) -> Result<RunSummary, String> {
    let path = d.join(DIGEST);
    let kept = std::fs::read_to_string(&path).ok().map(|t| {
        serde_json::from_str::<DigestFile>(&t).map_err(|e| format!("{}: {e}", path.display()))
    });
    let has_files = d.join("frames.mcap").exists();
    match kept {
        Some(Ok(f)) if f.version == DIGEST_VERSION || !has_files => {
            if f.version != DIGEST_VERSION {
                old.push(path.clone());
            }
            Ok(RunSummary {
                dir: d.into(),
                ..f.run
            })
        }
        Some(Err(e)) if !has_files => Err(e),
        _ => digest(d),
    }
}

#[cfg(test)]
mod tests {
    use super::{State, state};

    #[test]
    fn a_sweep_run_is_finished_only_with_its_done_marker() {
        let sweep = std::env::temp_dir().join(format!("durian-sweep-dir-{}", std::process::id()));
        let run = sweep.join("mean-n300-g1e-2-s1");
        std::fs::create_dir_all(&run).unwrap();
        std::fs::write(sweep.join("mean-n300-g1e-2-s1.toml"), "").unwrap();
        // A shear that reached its end, and its last sitting's summaries,
        // complete, while its analyses are being redone: what a launch
        // run counts as finished.
        use durian_schema::mcap_log::{LogMessage, LogWriter, WriterOptions};
        use durian_schema::v1::{EndReason, RunEnd, RunInfo};
        let mut log = LogWriter::create(run.join("frames.mcap"), WriterOptions::default()).unwrap();
        log.send(LogMessage::Run(RunInfo::default())).unwrap();
        log.send(LogMessage::End(RunEnd {
            reason: EndReason::Completed.as_str().into(),
            reason_code: EndReason::Completed as i32,
            ..Default::default()
        }))
        .unwrap();
        log.finish().unwrap();
        std::fs::write(run.join("rheology.json"), r#"{"complete": true}"#).unwrap();
        let looks_done = durian_schema::mcap_log::inspect(run.join("frames.mcap")).unwrap();
        assert!(looks_done.shear_completed());
        let before = state(&run);
        std::fs::write(run.join("done"), "").unwrap();
        let after = state(&run);
        std::fs::remove_dir_all(&sweep).unwrap();
        assert_eq!((before, after), (State::Unfinished, State::Finished));
    }
}
