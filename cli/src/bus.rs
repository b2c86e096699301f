//! `durian bus`: what is live on the bus, and simple consumers of it.

use anyhow::Context;
use clap::Subcommand;
use durian_schema::bus;
use durian_schema::mcap_log::{LogMessage, LogWriter, WriterOptions};
use durian_schema::source::{FrameSource, Item, LiveSource, Streams};
use iceoryx2::prelude::*;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;

#[derive(Subcommand, Debug)]
pub enum BusCommand {
    /// List live runs, their services, publishers and subscribers.
    Ls,
    /// Print a run's observables as they come.
    Echo {
        run_id: String,
        /// How long to wait for the run to appear (seconds).
        #[arg(long, default_value_t = 10.0)]
        wait: f64,
        /// Print every Nth observable.
        #[arg(long, default_value_t = 1)]
        every: u64,
    },
    /// Count a run's frames and observables (a lossless subscriber that
    /// keeps up; for checks and benchmarks).
    Count {
        run_id: String,
        #[arg(long, default_value_t = 10.0)]
        wait: f64,
        /// Count the lossy preview feed instead (reports the frames it dropped).
        #[arg(long)]
        preview: bool,
    },
    /// Record a live run into an MCAP log (a lossless subscriber).
    Record {
        run_id: String,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 10.0)]
        wait: f64,
    },
}

pub fn run(cmd: &BusCommand) -> anyhow::Result<()> {
    match cmd {
        BusCommand::Ls => ls(),
        BusCommand::Echo {
            run_id,
            wait,
            every,
        } => echo(run_id, *wait, *every),
        BusCommand::Record { run_id, out, wait } => record(run_id, out, *wait),
        BusCommand::Count {
            run_id,
            wait,
            preview,
        } => count(run_id, *wait, *preview),
    }
}

fn ls() -> anyhow::Result<()> {
    let node = bus::node("durian-ls")?;
    let mut runs: BTreeMap<String, Vec<String>> = BTreeMap::new();
    bus::Ipc::list(Config::global_config(), |service| {
        let name = service.static_details.name().to_string();
        if let Some(rest) = name.strip_prefix("durian/")
            && let Some((run, svc)) = rest.rsplit_once('/')
        {
            runs.entry(run.to_owned()).or_default().push(svc.to_owned());
        }
        CallbackProgression::Continue
    })
    .map_err(|e| anyhow::anyhow!("listing services: {e:?}"))?;
    if runs.is_empty() {
        println!("no durian runs on the bus");
        return Ok(());
    }
    for (run, mut services) in runs {
        services.sort();
        println!("{run}");
        for svc in services {
            let counts = bus::port_counts(&node, &run, &svc)
                .map(|(p, s)| format!("{p} publisher(s), {s} subscriber(s)"))
                .unwrap_or_else(|| "event".into());
            println!("  {svc:<12} {counts}");
        }
    }
    Ok(())
}

fn echo(run_id: &str, wait: f64, every: u64) -> anyhow::Result<()> {
    let streams = Streams {
        frames: false,
        observables: true,
        preview: false,
    };
    let mut source = LiveSource::connect(run_id, streams, Duration::from_secs_f64(wait))?;
    let info = source.run_info();
    println!(
        "# run {} N={} gdot={} drag={}",
        info.run_id, info.n, info.shear_rate, info.drag
    );
    println!("# step strain sigma_xy energy gamma contacts");
    let mut k = 0u64;
    while let Some(item) = source.next_item()? {
        match item {
            Item::Observables(o) => {
                if k.is_multiple_of(every.max(1)) {
                    println!(
                        "{} {:.6} {:.6e} {:.6e} {:.6e} {}",
                        o.step, o.strain, o.sigma_xy, o.energy, o.gamma, o.contacts
                    );
                }
                k += 1;
            }
            Item::End(e) => println!("# end: {} at strain {}", e.reason, e.strain),
            Item::Frame(_) => {}
        }
    }
    Ok(())
}

fn record(run_id: &str, out: &PathBuf, wait: f64) -> anyhow::Result<()> {
    let mut source =
        LiveSource::connect(run_id, Streams::default(), Duration::from_secs_f64(wait))?;
    let mut writer = LogWriter::create(out, WriterOptions::default())?;
    writer.send(LogMessage::Run(source.run_info().clone()))?;
    let result = (|| -> anyhow::Result<()> {
        while let Some(item) = source.next_item()? {
            writer.send(match item {
                Item::Observables(o) => LogMessage::Observables(o),
                Item::Frame(f) => LogMessage::Frame(f),
                Item::End(e) => LogMessage::End(e),
            })?;
        }
        Ok(())
    })();
    // Whatever happened, what was received is kept.
    writer.finish().with_context(|| out.display().to_string())?;
    result
}

fn count(run_id: &str, wait: f64, preview: bool) -> anyhow::Result<()> {
    let streams = Streams {
        frames: !preview,
        observables: !preview,
        preview,
    };
    let mut source = LiveSource::connect(run_id, streams, Duration::from_secs_f64(wait))?;
    let (mut frames, mut observables) = (0u64, 0u64);
    let mut end = None;
    while let Some(item) = source.next_item()? {
        match item {
            Item::Observables(_) => observables += 1,
            Item::Frame(_) => frames += 1,
            Item::End(e) => end = Some(e.reason),
        }
    }
    println!(
        "{run_id}: {frames} frames ({} dropped), {observables} observables, end: {}",
        source.dropped,
        end.unwrap_or_else(|| "none".into())
    );
    Ok(())
}
