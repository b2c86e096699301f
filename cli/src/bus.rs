//! `durian bus`: what is live on the bus, and simple consumers of it.

use crate::status_line::{self, StatusLine};
use anyhow::Context;
use clap::Subcommand;
use durian_schema::bus;
use durian_schema::mcap_log::{LogMessage, LogWriter, WriterOptions};
use durian_schema::source::{FrameSource, Item, LiveSource, Streams};
use durian_sim::terminal_numbers::{num, rate, strain};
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
    /// Print the results an analyzer publishes for a run, one line each.
    Results {
        run_id: String,
        analyzer: String,
        /// Stop after this many seconds.
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// Stop after this many results (0: no limit).
        #[arg(long, default_value_t = 0)]
        count: u64,
    },
    /// Publish a recorded run on the bus as if it were running (what
    /// `durian replay` feeds its analyzers with).
    Play {
        log: PathBuf,
        /// The run id on the bus (the RunInfo inside keeps the original).
        #[arg(long)]
        run_id: String,
        /// Pace at this multiple of the recorded simulation time (default: as fast as the readers go).
        #[arg(long)]
        rate: Option<f64>,
        /// Start at this strain (whole chunks before it are skipped).
        #[arg(long)]
        from: Option<f64>,
        /// Wait for this many lossless frame subscribers before starting.
        #[arg(long, default_value_t = 0)]
        wait_subscribers: usize,
        /// ... and this many observables subscribers.
        #[arg(long, default_value_t = 0)]
        wait_observables: usize,
        /// ... and this many preview subscribers (a viewer).
        #[arg(long, default_value_t = 0)]
        wait_preview: usize,
        /// Every Nth frame also goes to the lossy preview feed.
        #[arg(long, default_value_t = 1)]
        preview_every: u64,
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
        BusCommand::Play {
            log,
            run_id,
            rate,
            from,
            wait_subscribers,
            wait_observables,
            wait_preview,
            preview_every,
        } => play(
            log,
            run_id,
            *rate,
            *from,
            &bus::Awaited {
                frames: *wait_subscribers,
                observables: *wait_observables,
                preview: *wait_preview,
            },
            *preview_every,
        ),
        BusCommand::Results {
            run_id,
            analyzer,
            seconds,
            count,
        } => results(run_id, analyzer, *seconds, *count),
        BusCommand::Count {
            run_id,
            wait,
            preview,
        } => count(run_id, *wait, *preview),
    }
}

