//! What `durian launch` and `durian replay` both start: this executable's
//! children (`durian()`, also a sweep's runs), a run's id on the bus, and
//! the consumers of a run (its analyzers and the viewer), with the flags
//! that make the source wait for them.

use crate::launch_file::{AnalyzerKind, Launch, ViewerMode, ViewerTable};
use crate::supervise::{Pipeline, Role};
use anyhow::Context;
use std::path::{Path, PathBuf};
use std::process::Command;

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
    // The built-in analyzers publish their results: the viewer follows
    // them before it joins the run (which waits for it), so that a short
    // run's final results, more than a service's history, are not missed.
    for a in &launch.analyzers {
        if matches!(a.kind, AnalyzerKind::Builtin) {
            c.args(["--results-of", &a.name]);
        }
    }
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
