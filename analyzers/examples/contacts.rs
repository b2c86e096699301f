//! An analyzer outside the built-in set, as a researcher would write one:
//! the coordination number `z = 2 contacts / N` and the largest overlap
//! against strain, with their steady-state means (z against the isostatic
//! value 4 tells how far above jamming the sheared packing sits). It is its own program, uses the same framework as
//! the built-in analyzers (so it gets the live and replay sources, the MCAP
//! and JSON outputs and the bus for viewers for free), and plugs into a
//! launch file as
//!
//! ```toml
//! [[analyzer]]
//! name = "contacts"
//! command = ["{bin_dir}/examples/contacts", "--live", "{run_id}", "--out", "{run_dir}"]
//! ```
//!
//! Run it by hand: `contacts --log runs/X/frames.mcap --out /tmp/f`.

use durian_analyzers::framework::{self, Analyzer, Emitter};
use durian_analyzers::stats::block_mean;
use durian_schema::source::{FrameSource, LiveSource, ReplaySource, Streams};
use durian_schema::v1::{Observables, RunInfo};
use serde_json::json;
use std::time::Duration;

struct Contacts {
    from: f64,
    n: f64,
    z: Vec<f64>,
    overlap: Vec<f64>,
    every: u64,
    seen: u64,
}

impl Analyzer for Contacts {
    fn name(&self) -> &'static str {
        "contacts"
    }

    fn start(&mut self, run: &RunInfo) {
        self.n = run.n as f64;
    }

    fn observables(&mut self, o: &Observables, out: &mut Emitter) {
        let z = 2.0 * o.contacts as f64 / self.n;
        if self.seen.is_multiple_of(self.every) {
            out.point("z", o.strain, z, ("strain", "z"));
            out.point(
                "max_overlap",
                o.strain,
                o.max_overlap,
                ("strain", "max overlap"),
            );
        }
        self.seen += 1;
        if o.strain >= self.from {
            self.z.push(z);
            self.overlap.push(o.max_overlap);
        }
    }

    fn report(&mut self, out: &mut Emitter) {
        if self.z.len() >= 16 {
            let (z, d) = (block_mean(&self.z), block_mean(&self.overlap));
            out.scalar("steady/z", z.mean, z.error, "z");
            out.scalar("steady/max_overlap", d.mean, d.error, "max overlap");
        }
    }

    fn summary(&self) -> serde_json::Value {
        let stat = |v: &[f64]| {
            if v.len() < 16 {
                return serde_json::Value::Null;
            }
            let b = block_mean(v);
            json!({"mean": b.mean, "error": b.error, "samples": v.len()})
        };
        json!({"from": self.from, "z": stat(&self.z), "max_overlap": stat(&self.overlap)})
    }
}

fn main() -> std::process::ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let value = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let usage = "usage: contacts (--live RUN_ID | --log FILE) --out DIR [--from STRAIN]";
    let (Some(out), source) = (value("--out"), (value("--live"), value("--log"))) else {
        eprintln!("{usage}");
        return std::process::ExitCode::FAILURE;
    };
    let from = value("--from").and_then(|s| s.parse().ok()).unwrap_or(0.5);
    let source: Result<Box<dyn FrameSource>, String> = match source {
        (Some(run), None) => LiveSource::connect(&run, Streams::default(), Duration::from_secs(60))
            .map(|s| Box::new(s) as Box<dyn FrameSource>)
            .map_err(|e| e.to_string()),
        (None, Some(log)) => ReplaySource::open(&log, Streams::default())
            .map(|s| Box::new(s) as Box<dyn FrameSource>)
            .map_err(|e| e.to_string()),
        _ => Err(usage.into()),
    };
    let mut source = match source {
        Ok(s) => s,
        Err(e) => {
            eprintln!("contacts: {e}");
            return std::process::ExitCode::FAILURE;
        }
    };
    let mut analyzer = Contacts {
        from,
        n: 1.0,
        z: Vec::new(),
        overlap: Vec::new(),
        every: 10,
        seen: 0,
    };
    match framework::run(
        &mut analyzer,
        source.as_mut(),
        std::path::Path::new(&out),
        &Default::default(),
    ) {
        Ok(outcome) if outcome.error.is_none() => {
            eprintln!(
                "contacts: {} results, summary {}",
                outcome.results,
                outcome.json.display()
            );
            std::process::ExitCode::SUCCESS
        }
        Ok(outcome) => {
            eprintln!(
                "contacts: stopped early: {}",
                outcome.error.expect("checked")
            );
            std::process::ExitCode::FAILURE
        }
        Err(e) => {
            eprintln!("contacts: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
