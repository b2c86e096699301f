//! `durian sweep FILE`: the product of shear rates, sizes, drag laws and
//! seeds of a `[sweep]` table, each run a whole pipeline (`durian launch`,
//! no viewer) in its own directory under `<output_dir>/<name>/`, through a
//! local pool; resumable (a run is finished when its directory holds
//! `done`; an unfinished directory is started again from scratch). With
//! `--slurm`, a job-array script with one task per run (`--only K`).

use crate::launch_file::Launch;
use anyhow::{Context, anyhow, bail};
use clap::Args;
use serde::Deserialize;
use std::io::IsTerminal;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

#[derive(Args, Debug)]
pub struct SweepArgs {
    /// A TOML file with a [sweep] table (and [sim], [[analyzer]] like a launch file).
    pub file: PathBuf,
    /// Runs at once (default: the file's `jobs`, else one per two cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Run only run K (0-based, as `--list` numbers them), in the foreground.
    #[arg(long)]
    pub only: Option<usize>,
    /// List the runs and their state.
    #[arg(long)]
    pub list: bool,
    /// Write a Slurm job-array script (one task per run) and submit it with
    /// sbatch if that is on PATH.
    #[arg(long)]
    pub slurm: bool,
    /// With --slurm: only write the script, even where sbatch is on PATH.
    #[arg(long, requires = "slurm")]
    pub no_submit: bool,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepTable {
    name: String,
    #[serde(default = "default_output")]
    output_dir: PathBuf,
    rates: Vec<f64>,
    /// Rates for one drag law instead of `rates` (pair drag is slower).
    #[serde(default)]
    rates_by_drag: std::collections::BTreeMap<String, Vec<f64>>,
    #[serde(default)]
    sizes: Vec<u64>,
    #[serde(default = "default_drags")]
    drags: Vec<String>,
    #[serde(default = "default_seeds")]
    seeds: Vec<u64>,
    jobs: Option<usize>,
    /// Strain per rate ("1e-5" = 1.0), else [sim].strain.
    #[serde(default)]
    strain: std::collections::BTreeMap<String, f64>,
    /// Frame interval per rate (slow rates need fewer frames per strain).
    #[serde(default)]
    frame_strain: std::collections::BTreeMap<String, f64>,
    /// Slurm, per task (one run): time limit, cores, memory and partition.
    #[serde(default = "default_time")]
    slurm_time: String,
    #[serde(default = "default_cpus")]
    slurm_cpus: u32,
    #[serde(default = "default_mem")]
    slurm_mem: String,
    slurm_partition: Option<String>,
}

fn default_output() -> PathBuf {
    "runs".into()
}
fn default_drags() -> Vec<String> {
    vec!["mean".into()]
}
fn default_seeds() -> Vec<u64> {
    vec![1]
}
fn default_time() -> String {
    "02:00:00".into()
}
// A run is a simulator and its analyzers: two cores keep both busy.
fn default_cpus() -> u32 {
    2
}
fn default_mem() -> String {
    "4G".into()
}

/// One run of the sweep.
#[derive(Clone, Debug)]
pub struct Run {
    pub name: String,
    pub launch: String,
}

pub struct Sweep {
    pub dir: PathBuf,
    pub runs: Vec<Run>,
    jobs: usize,
    table: SweepTable,
    file: PathBuf,
}

/// A rate as a short, exact key: 1e-2, 5e-3.
fn rate_key(rate: f64) -> String {
    format!("{rate:e}")
}

impl Sweep {
    pub fn load(file: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(file)
            .with_context(|| format!("sweep file {}", file.display()))?;
        let mut doc: toml::Table =
            toml::from_str(&text).map_err(|e| anyhow!("{}: {e}", file.display()))?;
        let table: SweepTable = doc
            .remove("sweep")
            .ok_or_else(|| anyhow!("{}: no [sweep] table", file.display()))?
            .try_into()
            .map_err(|e| anyhow!("{}: [sweep]: {e}", file.display()))?;
        if table.rates.is_empty()
            || table
                .rates
                .iter()
                .any(|r| r.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater))
        {
            bail!(
                "{}: sweep.rates = {:?}: need positive shear rates",
                file.display(),
                table.rates
            );
        }
        if table.name.is_empty() || table.name.contains(['/', ' ']) {
            bail!(
                "{}: sweep.name = {:?}: a name without '/' or spaces",
                file.display(),
                table.name
            );
        }
        let sim = doc
            .get("sim")
            .and_then(|s| s.as_table())
            .cloned()
            .unwrap_or_default();
        let sizes = if table.sizes.is_empty() {
            vec![sim.get("n").and_then(|v| v.as_integer()).unwrap_or(1240) as u64]
        } else {
            table.sizes.clone()
        };
        let dir = table.output_dir.join(&table.name);
        let mut runs = Vec::new();
        for drag in &table.drags {
            for &n in &sizes {
                // Fast rates first: their results come soonest.
                let mut rates = table
                    .rates_by_drag
                    .get(drag)
                    .unwrap_or(&table.rates)
                    .clone();
                rates.sort_by(|a, b| b.total_cmp(a));
                for rate in rates {
                    for &seed in &table.seeds {
                        let name = format!("{drag}-n{n}-g{}-s{seed}", rate_key(rate));
                        let mut d = doc.clone();
                        let mut s = sim.clone();
                        s.remove("l");
                        s.insert("n".into(), (n as i64).into());
                        s.insert("shear_rate".into(), rate.into());
                        s.insert("drag".into(), drag.clone().into());
                        s.insert("seed".into(), (seed as i64).into());
                        if let Some(&strain) = table.strain.get(&rate_key(rate)) {
                            s.insert("strain".into(), strain.into());
                        }
                        if let Some(&f) = table.frame_strain.get(&rate_key(rate)) {
                            s.insert("frame_strain".into(), f.into());
                        }
                        d.insert("sim".into(), s.into());
                        let mut run = toml::Table::new();
                        run.insert("name".into(), name.clone().into());
                        run.insert("output_dir".into(), dir.display().to_string().into());
                        d.insert("run".into(), run.into());
                        let mut viewer = toml::Table::new();
                        viewer.insert("mode".into(), "off".into());
                        d.insert("viewer".into(), viewer.into());
                        let launch = toml::to_string(&d).expect("a TOML table serialises");
                        // Every run checked now, not when its turn comes.
                        Launch::parse(&dir.join(format!("{name}.toml")), launch.clone())
                            .with_context(|| format!("{}: run {name}", file.display()))?;
                        runs.push(Run { name, launch });
                    }
                }
            }
        }
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let jobs = table.jobs.unwrap_or((cores / 2).max(1));
        Ok(Self {
            dir,
            runs,
            jobs,
            table,
            file: file.into(),
        })
    }

