//! `durian`: the command-line front of the project. Each subcommand is a thin
//! layer over a library crate.

mod analyze;
mod bus;
mod consumers;
mod end_of_run;
#[cfg(test)]
mod fuzz_tests;
mod inspect;
mod interop;
mod launch;
mod launch_file;
mod python_contract;
mod reference;
mod replay;
mod sim;
mod sim_status;
mod status_line;
mod supervise;
mod sweep;

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "durian",
    version = env!("DURIAN_VERSION"),
    about = "Durian's bubble model under shear: simulate, analyse, inspect"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a pipeline from a launch file: simulator, analyzers, viewer.
    Launch(launch::LaunchArgs),
    /// A sweep over shear rate, size, drag law and seed: one pipeline per run, resumable.
    Sweep(sweep::SweepArgs),
    /// The report of a sweep: flow curve and Herschel-Bulkley fit, power laws, plots, report.md.
    Report {
        /// A sweep's directory (its run directories inside).
        dir: PathBuf,
        /// Where the plots and report.md go (default: DIR).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Fit only the rates LOW..HIGH (e.g. 1e-5..1e-3); tables and plots keep every rate.
        #[arg(long, value_parser = parse_rate_range)]
        fit_rates: Option<(f64, f64)>,
    },
    /// Run analyzers (and optionally the viewer) over a recorded log, by the live code path.
    Replay(replay::ReplayArgs),
    /// Run one simulation into a run directory (log: DIR/frames.mcap).
    Sim(Box<sim::SimArgs>),
    /// Run one analyzer over a log (or a live run): results in DIR/NAME.mcap and NAME.json.
    Analyze(analyze::AnalyzeArgs),
    /// The live bus: list runs, echo observables, record a run.
    #[command(subcommand)]
    Bus(bus::BusCommand),
    /// Write the protobuf FileDescriptorSet of every durian message (for
    /// readers in other languages, e.g. Python's protobuf message_factory).
    Schema {
        /// Output file (binary FileDescriptorSet).
        #[arg(long, required_unless_present = "contract")]
        out: Option<PathBuf>,
        /// Also (or only) write the constants the Python package shares
        /// with durian (bus settings, log topics, summary envelope, exit
        /// statuses) as JSON: python/src/durian/contract.json.
        #[arg(long, value_name = "FILE")]
        contract: Option<PathBuf>,
    },
    /// Write the guide's generated pages (the command reference and the
    /// analyzers' parameter tables) into DIR, e.g. docs/src/reference.
    Reference {
        #[arg(long)]
        out: PathBuf,
    },
    /// Bring another code's run in as a durian log (LAMMPS dumps).
    #[command(subcommand)]
    Import(interop::ImportCommand),
    /// Write a log in another format (extended XYZ for OVITO and ASE).
    #[command(subcommand)]
    Export(interop::ExportCommand),
    /// Print what a log holds: run info, channels, strain range, completeness.
    Inspect {
        /// The MCAP log (e.g. runs/NAME/frames.mcap).
        file: PathBuf,
        /// Print the summary as JSON.
        #[arg(long)]
        json: bool,
    },
}

/// "1e-5..1e-3" as a rate range.
fn parse_rate_range(s: &str) -> Result<(f64, f64), String> {
    parse_range(s, "LOW..HIGH, e.g. 1e-5..1e-3")
}

/// "A..B" as two numbers; `want` says what the flag wants.
pub(crate) fn parse_range(s: &str, want: &str) -> Result<(f64, f64), String> {
    let (lo, hi) = s
        .split_once("..")
        .ok_or_else(|| format!("{s:?}: want {want}"))?;
    let number = |v: &str| {
        v.trim()
            .parse::<f64>()
            .map_err(|e| format!("{v:?} in {s:?}: {e}"))
    };
    Ok((number(lo)?, number(hi)?))
}

fn main() -> ExitCode {
    // `durian sweep --list | head` ends quietly, as Unix tools do, instead
    // of panicking on the closed pipe (Rust ignores SIGPIPE by default).
    // SAFETY: restoring the default disposition of one signal at start-up.
    unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
    // Every log this process writes names the binary's own revision.
    durian_schema::set_software_version(env!("DURIAN_VERSION"));
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Inspect { file, json } => inspect::run(&file, json),
        Command::Sim(args) => sim::run(&args),
        Command::Launch(args) => launch::run(&args),
        Command::Replay(args) => replay::run(&args),
        Command::Sweep(args) => sweep::run(&args),
        Command::Report {
            dir,
            out,
            fit_rates,
        } => {
            let out = out.unwrap_or_else(|| dir.clone());
            let options = durian_report::document::Options { fit_rates };
            durian_report::document::report_with(&dir, &out, &options)
                .map(|_| eprintln!("durian: report in {}", out.join("report.md").display()))
                .map_err(|e| anyhow::anyhow!(e))
        }
        Command::Bus(cmd) => bus::run(&cmd),
        Command::Import(cmd) => interop::run_import(&cmd),
        Command::Export(cmd) => interop::run_export(&cmd),
        Command::Analyze(args) => analyze::run(&args),
        Command::Reference { out } => reference::write(&out),
        Command::Schema { out, contract } => {
            let write = |path: &PathBuf, bytes: &[u8]| {
                std::fs::write(path, bytes).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
            };
            out.iter()
                .try_for_each(|o| write(o, durian_schema::FILE_DESCRIPTOR_SET))
                .and_then(|()| {
                    contract
                        .iter()
                        .try_for_each(|c| write(c, python_contract::contract().as_bytes()))
                })
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("durian: {e:#}");
            exit_code(&e)
        }
    }
}

/// 3 for a run or an analyzer that finished degraded (items of the live
/// stream missed), 1 for any other failure.
fn exit_code(e: &anyhow::Error) -> ExitCode {
    if let Some(e) = e.downcast_ref::<durian_analyzers::framework::CommandError>() {
        e.exit_code()
    } else if e.downcast_ref::<supervise::Degraded>().is_some() {
        ExitCode::from(durian_analyzers::framework::EXIT_DEGRADED)
    } else {
        ExitCode::FAILURE
    }
}
