//! The command line of every analyzer: `durian analyze NAME` for a built-in
//! one and a plug-in's own binary (`fn main() -> ExitCode {
//! framework::main::<Contacts>() }`) read the same flags, so that a
//! launch file starts either the same way.

use super::drive::{RunOptions, run};
use super::{Analyzer, ParamError, Params, Registration};
use clap::{Args, CommandFactory, FromArgMatches, Parser};
use durian_schema::source::{FrameSource, LiveSource, ReplaySource, Streams};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

/// Where an analyzer reads the run, where its results go, and its parameters.
#[derive(Args, Clone, Debug, Default)]
pub struct AnalyzerArgs {
    /// Read this log (results go next to it unless --out says otherwise).
    #[arg(long, conflicts_with = "live")]
    pub log: Option<PathBuf>,
    /// Subscribe to this live run on the bus (its run id).
    #[arg(long)]
    pub live: Option<String>,
    /// Output directory for NAME.mcap and NAME.json (needed with --live).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// With --live: how long to wait for the run to appear on the bus
    /// (seconds; a large packing is relaxed before it is published).
    #[arg(long, default_value_t = 60.0, value_name = "SECONDS")]
    pub wait: f64,
    /// An analyzer parameter, KEY=VALUE (a TOML value), repeatable.
    #[arg(long = "param", value_name = "KEY=VALUE")]
    pub params: Vec<String>,
    /// A launch file: the [[analyzer]] entry with this analyzer's name gives
    /// the parameters (--param overrides them).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Strain between periodic reports (results on the bus and in the log).
    #[arg(long, default_value_t = 0.05, value_name = "STRAIN")]
    pub report_strain: f64,
    /// Do not publish the results on the bus.
    #[arg(long)]
    pub no_publish: bool,
    /// Threads for the analyzer's parallel transforms (the field
    /// analyzers' FFTs) [default: the machine's cores]. Results do not
    /// depend on it.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u16).range(1..))]
    pub threads: Option<u16>,
}

/// The exit status of an analyzer that read the run to its end but missed
/// items of it (its results are partial): launch files and sweeps report
/// such a run as degraded.
pub const EXIT_DEGRADED: u8 = 3;

/// The exit status of an analyzer whose strain window held too little to
/// average (e.g. a window beyond the end of the run).
pub const EXIT_NO_DATA: u8 = 4;

/// An analyzer that could not run, stopped early, or missed items, said in
/// one line.
#[derive(Debug, thiserror::Error)]
#[error("{message}")]
pub struct CommandError {
    message: String,
    /// The exit status: 1, [`EXIT_DEGRADED`] or [`EXIT_NO_DATA`].
    pub code: u8,
}

impl CommandError {
    fn failed(message: impl Into<String>) -> Self {
        Self {
            message: message.into(),
            code: 1,
        }
    }

    /// The exit status this error calls for.
    pub fn exit_code(&self) -> ExitCode {
        ExitCode::from(self.code)
    }
}

/// `--wait` as a duration, refused when it is not a time.
fn wait_for(seconds: f64) -> Result<Duration, CommandError> {
    Duration::try_from_secs_f64(seconds).map_err(|_| {
        CommandError::failed(format!(
            "--wait {seconds}: need a time in seconds, zero or more"
        ))
    })
}

impl AnalyzerArgs {
    /// The parameters: the launch file's entry for `name`, then `--param`s.
    pub fn params(&self, name: &str) -> Result<Params, CommandError> {
        let mut params = match &self.config {
            Some(path) => params_in_launch_file(path, name)?,
            None => Params::new(),
        };
        for kv in &self.params {
            let (k, v) = kv.split_once('=').ok_or_else(|| {
                CommandError::failed(format!("--param {kv:?}: expected KEY=VALUE"))
            })?;
            // A value that is not TOML (a bare word) is taken as a string.
            let value: toml::Value = format!("v = {v}")
                .parse::<toml::Table>()
                .ok()
                .and_then(|t| t.get("v").cloned())
                .unwrap_or_else(|| toml::Value::String(v.to_owned()));
            params.insert(k.trim().to_owned(), value);
        }
        Ok(params)
    }
}

