//! The local pool: a sweep's unfinished runs, `jobs` at a time, each a
//! `durian launch` supervised as a [`Process`] (its own process group, its
//! output in `<sweep dir>/<run>.log`), with one status line for them all.
//! A run's progress is read from its log as the simulator writes it. An
//! unfinished run continues from its last checkpoint (`launch --resume`).

use super::plan::{Run, Sweep};
use crate::status_line::{self, StatusLine};
use crate::supervise::{Process, Role, interrupt_all};
use anyhow::{Context, bail};
use durian_schema::mcap_log::{LogProgress, Progress};
use std::process::ExitStatus;
use std::time::{Duration, Instant};

/// A run of the pool that is going.
struct Going<'a> {
    run: &'a Run,
    process: Process,
    started: Instant,
    /// This sitting's start (unix seconds), the key of its line in the
    /// run's sittings record, and when that line was last written.
    sitting: u64,
    recorded: Instant,
    /// This sitting has its line in the record.
    has_line: bool,
    log: Follower,
}

impl Going<'_> {
    /// Writes this sitting's wall time into the run's record (the run's
    /// cost in its digest adds its sittings up).
    fn record(&mut self, sweep: &Sweep) {
        self.recorded = Instant::now();
        let dir = sweep.run_dir(self.run);
        let seconds = self.started.elapsed().as_secs_f64();
        let new = !self.has_line;
        let recorded = std::fs::create_dir_all(&dir)
            .and_then(|()| durian_report::cost::record_sitting(&dir, self.sitting, seconds, new));
        self.has_line |= recorded.is_ok();
        if let Err(e) = recorded {
            status_line::note(&format!(
                "durian: WARNING: {}: its wall time is not recorded: {e}",
                self.run.name
            ));
        }
    }
}

/// Starts run `run` as a `durian launch` in its own process group.
fn start(sweep: &Sweep, run: &Run) -> anyhow::Result<Process> {
    let rd = sweep.run_dir(run);
    let launch = sweep.run_file(run, "toml");
    // An unfinished run (the sweep was stopped or killed) continues from its
    // last checkpoint, or only has its analyses run again if its shear was
    // done, when its launch file is unchanged; otherwise it starts again
    // from scratch.
    let log = rd.join("frames.mcap");
    let shear_done = || durian_schema::mcap_log::inspect(&log).is_ok_and(|i| i.shear_completed());
    let resumable = std::fs::read_to_string(&launch).is_ok_and(|text| same_run(&text, &run.launch))
        && log.exists()
        && (rd.join("checkpoint.bin").exists() || shear_done());
    if rd.exists() && !resumable {
        std::fs::remove_dir_all(&rd).with_context(|| rd.display().to_string())?;
    }
    std::fs::create_dir_all(&sweep.dir).with_context(|| sweep.dir.display().to_string())?;
    std::fs::write(&launch, &run.launch).with_context(|| launch.display().to_string())?;
    let mut command = crate::consumers::durian();
    command.arg("launch").arg(&launch).arg("--run-dir").arg(&rd);
    if resumable {
        command.arg("--resume");
    }
    // Its output goes to `<sweep dir>/<run>.log`, beside its directory.
    Process::spawn(&run.name, Role::Source, command, &sweep.dir, &[])
}

/// Whether two launch files make the same run: equal but for the thread
/// counts, which the results do not depend on (a sweep resumed with another
/// `--jobs` shares the cores out again and keeps its runs' checkpoints).
fn same_run(a: &str, b: &str) -> bool {
    let without_threads = |text: &str| {
        let mut doc: toml::Table = toml::from_str(text).ok()?;
        for (table, key) in [("sim", "threads"), ("run", "analyzer_threads")] {
            if let Some(t) = doc.get_mut(table).and_then(|t| t.as_table_mut()) {
                t.remove(key);
            }
        }
        Some(doc)
    };
    a == b || matches!((without_threads(a), without_threads(b)), (Some(x), Some(y)) if x == y)
}

/// How a run's pipeline ended, for the sweep.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Finished {
    Complete,
    /// Finished, but an analyzer missed items of the live run: kept (marked
    /// `degraded`, not run again), and left out of the report.
    Degraded,
}

