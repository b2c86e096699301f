//! `durian analyze NAME (--log FILE | --live RUN_ID) [--out DIR] [--param k=v]...`:
//! a built-in analyzer with the command line every analyzer has
//! (`durian_analyzers::framework::AnalyzerArgs`).

use anyhow::anyhow;
use clap::Args;
use durian_analyzers::framework::{self, AnalyzerArgs};
use durian_analyzers::{REGISTRY, find};

#[derive(Args, Debug)]
pub struct AnalyzeArgs {
    /// The analyzer (see --list).
    pub name: Option<String>,
    #[command(flatten)]
    pub analyzer: AnalyzerArgs,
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
    if let Some(path) = &args.analyzer.config {
        // The whole file is checked, so a mistake anywhere names its line.
        crate::launch_file::Launch::load(path)?;
    }
    // The error keeps its type: `main` takes the exit status from it.
    framework::run_from_args(reg, &args.analyzer).map_err(anyhow::Error::from)
}
