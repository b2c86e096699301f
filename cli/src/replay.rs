//! `durian replay LOG`: a recorded run through the same analyzers (and
//! optionally the viewer) by the same code path as live: `durian bus play`
//! publishes the log on the bus and the analyzers subscribe to it, exactly
//! as they subscribe to a simulator.

use crate::consumers::{run_id, spawn_consumers};
use crate::end_of_run::conclude;
use crate::launch_file::{AnalyzerEntry, AnalyzerKind, Launch, ViewerMode};
use crate::supervise::{Pipeline, Role};
use anyhow::{Context, bail};
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct ReplayArgs {
    /// The log (a run directory's frames.mcap).
    pub log: PathBuf,
    /// Analyzers to run, comma-separated (default: those of the run's
    /// launch.toml next to the log, else every built-in one).
    #[arg(long, value_delimiter = ',')]
    pub analyzers: Vec<String>,
    /// Output directory (default: <log's folder>/replay-<timestamp>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replay at this multiple of real (simulation) time.
    #[arg(long, conflicts_with = "fast")]
    pub rate: Option<f64>,
    /// As fast as the analyzers go (the default).
    #[arg(long)]
    pub fast: bool,
    /// Start at this strain.
    #[arg(long)]
    pub from: Option<f64>,
    /// Show it in the viewer too (default: off).
    #[arg(long, value_enum)]
    pub viewer: Option<ViewerMode>,
}

pub fn run(args: &ReplayArgs) -> anyhow::Result<()> {
    // Fail now on a missing, foreign or empty log, not in a child process.
    let reader = durian_schema::mcap_log::LogReader::open(&args.log)?;
    let info = reader.run_info()?.clone();
    if let Some(note) = reader.truncation() {
        eprintln!("durian: {note}");
    }
    drop(reader);
    let folder = args.log.parent().map(PathBuf::from).unwrap_or_default();
    let recorded = folder.join("launch.toml");
    let mut launch = if recorded.exists() {
        Launch::load(&recorded)?
    } else {
        Launch::parse(&recorded, String::new())?
    };
    if !args.analyzers.is_empty() {
        let mut chosen: Vec<AnalyzerEntry> = Vec::new();
        for name in &args.analyzers {
            match launch.analyzers.iter().find(|a| &a.name == name) {
                Some(a) => chosen.push(a.clone()),
                None if durian_analyzers::find(name).is_some() => chosen.push(AnalyzerEntry {
                    name: name.clone(),
                    kind: AnalyzerKind::Builtin,
                }),
                None => bail!(
                    "--analyzers: no analyzer {name:?} in {} or among the built-in ones",
                    recorded.display()
                ),
            }
        }
        launch.analyzers = chosen;
    } else if !recorded.exists() {
        launch.analyzers = durian_analyzers::REGISTRY
            .iter()
            .map(|r| AnalyzerEntry {
                name: r.name.into(),
                kind: AnalyzerKind::Builtin,
            })
            .collect();
    }
    launch.viewer.mode = match &args.viewer {
        Some(m) => *m,
        None => ViewerMode::Off,
    };
    crate::consumers::check_viewer(&launch.viewer)?;
    let run = run_id(&format!("replay-{}", launch.run.name));
    let out = args.out.clone().unwrap_or_else(|| folder.join(&run));
    std::fs::create_dir_all(&out).with_context(|| out.display().to_string())?;
    let config = out.join("launch.toml");
    std::fs::write(&config, &launch.text).with_context(|| config.display().to_string())?;
    eprintln!(
        "durian: replaying {} (run {}, N={}) through {} analyzer(s) into {}",
        args.log.display(),
        info.run_id,
        info.n,
        launch.analyzers.len(),
        out.display()
    );
    let mut pipeline = Pipeline::new(&out.join("logs"));
    let viewer = spawn_consumers(&mut pipeline, &launch, &config, &run, &out, &args.log)?;
    let mut play = crate::consumers::durian();
    play.args(["bus", "play"])
        .arg(&args.log)
        .args(["--run-id", &run])
        .args(crate::consumers::wait_args(&launch, viewer))
        .args(["--preview-every", &launch.viewer.preview_every.to_string()]);
    if let Some(rate) = args.rate {
        play.args(["--rate", &rate.to_string()]);
    }
    if let Some(from) = args.from {
        play.args(["--from", &from.to_string()]);
    }
    pipeline.spawn("replay", Role::Source, play)?;
    let reports = pipeline.supervise();
    conclude(&reports, &out)
}