/// Marks a run finished if its pipeline succeeded, and degraded too if an
/// analyzer of it missed items.
fn finish(sweep: &Sweep, run: &Run, status: ExitStatus) -> anyhow::Result<Finished> {
    let degraded = crate::supervise::degraded(&status);
    if !status.success() && !degraded {
        bail!(
            "run {} failed ({status}); its output: {}",
            run.name,
            sweep.run_file(run, "log").display()
        );
    }
    let dir = sweep.run_dir(run);
    if degraded {
        std::fs::write(
            dir.join("degraded"),
            "an analyzer missed items of the live run (its summary lists them under `missed`); the report leaves this run out; remove this directory to run it again\n",
        )
        .with_context(|| run.name.clone())?;
    }
    std::fs::write(dir.join("done"), "").with_context(|| run.name.clone())?;
    // After `done`: a crash in between leaves the frames, never a finished
    // run that lacks them for its analyses. A degraded run keeps its frames
    // for a replay.
    if !sweep.table.keep_frames && !degraded {
        match durian_schema::mcap_log::drop_frames(&sweep.run_log(run)) {
            Ok(n) => status_line::note(&format!(
                "durian: {}: dropped its {n} frames (keep_frames = false)",
                run.name
            )),
            Err(e) => {
                status_line::note(&format!("durian: WARNING: {}: frames kept: {e}", run.name))
            }
        }
    }
    // What the report uses of the run, kept beside it: it outlives the logs
    // (a study committed over several sittings keeps only the digests).
    if !degraded && let Err(e) = durian_report::runs::digest(&dir) {
        status_line::note(&format!(
            "durian: WARNING: {}: no digest for the report ({e}); `durian report` reads the run's files instead",
            run.name
        ));
    }
    Ok(if degraded {
        Finished::Degraded
    } else {
        Finished::Complete
    })
}

/// The follower of a run's progress: its log as the simulator writes it,
/// or the log a resumed run writes until it is finished.
struct Follower {
    dir: std::path::PathBuf,
    log: LogProgress,
    /// The fraction done when the log followed was first read: a resumed
    /// run's pace is that of this sitting's part.
    first: Option<f64>,
}

impl Follower {
    /// The latest progress, and whether the log followed changed since the
    /// last poll (a resumed run's copies the old one up to its checkpoint).
    fn poll(&mut self) -> (Option<Progress>, bool) {
        let current = [durian_sim::run_dir::RESUMING_LOG, durian_sim::run_dir::LOG]
            .map(|name| self.dir.join(name))
            .into_iter()
            .find(|p| p.exists());
        let switched = match current {
            Some(log) if log != self.log.path() => {
                self.log = LogProgress::new(log);
                self.first = None;
                true
            }
            _ => false,
        };
        let progress = self.log.poll();
        if self.first.is_none() {
            self.first = progress.and_then(|p| p.fraction());
        }
        (progress, switched)
    }

    /// The part of what was left at this sitting's start that `progress`
    /// has done ([`sitting_part`]).
    fn sitting_part(&self, progress: Option<Progress>) -> Option<f64> {
        sitting_part(self.first, progress.and_then(|p| p.fraction()))
    }
}

fn follow(sweep: &Sweep, run: &Run) -> Follower {
    Follower {
        dir: sweep.run_dir(run),
        log: LogProgress::new(sweep.run_log(run)),
        first: None,
    }
}

/// A run in the status line: `NAME [strain 0.0412 / 0.2000]`, or the bare
/// name while its progress is unknown (no log yet).
fn describe(run: &Run, progress: Option<Progress>) -> String {
    match progress {
        Some(p) => format!(
            "{} [{}]",
            run.name,
            status_line::strain_of(p.strain, p.target_strain)
        ),
        None => run.name.clone(),
    }
}

/// Seconds left: the runs to come take the mean duration of the finished
/// ones (before any has finished, the running ones extrapolated); a running
/// run `(elapsed, strain fraction)` its own pace, since runs at slow rates
/// take far longer than the fast ones that finish first.
fn eta(finished: &[f64], running: &[(f64, Option<f64>)], queued: usize, jobs: usize) -> f64 {
    let guesses: Vec<f64> = running
        .iter()
        .filter_map(|&(t, f)| f.filter(|&f| f > 0.02).map(|f| t / f))
        .collect();
    let known = if finished.is_empty() {
        &guesses
    } else {
        finished
    };
    let mean = if known.is_empty() {
        f64::NAN
    } else {
        known.iter().sum::<f64>() / known.len() as f64
    };
    let remaining: f64 = running
        .iter()
        .map(|&(t, f)| match f {
            Some(f) if f > 0.05 => t / f * (1.0 - f),
            Some(f) => mean * (1.0 - f),
            None => mean,
        })
        .sum();
    (mean * queued as f64 + remaining) / jobs.max(1) as f64
}

/// The part of what was left at this sitting's start (fraction `first`)
/// that is done at fraction `now`: the pace of a resumed run is that of
/// this sitting, not of its time since strain 0.
fn sitting_part(first: Option<f64>, now: Option<f64>) -> Option<f64> {
    let (first, now) = (first?, now?);
    (first < 1.0).then(|| ((now - first) / (1.0 - first)).max(0.0))
}

