//! `durian analyze NAME (--log FILE | --live RUN_ID) [--out DIR] [--param k=v]...`

use anyhow::{Context, anyhow, bail};
use clap::Args;
use durian_analyzers::{REGISTRY, find, framework};
use durian_schema::source::{FrameSource, LiveSource, ReplaySource, Streams};
use std::path::PathBuf;
use std::time::Duration;

#[derive(Args, Debug)]
pub struct AnalyzeArgs {
    /// The analyzer (see --list).
    pub name: Option<String>,
    /// Read this log (results go next to it unless --out says otherwise).
    #[arg(long, conflicts_with = "live")]
    pub log: Option<PathBuf>,
    /// Subscribe to this live run on the bus.
    #[arg(long)]
    pub live: Option<String>,
    /// Output directory.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// An analyzer parameter, KEY=VALUE (TOML value), repeatable.
    #[arg(long = "param", value_name = "KEY=VALUE")]
    pub params: Vec<String>,
    /// Strain between periodic reports.
    #[arg(long, default_value_t = 0.05)]
    pub report_strain: f64,
    /// Do not publish the results on the bus.
    #[arg(long)]
    pub no_publish: bool,
    /// A launch file: the [[analyzer]] entry with this name gives the parameters
    /// (--param overrides them).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// List the analyzers.
    #[arg(long)]
    pub list: bool,
}

pub fn run(args: &AnalyzeArgs) -> anyhow::Result<()> {
    if args.list || args.name.is_none() {
        let width = REGISTRY.iter().map(|r| r.name.len()).max().unwrap_or(0);
        for r in REGISTRY {
            println!("{:<width$}  {}", r.name, r.about);
        }
        return Ok(());
    }
    let name = args.name.as_deref().expect("checked");
    let reg = find(name).ok_or_else(|| {
        let names: Vec<&str> = REGISTRY.iter().map(|r| r.name).collect();
        anyhow!(
            "no analyzer named {name:?} (there are: {})",
            names.join(", ")
        )
    })?;
    let mut params = match &args.config {
        Some(path) => params_from_launch(path, name)?,
        None => toml::Table::new(),
    };
    for kv in &args.params {
        let (k, v) = kv
            .split_once('=')
            .ok_or_else(|| anyhow!("--param {kv:?}: expected KEY=VALUE"))?;
        let value: toml::Value = format!("v = {v}")
            .parse::<toml::Table>()
            .ok()
            .and_then(|t| t.get("v").cloned())
            .unwrap_or_else(|| toml::Value::String(v.to_owned()));
        params.insert(k.trim().to_owned(), value);
    }
    let mut analyzer = (reg.build)(&params).map_err(|e| anyhow!("analyzer {name}: {e}"))?;
    let (mut source, dir): (Box<dyn FrameSource>, PathBuf) = match (&args.log, &args.live) {
        (Some(log), None) => {
            let dir = args
                .out
                .clone()
                .unwrap_or_else(|| log.parent().map(PathBuf::from).unwrap_or_default());
            (Box::new(ReplaySource::open(log, Streams::default())?), dir)
        }
        (None, Some(run_id)) => {
            let dir = args.out.clone().context("--live needs --out DIR")?;
            let live = LiveSource::connect(run_id, Streams::default(), Duration::from_secs(60))?;
            (Box::new(live), dir)
        }
        _ => bail!("give --log FILE or --live RUN_ID"),
    };
    let options = framework::RunOptions {
        report_strain: args.report_strain,
        publish: !args.no_publish,
    };
    let outcome = framework::run(analyzer.as_mut(), source.as_mut(), &dir, &options)?;
    eprintln!(
        "durian: {name}: {} results in {}, summary {}",
        outcome.results,
        outcome.log.display(),
        outcome.json.display()
    );
    match outcome.error {
        None => Ok(()),
        Some(e) => Err(anyhow!(
            "{e} (what was computed up to then is in {})",
            outcome.json.display()
        )),
    }
}

/// The parameters of analyzer `name` in a launch file's `[[analyzer]]` list
/// (the whole file is checked, so a mistake anywhere names its line).
fn params_from_launch(path: &std::path::Path, name: &str) -> anyhow::Result<toml::Table> {
    let launch = crate::launch_file::Launch::load(path)?;
    Ok(launch
        .analyzers
        .into_iter()
        .find(|a| a.name == name)
        .and_then(|a| match a.kind {
            crate::launch_file::AnalyzerKind::Builtin { params } => Some(params),
            crate::launch_file::AnalyzerKind::External { .. } => None,
        })
        .unwrap_or_default())
}
