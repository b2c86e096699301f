//! `durian sweep FILE`: the product of shear rates, sizes, drag laws and
//! seeds of a `[sweep]` table, each run a whole pipeline (`durian launch`,
//! no viewer) in its own directory under `<output_dir>/<name>/`, through a
//! local pool; resumable (a run is finished when its directory holds
//! `done`; an unfinished one continues from its last checkpoint, or starts
//! again from scratch if its launch file changed). With
//! `--slurm`, a job-array script with one task per run (`--only K`).
//!
//! - [`plan`]: the runs of the table and where their files go.
//! - [`pool`]: runs them here, some at a time, with a status line.
//! - [`slurm`]: the job array that runs them on a cluster.

mod plan;
mod pool;
mod slurm;

use anyhow::anyhow;
use clap::Args;
use plan::Sweep;
use std::path::PathBuf;
use std::time::Instant;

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

pub fn run(args: &SweepArgs) -> anyhow::Result<()> {
    // A Slurm task (`--only`) is one run on the cores it was given.
    let jobs = if args.only.is_some() {
        Some(1)
    } else {
        args.jobs
    };
    let sweep = Sweep::load(&args.file, jobs)?;
    if args.list {
        list(&sweep);
        return Ok(());
    }
    if args.slurm {
        return slurm::write_and_submit(&sweep, !args.no_submit);
    }
    if let Some(k) = args.only {
        return only(&sweep, k);
    }
    pool::run(&sweep, sweep.jobs)
}

fn list(sweep: &Sweep) {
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
}

/// Run `k` alone, in the foreground (a Slurm array task).
fn only(sweep: &Sweep, k: usize) -> anyhow::Result<()> {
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
    pool::run_these(sweep, vec![run], 1)?;
    eprintln!(
        "durian: {} finished in {:.0} s",
        run.name,
        t.elapsed().as_secs_f64()
    );
    Ok(())
}