/// Runs the unfinished runs of `sweep`, `jobs` at a time.
pub fn run(sweep: &Sweep, jobs: usize) -> anyhow::Result<()> {
    let pending: Vec<&Run> = sweep.runs.iter().filter(|r| !sweep.finished(r)).collect();
    let skipped = sweep.runs.len() - pending.len();
    eprintln!(
        "durian: sweep {}: {} runs ({skipped} finished before, skipped), {jobs} at a time, in {}",
        sweep.table.name,
        sweep.runs.len(),
        sweep.dir.display()
    );
    run_these(sweep, pending, jobs)
}

/// Runs `pending`, unfinished runs of `sweep`, `jobs` at a time: each
/// sitting recorded, a Ctrl-C passed on to every run. `--only` is this with
/// one run, so that a Slurm task's run has its wall time and stops like a
/// pool's.
pub fn run_these(sweep: &Sweep, pending: Vec<&Run>, jobs: usize) -> anyhow::Result<()> {
    let skipped = sweep.runs.iter().filter(|r| sweep.finished(r)).count();
    // Installs the handler now: a Ctrl-C from here on is a request.
    let _ = iceoryx2_bb_posix::signal::SignalHandler::termination_requested();
    let mut status = StatusLine::for_people();
    let started = Instant::now();
    let mut queue = pending.into_iter();
    let mut running: Vec<Going> = Vec::new();
    let (mut done, mut failed, mut durations) = (skipped, Vec::new(), Vec::new());
    let mut degraded: Vec<String> = Vec::new();
    loop {
        if iceoryx2_bb_posix::signal::SignalHandler::termination_requested() {
            eprintln!("\ndurian: stopping the sweep; unfinished runs start again next time");
            let mut processes: Vec<&mut Process> =
                running.iter_mut().map(|g| &mut g.process).collect();
            interrupt_all(&mut processes);
            bail!("interrupted: {done} of {} runs finished", sweep.runs.len());
        }
        while running.len() < jobs {
            let Some(run) = queue.next() else { break };
            match start(sweep, run) {
                Ok(process) => {
                    let mut going = Going {
                        run,
                        process,
                        started: Instant::now(),
                        sitting: std::time::SystemTime::now()
                            .duration_since(std::time::UNIX_EPOCH)
                            .map_or(0, |t| t.as_secs()),
                        recorded: Instant::now(),
                        has_line: false,
                        log: follow(sweep, run),
                    };
                    // Every sitting gets its line from the start, so that
                    // one killed early is counted too.
                    going.record(sweep);
                    running.push(going);
                }
                Err(e) => {
                    status_line::note(&format!("durian: {e:#}"));
                    failed.push(run.name.clone());
                }
            }
        }
        let mut k = 0;
        while k < running.len() {
            if running[k].recorded.elapsed() > Duration::from_secs(10) {
                running[k].record(sweep);
            }
            if let Some(exit) = running[k].process.poll() {
                let mut going = running.remove(k);
                going.record(sweep);
                durations.push(going.started.elapsed().as_secs_f64());
                match finish(sweep, going.run, exit) {
                    Ok(Finished::Complete) => done += 1,
                    Ok(Finished::Degraded) => {
                        done += 1;
                        status_line::note(&format!(
                            "durian: run {} is degraded: an analyzer missed items of it (see {})",
                            going.run.name,
                            sweep.run_file(going.run, "log").display()
                        ));
                        degraded.push(going.run.name.clone());
                    }
                    Err(e) => {
                        status_line::note(&format!("durian: {e}"));
                        failed.push(going.run.name.clone());
                    }
                }
            } else {
                k += 1;
            }
        }
        if running.is_empty() && queue.len() == 0 {
            break;
        }
        status.update(|| {
            let mut paces = Vec::new();
            let mut now = Vec::new();
            for g in &mut running {
                let (progress, _) = g.log.poll();
                paces.push((
                    g.started.elapsed().as_secs_f64(),
                    g.log.sitting_part(progress),
                ));
                now.push(describe(g.run, progress));
            }
            let degraded = if degraded.is_empty() {
                String::new()
            } else {
                format!(" ({} degraded)", degraded.len())
            };
            format!(
                "sweep: {done}/{} done{degraded}, {} failed, {:.0} s, {} | {}",
                sweep.runs.len(),
                failed.len(),
                started.elapsed().as_secs_f64(),
                status_line::eta(eta(&durations, &paces, queue.len(), jobs)),
                now.join(" | ")
            )
        });
        std::thread::sleep(Duration::from_millis(200));
    }
    status.finish();
    eprintln!(
        "durian: sweep {}: {done}/{} runs finished in {:.0} s; results in {}",
        sweep.table.name,
        sweep.runs.len(),
        started.elapsed().as_secs_f64(),
        sweep.dir.display()
    );
    if !failed.is_empty() {
        bail!(
            "{} run(s) failed: {} (see their .log files in {})",
            failed.len(),
            failed.join(", "),
            sweep.dir.display()
        );
    }
    if !degraded.is_empty() {
        return Err(crate::supervise::Degraded {
            names: format!("{} run(s) ({})", degraded.len(), degraded.join(", ")),
            logs: sweep.dir.display().to_string(),
        }
        .into());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use durian_schema::mcap_log::{LogWriter, WriterOptions};
    use durian_schema::testing::SyntheticRun;

    /// A sweep file of one rate under `dir`, for the tests.
    fn test_sweep(dir: &std::path::Path) -> Sweep {
        std::fs::create_dir_all(dir).unwrap();
        let file = dir.join("progress.toml");
        std::fs::write(
            &file,
            format!(
                "[sweep]\nname = \"progress\"\noutput_dir = \"{}\"\nrates = [1e-2]\nsizes = [50]\n",
                dir.join("runs").display()
            ),
        )
        .unwrap();
        Sweep::load(&file, None).unwrap()
    }

    #[test]
    fn a_run_whose_launch_differs_only_in_threads_is_resumed() {
        let base =
            "[sim]\nn = 300\nseed = 1\nthreads = 2\n\n[run]\nname = \"r\"\nanalyzer_threads = 2\n";
        let fewer = base.replace("threads = 2", "threads = 1");
        assert!(same_run(base, &fewer));
        assert!(same_run(base, &base.replace("\nthreads = 2", "")));
        assert!(!same_run(base, &base.replace("seed = 1", "seed = 2")));
        assert!(!same_run(base, "not toml ["));
    }

    #[test]
    fn a_resumed_runs_pace_is_that_of_its_sitting() {
        // Resumed at 0.6 of its strain, now at 0.8: half of what was left.
        assert!((sitting_part(Some(0.6), Some(0.8)).unwrap() - 0.5).abs() < 1e-12);
        assert_eq!(sitting_part(Some(0.0), Some(0.25)), Some(0.25));
        assert_eq!(sitting_part(None, Some(0.5)), None);
        // The log's last frame is ahead of the resumed shear at first.
        assert_eq!(sitting_part(Some(0.6), Some(0.6)), Some(0.0));
    }

    #[test]
    fn the_eta_counts_each_running_run_at_its_own_pace() {
        // Two 10 s runs done, one at half way after 50 s, one queued.
        assert_eq!(eta(&[10.0, 10.0], &[(50.0, Some(0.5))], 1, 1), 60.0);
        // Nothing finished yet: the running run's extrapolation (40 s).
        assert_eq!(eta(&[], &[(10.0, Some(0.25))], 1, 2), 35.0);
        assert!(eta(&[], &[(1.0, None)], 3, 1).is_nan());
    }

    #[test]
    fn a_running_runs_strain_comes_from_its_log_as_it_is_written() {
        let dir =
            std::env::temp_dir().join(format!("durian-sweep-progress-{}", std::process::id()));
        let sweep = test_sweep(&dir);
        let run = &sweep.runs[0];
        let mut log = follow(&sweep, run);
        assert_eq!(
            describe(run, log.poll().0),
            run.name,
            "no log yet: no strain"
        );
        std::fs::create_dir_all(sweep.run_dir(run)).unwrap();
        // A simulator part way: strain 0 to 0.029 of 1 written, no end yet.
        let messages = SyntheticRun::new(&run.name, 50, 1e-2, 1).messages(30);
        let mut writer = LogWriter::create(sweep.run_log(run), WriterOptions::default()).unwrap();
        for m in &messages[..messages.len() - 1] {
            writer.send(m.clone()).unwrap();
        }
        writer.sync().unwrap();
        let (progress, switched) = log.poll();
        assert_eq!(
            describe(run, progress),
            format!("{} [strain 0.0290 / 1.0000]", run.name)
        );
        assert!(!switched);
        let fraction = progress.and_then(|p| p.fraction()).unwrap();
        assert!((fraction - 0.029).abs() < 1e-9, "{fraction}");
        drop(writer);
        // Resumed: its progress is in the log it writes until it is done.
        let resuming = sweep.run_dir(run).join(durian_sim::run_dir::RESUMING_LOG);
        let mut writer = LogWriter::create(&resuming, WriterOptions::default()).unwrap();
        let later = SyntheticRun::new(&run.name, 50, 1e-2, 1).messages(45);
        for m in &later[..later.len() - 1] {
            writer.send(m.clone()).unwrap();
        }
        writer.sync().unwrap();
        let (progress, switched) = log.poll();
        assert!(switched);
        assert_eq!(
            describe(run, progress),
            format!("{} [strain 0.0440 / 1.0000]", run.name)
        );
        drop(writer);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
