//! `durian launch [FILE]`: one pipeline from a launch file. Makes the run
//! directory (with a copy of the launch file), starts every analyzer and
//! the viewer, then the simulator, which waits until each lossless analyzer
//! has subscribed before it shears; supervises them until the run ends.

use crate::consumers::{check_viewer, durian, run_id, spawn_consumers, wait_args};
use crate::end_of_run::conclude;
use crate::launch_file::{Launch, ViewerMode};
use crate::supervise::{Pipeline, Role, describe};
use anyhow::Context;
use clap::Args;
use durian_sim::terminal_numbers::{num, rate};
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct LaunchArgs {
    /// The launch file.
    #[arg(default_value = "launch.toml")]
    pub file: PathBuf,
    /// Override the viewer mode of the file (default: the file's [viewer] mode).
    #[arg(long, value_enum)]
    pub viewer: Option<ViewerMode>,
    /// Override the run directory (default: <output_dir>/<name>-<timestamp>).
    #[arg(long)]
    pub run_dir: Option<PathBuf>,
    /// The run's id on the bus (default: <name>-<time>-<pid>), e.g. to start
    /// a run again under the id of one that was killed.
    #[arg(long)]
    pub run_id: Option<String>,
    /// Continue the interrupted run in --run-dir instead of starting one:
    /// the simulator resumes from its last checkpoint (bit for bit), then
    /// the launch file's analyzers replay the whole log (their results
    /// equal the live ones), since they missed the run's start.
    #[arg(long, requires = "run_dir")]
    pub resume: bool,
}

pub fn run(args: &LaunchArgs) -> anyhow::Result<()> {
    if args.resume {
        return resume(args);
    }
    let mut launch = Launch::load(&args.file)?;
    if let Some(m) = args.viewer {
        launch.viewer.mode = m;
    }
    check_viewer(&launch.viewer)?;
    let run = args
        .run_id
        .clone()
        .unwrap_or_else(|| run_id(&launch.run.name));
    let run_dir = args
        .run_dir
        .clone()
        .unwrap_or_else(|| launch.run.output_dir.join(&run));
    std::fs::create_dir_all(&run_dir).with_context(|| {
        format!(
            "{}: cannot make the run directory there; nothing was run: give [run] output_dir \
             in {} (or --run-dir) a folder you can write",
            run_dir.display(),
            args.file.display()
        )
    })?;
    let config = run_dir.join("launch.toml");
    std::fs::write(&config, &launch.text).with_context(|| config.display().to_string())?;
    let log = run_dir.join("frames.mcap");
    let sim = &launch.sim;
    eprintln!(
        "durian: launching {} (N={}, gdot={}, strain {}; {} analyzer(s), viewer {}) into {}",
        run,
        sim.n,
        rate(sim.params.shear_rate),
        num(sim.params.strain),
        launch.analyzers.len(),
        launch.viewer.mode,
        run_dir.display()
    );
    let mut pipeline = Pipeline::new(&run_dir.join("logs"));
    let viewer = spawn_consumers(&mut pipeline, &launch, &config, &run, &run_dir, &log)?;
    let mut sim = durian();
    sim.args(["sim", "--config"])
        .arg(&config)
        .args(["--publish", "--run-id", &run, "--out"])
        .arg(&run_dir)
        .args(wait_args(&launch, viewer))
        // A slow analyzer throttles the shear rather than miss frames; one
        // that stops reading for 10 s is taken for dead.
        .args(["--wait-limit", "10"])
        .args(["--preview-every", &launch.viewer.preview_every.to_string()]);
    pipeline.spawn("sim", Role::Source, sim)?;
    let reports = pipeline.supervise();
    conclude(&reports, &run_dir)
}

/// `--resume`: the run in `--run-dir` finished from its checkpoint, then
/// analysed by replay of its log (the analyzers that watched it live are
/// gone, and would have missed what came before the checkpoint).
fn resume(args: &LaunchArgs) -> anyhow::Result<()> {
    let run_dir = args.run_dir.as_ref().context("--resume needs --run-dir")?;
    let log = run_dir.join("frames.mcap");
    let seen = durian_schema::mcap_log::inspect(&log)?;
    if seen.shear_completed() {
        eprintln!(
            "durian: {} is complete: only its analyses are run again",
            log.display()
        );
    } else {
        let checkpoint = run_dir.join("checkpoint.bin");
        anyhow::ensure!(
            checkpoint.exists(),
            "{}: no checkpoint to resume from (the run stopped before its first): start it again without --resume",
            checkpoint.display()
        );
        // Supervised as a launch's simulator is (a pipeline of one source):
        // told of this process's death, and stopped in order on the stop a
        // sweep makes of this process alone, so that no simulator shears on
        // unsupervised (a second --resume would write the same run beside it).
        let mut sim = durian();
        sim.args(["sim", "--resume"]).arg(run_dir);
        let mut pipeline = Pipeline::new(&run_dir.join("logs"));
        pipeline.spawn_with_notices("sim-resume", Role::Source, sim, &["durian:"])?;
        let reports = pipeline.supervise();
        if let Some(failed) = reports.iter().find(|r| !r.ok()) {
            anyhow::bail!(
                "durian sim --resume {}: {} (its output: {}); its log and checkpoint are kept: \
                 `durian launch --resume --run-dir {}` continues the run",
                run_dir.display(),
                failed.status.as_ref().map_or("no status".into(), describe),
                run_dir.join("logs/sim-resume.log").display(),
                run_dir.display()
            );
        }
    }
    crate::replay::run(&crate::replay::ReplayArgs {
        log,
        analyzers: Vec::new(),
        out: Some(run_dir.clone()),
        rate: None,
        fast: true,
        from: None,
        viewer: Some(ViewerMode::Off),
    })
}