    pub fn run_dir(&self, run: &Run) -> PathBuf {
        self.dir.join(&run.name)
    }

    /// A run's generated launch file (`toml`) or its pipeline's output
    /// (`log`), beside its run directory.
    fn run_file(&self, run: &Run, ext: &str) -> PathBuf {
        self.dir.join(format!("{}.{ext}", run.name))
    }

    pub fn finished(&self, run: &Run) -> bool {
        self.run_dir(run).join("done").exists()
    }

    /// Starts run `run` as a `durian launch` in its own process group.
    fn start(&self, run: &Run) -> anyhow::Result<Child> {
        let rd = self.run_dir(run);
        if rd.exists() {
            // An unfinished run (killed) is started again from scratch.
            std::fs::remove_dir_all(&rd).with_context(|| rd.display().to_string())?;
        }
        std::fs::create_dir_all(&self.dir).with_context(|| self.dir.display().to_string())?;
        let launch = self.run_file(run, "toml");
        std::fs::write(&launch, &run.launch).with_context(|| launch.display().to_string())?;
        let log = std::fs::File::create(self.run_file(run, "log"))?;
        crate::launch::durian()
            .arg("launch")
            .arg(&launch)
            .arg("--run-dir")
            .arg(&rd)
            .stdin(Stdio::null())
            .stdout(log.try_clone()?)
            .stderr(log)
            .process_group(0)
            .spawn()
            .with_context(|| format!("starting run {}", run.name))
    }

