//! `durian inspect FILE`.

use durian_schema::mcap_log;
use durian_sim::terminal_numbers::{num, rate, strain};
use std::path::Path;

pub fn run(file: &Path, json: bool) -> anyhow::Result<()> {
    let report = mcap_log::inspect(file)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    println!("file      {} ({})", report.path, human_bytes(report.bytes));
    match &report.truncation {
        None if report.complete => println!("status    complete"),
        None => println!("status    incomplete"),
        Some(why) => println!("status    TRUNCATED: {why}"),
    }
    if let Some(run) = &report.run {
        // The cell is square; a log from elsewhere may not be.
        let l = if run.lx == run.ly {
            num(run.lx)
        } else {
            format!("{}x{}", num(run.lx), num(run.ly))
        };
        println!(
            "run       {}  N={}  L={l}  phi={}  drag={}  contact={} (k={})",
            run.run_id,
            run.n,
            num(run.phi),
            run.drag,
            run.contact,
            num(run.k)
        );
        println!(
            "          shear rate {}  target strain {}  dt {} ({})  mass {}  seed {}  threads {}",
            rate(run.shear_rate),
            num(run.target_strain),
            num(run.dt),
            run.integrator,
            num(run.mass),
            run.seed,
            run.threads
        );
        println!(
            "          frames every {} strain ({} steps), observables every {} steps; durian {}",
            num(run.frame_strain),
            run.frame_interval,
            run.observable_interval,
            run.software_version
        );
    } else {
        println!("run       (no RunInfo read)");
    }
    match &report.end {
        Some(end) => println!(
            "end       {} at strain {} (step {}){}",
            end.reason_text(),
            strain(end.strain),
            end.step,
            if end.message.is_empty() {
                String::new()
            } else {
                format!(": {}", end.message)
            }
        ),
        None => println!("end       none recorded (the writer was stopped before the run ended)"),
    }
    if let Some(end) = report.end.as_ref().filter(|e| e.steps_taken > 0) {
        println!(
            "steps     {} adaptive steps ({} refused), dt {} .. {}, {} force evaluations",
            end.steps_taken,
            end.steps_rejected,
            num(end.dt_min),
            num(end.dt_max),
            end.force_evaluations
        );
    }
    println!("channels");
    let width = report
        .channels
        .iter()
        .map(|c| c.topic.len())
        .max()
        .unwrap_or(0);
    for c in &report.channels {
        let range = c
            .strain_range
            .map(|(a, b)| format!("strain {} .. {}", strain(a), strain(b)))
            .unwrap_or_default();
        println!(
            "  {:<width$}  {:>10} messages  {range}",
            c.topic, c.messages
        );
    }
    if let Some((a, b)) = report.strain_range {
        println!("strain    {} .. {}", strain(a), strain(b));
    }
    Ok(())
}

fn human_bytes(n: u64) -> String {
    const UNITS: [&str; 5] = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut value = n as f64;
    let mut unit = 0;
    while value >= 1024.0 && unit < UNITS.len() - 1 {
        value /= 1024.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{n} B")
    } else {
        format!("{value:.1} {}", UNITS[unit])
    }
}
