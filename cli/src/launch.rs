//! `durian launch [FILE]`: one pipeline from a launch file. Makes the run
//! directory (with a copy of the launch file), starts every analyzer and
//! the viewer, then the simulator, which waits until each lossless analyzer
//! has subscribed before it shears; supervises them until the run ends.

use crate::launch_file::{AnalyzerKind, Launch, ViewerMode, ViewerTable};
use crate::supervise::{Pipeline, Role, conclude};
use anyhow::Context;
use clap::Args;
use durian_sim::human::{num, rate};
use std::path::{Path, PathBuf};
use std::process::Command;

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

/// This executable's folder: `durian-viewer` and the examples live beside it.
pub fn bin_dir() -> PathBuf {
    durian_exe()
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default()
}

/// This executable, for the children: after a rebuild replaced the file,
/// Linux names the running one "... (deleted)"; the path is the new one.
pub fn durian_exe() -> PathBuf {
    let exe = std::env::current_exe().unwrap_or_else(|_| "durian".into());
    match exe.to_str().and_then(|s| s.strip_suffix(" (deleted)")) {
        Some(s) => PathBuf::from(s),
        None => exe,
    }
}

/// A command running this executable (launch's children, replay's player,
/// a sweep's runs).
pub fn durian() -> Command {
    Command::new(durian_exe())
}

/// A run id that is unique on this machine: name, time, pid.
pub fn run_id(name: &str) -> String {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    format!("{name}-{}-{}", now.as_secs(), std::process::id())
}

/// The source's flags that make it wait for every consumer before the run.
pub fn wait_args(launch: &Launch, viewer: bool) -> Vec<String> {
    let (frames, observables) = launch.subscribers();
    [
        ("--wait-subscribers", frames),
        ("--wait-observables", observables),
        ("--wait-preview", viewer as usize),
    ]
    .iter()
    .flat_map(|(flag, n)| [flag.to_string(), n.to_string()])
    .collect()
}

/// The viewer of this build (beside this executable), if it was built.
fn viewer_exe(viewer: &ViewerTable) -> Option<PathBuf> {
    let exe = bin_dir().join("durian-viewer");
    (viewer.mode != ViewerMode::Off && exe.exists()).then_some(exe)
}

/// Refuses, before anything starts, a viewer mode that cannot work here
/// (serve without `rerun` on PATH, connect with no viewer listening): the
/// viewer's own `--check` says why.
pub fn check_viewer(viewer: &ViewerTable) -> anyhow::Result<()> {
    let Some(exe) = viewer_exe(viewer) else {
        return Ok(());
    };
    let out = Command::new(&exe)
        .args(["--live", "-", "--check", "--mode", viewer.mode.as_str()])
        .args(["--url", &viewer.url])
        .output()
        .with_context(|| exe.display().to_string())?;
    if out.status.success() {
        return Ok(());
    }
    let why = String::from_utf8_lossy(&out.stderr);
    anyhow::bail!(
        "viewer mode {}: {} (or choose another with --viewer save|off)",
        viewer.mode,
        why.trim().trim_start_matches("durian-viewer: ")
    )
}

/// How long (seconds) a launched consumer waits for its run to appear: the
/// simulator makes and relaxes its packing first (minutes at N = 19840),
/// and the launcher, not this wait, stops the consumers if it dies.
const WAIT_FOR_RUN: &str = "3600";

/// The processes that consume a run: analyzers and the viewer. Returns
/// whether a viewer was started (the source then waits for it too).
pub fn spawn_consumers(
    pipeline: &mut Pipeline,
    launch: &Launch,
    config: &Path,
    run: &str,
    run_dir: &Path,
    log: &Path,
) -> anyhow::Result<bool> {
    let bin = bin_dir();
    let (viewer, analyzer_threads) = (&launch.viewer, launch.run.analyzer_threads);
    for a in &launch.analyzers {
        let cmd = match &a.kind {
            AnalyzerKind::Builtin => {
                let mut c = durian();
                c.args(["analyze", &a.name, "--live", run, "--config"])
                    .arg(config)
                    .arg("--out")
                    .arg(run_dir)
                    .args(["--wait", WAIT_FOR_RUN]);
                if let Some(n) = analyzer_threads {
                    c.args(["--threads", &n.to_string()]);
                }
                c
            }
            AnalyzerKind::External { command, env, .. } => {
                let fill = |s: &str| {
                    s.replace("{run_id}", run)
                        .replace("{run_dir}", &run_dir.display().to_string())
                        .replace("{log}", &log.display().to_string())
                        .replace("{bin_dir}", &bin.display().to_string())
                };
                let mut c = Command::new(fill(&command[0]));
                c.args(command[1..].iter().map(|s| fill(s)))
                    .envs(env.iter().map(|(k, v)| (k, fill(v))))
                    .env("DURIAN_RUN_ID", run)
                    .env("DURIAN_RUN_DIR", run_dir)
                    .env("DURIAN_LOG", log)
                    .env("DURIAN_BIN_DIR", &bin);
                if let Some(n) = analyzer_threads {
                    c.env("DURIAN_THREADS", n.to_string())
                        .env("RAYON_NUM_THREADS", n.to_string());
                }
                c
            }
        };
        pipeline.spawn(&a.name, Role::Analyzer, cmd)?;
    }
    if viewer.mode == ViewerMode::Off {
        return Ok(false);
    }
    let Some(exe) = viewer_exe(viewer) else {
        eprintln!(
            "durian: no viewer ({} is missing: build the workspace); carrying on without it",
            bin.join("durian-viewer").display()
        );
        return Ok(false);
    };
    let mut c = Command::new(exe);
    c.args(["--live", run, "--wait", WAIT_FOR_RUN])
        .args(["--mode", viewer.mode.as_str()])
        .args(["--url", &viewer.url])
        .args(["--color-by", viewer.color_by.as_str()])
        .args(["--max-fps", &viewer.max_fps.to_string()])
        .arg("--rrd")
        .arg(run_dir.join("view.rrd"))
        .arg("--plots")
        .arg(run_dir.join("plots"));
    for s in &viewer.show {
        c.args(["--show", s]);
    }
    // The web viewer's address and a viewer that could only save are news
    // for the terminal, not only for logs/viewer.log.
    pipeline.spawn_with_notices(
        "viewer",
        Role::Viewer,
        c,
        &["durian-viewer: web viewer", "durian-viewer: WARNING"],
    )?;
    Ok(true)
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
    std::fs::create_dir_all(&run_dir).with_context(|| run_dir.display().to_string())?;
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
        let status = durian()
            .args(["sim", "--resume"])
            .arg(run_dir)
            .status()
            .context("durian sim --resume")?;
        anyhow::ensure!(
            status.success(),
            "durian sim --resume {}: {status}",
            run_dir.display()
        );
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