    /// The run's last progress line (its simulator's), for the status.
    fn progress(&self, run: &Run) -> String {
        use std::io::{Read, Seek, SeekFrom};
        // The last 400 bytes hold the last progress line: no need to read a
        // long run's whole log every status line.
        let mut text = Vec::new();
        if let Ok(mut f) = std::fs::File::open(self.run_dir(run).join("logs").join("sim.log")) {
            let len = f.metadata().map_or(0, |m| m.len());
            let _ = f.seek(SeekFrom::Start(len.saturating_sub(400)));
            let _ = f.read_to_end(&mut text);
        }
        let tail = String::from_utf8_lossy(&text).into_owned();
        tail.rsplit(['\r', '\n'])
            .find(|l| l.trim_start().starts_with("strain"))
            .map(|l| l.split("  step").next().unwrap_or(l).trim().to_owned())
            .unwrap_or_else(|| "starting".into())
    }
}

/// The fraction of its strain a run has reached, from "strain 0.41 / 1.50".
fn strain_fraction(progress: &str) -> Option<f64> {
    let (done, total) = progress.strip_prefix("strain")?.split_once('/')?;
    let (done, total): (f64, f64) = (done.trim().parse().ok()?, total.trim().parse().ok()?);
    (total > 0.0).then_some(done / total)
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

pub fn run(args: &SweepArgs) -> anyhow::Result<()> {
    let sweep = Sweep::load(&args.file)?;
    if args.list {
        let width = sweep.runs.iter().map(|r| r.name.len()).max().unwrap_or(0);
        for (k, r) in sweep.runs.iter().enumerate() {
            let state = if sweep.finished(r) {
                "finished"
            } else if sweep.run_dir(r).exists() {
                "unfinished"
            } else {
                "pending"
            };
            println!("{k:>4}  {:<width$}  {state}", r.name);
        }
        return Ok(());
    }
    if args.slurm {
        return slurm(&sweep, !args.no_submit);
    }
    if let Some(k) = args.only {
        let run = sweep.runs.get(k).ok_or_else(|| {
            anyhow!(
                "--only {k}: the sweep has {} runs (0..={})",
                sweep.runs.len(),
                sweep.runs.len().saturating_sub(1)
            )
        })?;
        if sweep.finished(run) {
            eprintln!("durian: {} is finished already", run.name);
            return Ok(());
        }
        // Under Slurm this is the task's output file: say what ran where.
        eprintln!(
            "durian: run {k} = {} in {} (output in {})",
            run.name,
            sweep.run_dir(run).display(),
            sweep.run_file(run, "log").display()
        );
        let t = Instant::now();
        finish(&sweep, run, sweep.start(run)?.wait()?)?;
        eprintln!(
            "durian: {} finished in {:.0} s",
            run.name,
            t.elapsed().as_secs_f64()
        );
        return Ok(());
    }
    let jobs = args.jobs.unwrap_or(sweep.jobs).max(1);
    let pending: Vec<&Run> = sweep.runs.iter().filter(|r| !sweep.finished(r)).collect();
    let skipped = sweep.runs.len() - pending.len();
    eprintln!(
        "durian: sweep {}: {} runs ({skipped} finished before, skipped), {jobs} at a time, in {}",
        sweep.table.name,
        sweep.runs.len(),
        sweep.dir.display()
    );
    let _ = iceoryx2_bb_posix::signal::SignalHandler::termination_requested();
    let tty = std::io::stderr().is_terminal();
    let started = Instant::now();
    let mut queue = pending.into_iter();
    let mut running: Vec<(&Run, Child, Instant)> = Vec::new();
    let (mut done, mut failed, mut durations) = (skipped, Vec::new(), Vec::new());
    let mut last_status = Instant::now() - Duration::from_secs(60);
    loop {
        if iceoryx2_bb_posix::signal::SignalHandler::termination_requested() {
            eprintln!("\ndurian: stopping the sweep; unfinished runs start again next time");
            for (_, child, _) in &running {
                // SAFETY: kill(2) on our own child.
                unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
            }
            for (_, child, _) in &mut running {
                let _ = child.wait();
            }
            bail!("interrupted: {done} of {} runs finished", sweep.runs.len());
        }
        while running.len() < jobs {
            let Some(run) = queue.next() else { break };
            match sweep.start(run) {
                Ok(child) => running.push((run, child, Instant::now())),
                Err(e) => {
                    eprintln!("durian: {e:#}");
                    failed.push(run.name.clone());
                }
            }
        }
        let mut k = 0;
        while k < running.len() {
            if let Some(status) = running[k].1.try_wait()? {
                let (run, _, t0) = running.remove(k);
                durations.push(t0.elapsed().as_secs_f64());
                match finish(&sweep, run, status) {
                    Ok(()) => done += 1,
                    Err(e) => {
                        eprintln!("{}durian: {e}", if tty { "\r\x1b[2K" } else { "" });
                        failed.push(run.name.clone());
                    }
                }
            } else {
                k += 1;
            }
        }
        if running.is_empty() && queue.len() == 0 {
            break;
        }
        if last_status.elapsed() >= Duration::from_secs(if tty { 1 } else { 10 }) {
            last_status = Instant::now();
            let progress: Vec<String> = running.iter().map(|(r, ..)| sweep.progress(r)).collect();
            let paces: Vec<(f64, Option<f64>)> = running
                .iter()
                .zip(&progress)
                .map(|((_, _, t0), p)| (t0.elapsed().as_secs_f64(), strain_fraction(p)))
                .collect();
            let eta = eta(&durations, &paces, queue.len(), jobs);
            let now: Vec<String> = running
                .iter()
                .zip(&progress)
                .map(|((r, ..), p)| format!("{} [{p}]", r.name))
                .collect();
            let line = format!(
                "sweep: {done}/{} done, {} failed, {:.0} s, ETA {} | {}",
                sweep.runs.len(),
                failed.len(),
                started.elapsed().as_secs_f64(),
                if eta.is_finite() {
                    format!("{eta:.0} s")
                } else {
                    "?".into()
                },
                now.join(" | ")
            );
            if tty {
                eprint!("\r\x1b[2K{line}");
            } else {
                eprintln!("{line}");
            }
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    eprintln!(
        "{}durian: sweep {}: {done}/{} runs finished in {:.0} s; results in {}",
        if tty { "\n" } else { "" },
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
    Ok(())
}

/// Marks a run finished if its pipeline succeeded.
fn finish(sweep: &Sweep, run: &Run, status: std::process::ExitStatus) -> anyhow::Result<()> {
    if !status.success() {
        bail!(
            "run {} failed ({status}); its output: {}",
            run.name,
            sweep.run_file(run, "log").display()
        );
    }
    std::fs::write(sweep.run_dir(run).join("done"), "").with_context(|| run.name.clone())?;
    Ok(())
}

/// Slurm's array syntax for run indices: 0-3,5,7-8.
fn array_ranges(indices: &[usize]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut k = 0;
    while k < indices.len() {
        let start = indices[k];
        while k + 1 < indices.len() && indices[k + 1] == indices[k] + 1 {
            k += 1;
        }
        parts.push(if indices[k] == start {
            start.to_string()
        } else {
            format!("{start}-{}", indices[k])
        });
        k += 1;
    }
    parts.join(",")
}

/// Writes `<sweep dir>/sweep.slurm` (a job array, one task per unfinished
/// run, so that resubmitting resumes) and submits it if asked to and
/// `sbatch` is on PATH.
fn slurm(sweep: &Sweep, submit: bool) -> anyhow::Result<()> {
    std::fs::create_dir_all(&sweep.dir).with_context(|| sweep.dir.display().to_string())?;
    let pending: Vec<usize> = (0..sweep.runs.len())
        .filter(|&k| !sweep.finished(&sweep.runs[k]))
        .collect();
    if pending.is_empty() {
        println!(
            "every run of {} is finished: nothing to submit; `durian report {}`",
            sweep.table.name,
            sweep.dir.display()
        );
        return Ok(());
    }
    let abs = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let exe = abs(&crate::launch::durian_exe());
    let file = abs(&sweep.file);
    let dir = abs(&sweep.dir);
    let cwd = std::env::current_dir()?;
    let partition = sweep
        .table
        .slurm_partition
        .as_ref()
        .map(|p| format!("#SBATCH --partition={p}\n"))
        .unwrap_or_default();
    let script = format!(
        "#!/bin/bash\n\
         # durian sweep {name}: one array task per unfinished run (`durian sweep --list` numbers them).\n\
         #SBATCH --job-name=durian-{name}\n\
         #SBATCH --array={array}\n\
         #SBATCH --cpus-per-task={cpus}\n\
         #SBATCH --mem={mem}\n\
         #SBATCH --time={time}\n\
         {partition}\
         #SBATCH --output={dir}/slurm-%A_%a.out\n\
         set -euo pipefail\n\
         cd {cwd}\n\
         exec {exe} sweep {file} --only \"$SLURM_ARRAY_TASK_ID\"\n",
        name = sweep.table.name,
        array = array_ranges(&pending),
        time = sweep.table.slurm_time,
        cpus = sweep.table.slurm_cpus,
        mem = sweep.table.slurm_mem,
        dir = dir.display(),
        cwd = cwd.display(),
        exe = exe.display(),
        file = file.display(),
    );
    let path = sweep.dir.join("sweep.slurm");
    std::fs::write(&path, script).with_context(|| path.display().to_string())?;
    if submit && durian_schema::executables::on_path("sbatch") {
        let out = Command::new("sbatch")
            .arg(&path)
            .output()
            .context("running sbatch")?;
        if !out.status.success() {
            bail!(
                "sbatch {}: {}",
                path.display(),
                String::from_utf8_lossy(&out.stderr)
            );
        }
        print!("{}", String::from_utf8_lossy(&out.stdout));
        println!(
            "{} tasks; `squeue --me` follows them, `durian sweep {} --list` shows which runs are done; then `durian report {}`",
            pending.len(),
            sweep.file.display(),
            sweep.dir.display()
        );
    } else {
        let why = if submit {
            "no sbatch here"
        } else {
            "not submitted"
        };
        println!(
            "wrote {} ({} tasks); {why}: submit it with `sbatch {}` on the cluster, then `durian report {}`",
            path.display(),
            pending.len(),
            path.display(),
            sweep.dir.display()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::array_ranges;

    #[test]
    fn progress_reads_as_a_strain_fraction() {
        assert_eq!(super::strain_fraction("strain 0.3750 / 1.5000"), Some(0.25));
        assert_eq!(super::strain_fraction("starting"), None);
    }

    #[test]
    fn the_eta_counts_each_running_run_at_its_own_pace() {
        // Two 10 s runs done, one at half way after 50 s, one queued.
        assert_eq!(super::eta(&[10.0, 10.0], &[(50.0, Some(0.5))], 1, 1), 60.0);
        // Nothing finished yet: the running run's extrapolation (40 s).
        assert_eq!(super::eta(&[], &[(10.0, Some(0.25))], 1, 2), 35.0);
        assert!(super::eta(&[], &[(1.0, None)], 3, 1).is_nan());
    }

    #[test]
    fn unfinished_runs_become_slurm_array_ranges() {
        assert_eq!(array_ranges(&[0, 1, 2, 3]), "0-3");
        assert_eq!(array_ranges(&[1, 2, 5, 7, 8, 9]), "1-2,5,7-9");
        assert_eq!(array_ranges(&[4]), "4");
    }
}