/// The `[[analyzer]]` entry named `name` of a launch file, without its
/// `name` (empty if there is none).
fn params_in_launch_file(path: &Path, name: &str) -> Result<Params, CommandError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| CommandError::failed(format!("launch file {}: {e}", path.display())))?;
    let doc: toml::Table = text
        .parse()
        .map_err(|e| CommandError::failed(format!("{}: {e}", path.display())))?;
    let entries = doc.get("analyzer").and_then(toml::Value::as_array);
    let entry = entries
        .into_iter()
        .flatten()
        .filter_map(toml::Value::as_table)
        .find(|t| t.get("name").and_then(toml::Value::as_str) == Some(name));
    let mut params = entry.cloned().unwrap_or_default();
    params.remove("name");
    Ok(params)
}

/// Builds analyzer `name` from `args`' parameters and runs it over the run
/// `args` name; `Ok` once the run was read to its end.
pub fn run_from_args(analyzer: &Registration, args: &AnalyzerArgs) -> Result<(), CommandError> {
    let (name, build) = (analyzer.name, analyzer.build);
    let params = args.params(name)?;
    if let Some(n) = args.threads {
        // The global pool can be set once per process; a second analyzer
        // run in the same process (tests) keeps the first one's.
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(n.into())
            .build_global();
    }
    let refused = |e: ParamError| CommandError::failed(format!("analyzer {name}: {e}"));
    // Checked before a live run is waited for; built once the run is known.
    build(&params).map_err(refused)?;
    let fail = |e: &dyn std::fmt::Display| CommandError::failed(e.to_string());
    let (mut source, dir): (Box<dyn FrameSource>, PathBuf) = match (&args.log, &args.live) {
        (Some(log), None) => {
            let dir = args
                .out
                .clone()
                .unwrap_or_else(|| log.parent().map(PathBuf::from).unwrap_or_default());
            let source = ReplaySource::open(log, Streams::default()).map_err(|e| fail(&e))?;
            (Box::new(source), dir)
        }
        (None, Some(run_id)) => {
            let dir = args
                .out
                .clone()
                .ok_or_else(|| CommandError::failed("--live needs --out DIR: a live run has no log folder to put the results beside"))?;
            let live = LiveSource::connect(run_id, Streams::default(), wait_for(args.wait)?)
                .map_err(|e| fail(&e))?;
            (Box::new(live), dir)
        }
        _ => return Err(CommandError::failed("give --log FILE or --live RUN_ID")),
    };
    // The window keys the parameters leave out follow the run, and a
    // window it never reaches is named now rather than after the whole log.
    let info = source.run_info();
    let mut analyzer = super::params::fit_to_run(
        &params,
        analyzer.keys,
        info.initial_strain,
        info.target_strain,
    )
    .and_then(|fitted| build(&fitted))
    .map_err(refused)?;
    let options = RunOptions {
        report_strain: args.report_strain,
        publish: !args.no_publish,
    };
    let outcome = run(analyzer.as_mut(), source.as_mut(), &dir, &options).map_err(|e| fail(&e))?;
    eprintln!(
        "durian: {name}: {} results in {}, summary {}",
        outcome.results,
        outcome.log.display(),
        outcome.json.display()
    );
    if let Some(note) = &outcome.note {
        eprintln!("durian: {name}: warning: {note}");
    }
    match outcome.error {
        None if !outcome.missed.is_empty() => Err(CommandError {
            message: format!(
                "missed {} of the live run (it fell behind past the simulator's wait limit): the results are partial and {} says complete: false",
                outcome.missed.describe(),
                outcome.json.display()
            ),
            code: EXIT_DEGRADED,
        }),
        None => match outcome.no_data {
            None => Ok(()),
            Some(why) => Err(CommandError {
                message: format!("no data: {why} (summary {})", outcome.json.display()),
                code: EXIT_NO_DATA,
            }),
        },
        Some(e) => Err(CommandError::failed(format!(
            "{e} (what was computed up to then is in {})",
            outcome.json.display()
        ))),
    }
}

#[derive(Parser)]
struct PlugIn {
    #[command(flatten)]
    args: AnalyzerArgs,
}

/// The command line of plug-in analyzer `name`.
pub fn plug_in_command(name: &'static str) -> clap::Command {
    PlugIn::command().name(name).about(format!(
        "The {name} analyzer over a durian run, live or from its log"
    ))
}

/// The whole `main` of a plug-in analyzer: its command line is that of
/// `durian analyze NAME`, without the name.
pub fn main<A: Analyzer>() -> ExitCode {
    let name = A::NAME;
    let matches = plug_in_command(name).get_matches();
    let cli = match PlugIn::from_arg_matches(&matches) {
        Ok(cli) => cli,
        Err(e) => e.exit(),
    };
    match run_from_args(&Registration::of::<A>(""), &cli.args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{name}: {e}");
            e.exit_code()
        }
    }
}