fn ls() -> anyhow::Result<()> {
    let node = bus::node("durian-ls")?;
    let runs = bus::runs()?;
    if runs.is_empty() {
        println!("no durian runs on the bus");
        return Ok(());
    }
    for (run, services) in runs {
        println!("{run}");
        let width = services.iter().map(|s| s.len()).max().unwrap_or(0);
        for svc in services {
            let counts = bus::port_counts(&node, &run, &svc)
                .map(|(p, s)| format!("{p} publisher(s), {s} subscriber(s)"))
                .unwrap_or_else(|| "event".into());
            println!("  {svc:<width$}  {counts}");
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
        info.run_id,
        info.n,
        rate(info.shear_rate),
        info.drag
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
            Item::End(e) => println!("# end: {} at strain {}", e.reason_text(), strain(e.strain)),
            Item::Gap(g) => println!(
                "# missed {} {:?} between strain {} and {}",
                g.count,
                g.stream,
                strain(g.after),
                strain(g.before)
            ),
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
    let mut missed = 0u64;
    let result = (|| -> anyhow::Result<()> {
        while let Some(item) = source.next_item()? {
            writer.send(match item {
                Item::Observables(o) => LogMessage::Observables(o),
                Item::Frame(f) => LogMessage::Frame(f),
                Item::End(e) => LogMessage::End(e),
                Item::Gap(g) => {
                    eprintln!(
                        "durian: warning: the recording misses {} {:?} between strain {} and {}",
                        g.count,
                        g.stream,
                        strain(g.after),
                        strain(g.before)
                    );
                    missed += g.count;
                    continue;
                }
            })?;
        }
        Ok(())
    })();
    // Whatever happened, what was received is kept.
    writer.finish().with_context(|| out.display().to_string())?;
    result?;
    // A recorder that joined late misses the start by design: said, not failed.
    if missed > 0 {
        eprintln!(
            "durian: warning: {}: {missed} items of the run are not in the recording",
            out.display()
        );
    }
    Ok(())
}

fn count(run_id: &str, wait: f64, preview: bool) -> anyhow::Result<()> {
    let streams = Streams {
        frames: !preview,
        observables: !preview,
        preview,
    };
    let mut source = LiveSource::connect(run_id, streams, Duration::from_secs_f64(wait))?;
    let (mut frames, mut observables, mut missed) = (0u64, 0u64, 0u64);
    let mut end = None;
    while let Some(item) = source.next_item()? {
        match item {
            Item::Observables(_) => observables += 1,
            Item::Frame(_) => frames += 1,
            Item::Gap(g) => missed += g.count,
            Item::End(e) => end = Some(e.reason_text().to_owned()),
        }
    }
    println!(
        "{run_id}: {frames} frames ({} dropped), {observables} observables, {missed} missed, end: {}",
        source.dropped,
        end.unwrap_or_else(|| "none".into())
    );
    Ok(())
}

fn results(run_id: &str, analyzer: &str, seconds: f64, count: u64) -> anyhow::Result<()> {
    use durian_schema::v1::result::Value;
    let sub = bus::ResultsSubscriber::new(run_id, analyzer)?;
    let deadline = std::time::Instant::now() + Duration::from_secs_f64(seconds);
    let mut seen = 0u64;
    while std::time::Instant::now() < deadline {
        if iceoryx2_bb_posix::signal::SignalHandler::termination_requested() {
            break;
        }
        for r in sub.drain()? {
            let value = match &r.value {
                Some(Value::Scalar(s)) => format!("scalar {} +- {}", num(s.value), num(s.error)),
                Some(Value::Point(p)) => format!("point ({}, {})", num(p.x), num(p.y)),
                Some(Value::Histogram(h)) => format!("histogram {} bins", h.counts.len()),
                Some(Value::Curve(c)) => format!("curve {} points", c.x.len()),
                Some(Value::Field(f)) => format!("field {}x{} {}", f.nx, f.ny, f.basis),
                Some(Value::Table(t)) => format!("table {} rows", t.rows),
                None => "empty".into(),
            };
            println!(
                "{} strain={} final={} {value}",
                r.path,
                strain(r.strain),
                r.r#final
            );
            seen += 1;
            if count > 0 && seen >= count {
                return Ok(());
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(())
}

fn play(
    log: &PathBuf,
    run_id: &str,
    rate: Option<f64>,
    from: Option<f64>,
    awaited: &bus::Awaited,
    preview_every: u64,
) -> anyhow::Result<()> {
    use durian_schema::bus::{BusPublisher, PublishOptions};
    use durian_schema::source::ReplaySource;
    use durian_schema::v1::{EndReason, RunEnd};
    if let Some(r) = rate
        && r.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater)
    {
        anyhow::bail!("--rate {r}: must be positive");
    }
    let mut source = ReplaySource::open(log, Streams::default())?;
    if let Some(strain) = from {
        source.seek_strain(strain)?;
    }
    let info = source.run_info().clone();
    // Analyzers must see every frame: a slow one throttles the replay.
    let options = PublishOptions {
        preview_every,
        wait_limit: Duration::from_secs(10),
    };
    let mut publisher = BusPublisher::new(run_id, info.n as usize, options)?;
    publisher.run_info(&info)?;
    if awaited.any() && !publisher.wait_for_subscribers(awaited, Duration::from_secs(60))? {
        eprintln!("durian: warning: fewer than {awaited} after 60 s; starting anyway");
    }
    let stop = || iceoryx2_bb_posix::signal::SignalHandler::termination_requested();
    let started = std::time::Instant::now();
    let mut first_time: Option<f64> = None;
    let mut last = (0u64, 0.0, 0.0);
    let mut status = StatusLine::for_supervisor();
    let target = info.target_strain;
    let mut end: Option<RunEnd> = None;
    while let Some(item) = source.next_item()? {
        if stop() {
            break;
        }
        let time = match &item {
            Item::Observables(o) => o.time,
            Item::Frame(f) => f.time,
            Item::End(e) => e.time,
            Item::Gap(_) => continue,
        };
        if let Some(rate) = rate {
            let t0 = *first_time.get_or_insert(time);
            let due = Duration::from_secs_f64(((time - t0) / rate).max(0.0));
            if let Some(wait) = due.checked_sub(started.elapsed()) {
                std::thread::sleep(wait);
            }
        }
        match item {
            Item::Observables(o) => {
                last = (o.step, o.time, o.strain);
                publisher.observables(&o)?;
            }
            Item::Frame(f) => {
                last = (f.step, f.time, f.strain);
                publisher.frame(&f)?;
            }
            Item::End(e) => end = Some(e),
            // A log has every item (skipped above).
            Item::Gap(_) => {}
        }
        status.update(|| {
            let done = replayed_fraction(&info, last.2);
            format!(
                "{}  replaying {}  {}",
                status_line::strain_of(last.2, target),
                log.display(),
                status_line::eta(status_line::remaining(
                    started.elapsed().as_secs_f64(),
                    done
                ))
            )
        });
    }
    let end = end.unwrap_or_else(|| RunEnd {
        step: last.0,
        time: last.1,
        strain: last.2,
        message: if stop() {
            "replay interrupted".into()
        } else {
            format!("the log {} ends without an end record", log.display())
        },
        ..RunEnd::with_reason(if stop() {
            EndReason::Interrupted
        } else {
            EndReason::Failed
        })
    });
    publisher.end(&end)?;
    let left = publisher.stats().end_not_taken;
    if left > 0 {
        eprintln!(
            "durian: warning: {left} reader(s) had not taken the end of the replay after {:?}",
            bus::END_WAIT_LIMIT
        );
    }
    eprintln!(
        "\rdurian: replayed {} to strain {} ({})",
        log.display(),
        strain(end.strain),
        end.reason_text()
    );
    if stop() {
        anyhow::bail!("interrupted");
    }
    Ok(())
}

/// How far a replay has come: the fraction of the run's own strain (from
/// its initial strain, which a continued run does not start at zero, to
/// `RunInfo.target_strain`, which already includes it) reached at `strain`.
fn replayed_fraction(info: &durian_schema::v1::RunInfo, strain: f64) -> f64 {
    let span = info.target_strain - info.initial_strain;
    (strain - info.initial_strain) / span.max(f64::MIN_POSITIVE)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_continued_run_replays_towards_its_own_target_strain() {
        // Continued from strain 1.5 by 1.0: the log says 1.5 and 2.5.
        let info = durian_schema::v1::RunInfo {
            initial_strain: 1.5,
            target_strain: 2.5,
            ..Default::default()
        };
        assert_eq!(replayed_fraction(&info, 1.5), 0.0);
        assert!((replayed_fraction(&info, 2.0) - 0.5).abs() < 1e-12);
        assert!((replayed_fraction(&info, 2.5) - 1.0).abs() < 1e-12);
    }
}
