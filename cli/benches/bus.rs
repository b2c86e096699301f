//! What publishing and recording cost the simulator, as ratios measured in
//! one run: the simulator alone; with the MCAP log; with the log and 1, 2, 3
//! lossless subscribers that keep up (`durian bus count`); with the log and
//! a preview subscriber that never reads.
//!
//!     cargo bench -p durian-cli --bench bus
//!
//! N = 1240, mean drag (Heun), gdot = 1e-3, a frame every 1e-3 strain (10
//! steps), observables every step, one simulator thread. Each configuration
//! runs twice, interleaved, and the better rate counts (the machine is noisy).

use durian_schema::source::{LiveSource, Streams};
use std::process::{Command, Stdio};
use std::time::Duration;

const DURIAN: &str = env!("CARGO_BIN_EXE_durian");

fn rate(stderr: &str) -> f64 {
    let tail = stderr.rsplit("s = ").next().unwrap_or("");
    tail.split_whitespace()
        .next()
        .and_then(|v| v.parse().ok())
        .unwrap_or(f64::NAN)
}

fn run(label: &str, k: usize, log: bool, publish: bool, idle_preview: bool, rep: usize) -> f64 {
    let run_id = format!("bench-{}-{label}-{rep}", std::process::id());
    let dir = std::env::temp_dir().join(&run_id);
    let mut cmd = Command::new(DURIAN);
    cmd.args([
        "sim",
        "--quiet",
        "--threads",
        "1",
        "--strain",
        "2",
        "--checkpoint-strain",
        "0",
        "--run-id",
        &run_id,
        "--out",
    ])
    .arg(&dir);
    if !log {
        cmd.arg("--no-log");
    }
    if publish {
        cmd.args([
            "--publish",
            "--wait-subscribers",
            &k.max(idle_preview as usize).to_string(),
        ]);
    }
    let sim = cmd.stderr(Stdio::piped()).spawn().unwrap();
    let subs: Vec<_> = (0..k)
        .map(|_| {
            Command::new(DURIAN)
                .args(["bus", "count", &run_id, "--wait", "60"])
                .stdout(Stdio::null())
                .spawn()
                .unwrap()
        })
        .collect();
    let _idle = idle_preview.then(|| {
        let streams = Streams {
            frames: false,
            observables: false,
            preview: true,
        };
        LiveSource::connect(&run_id, streams, Duration::from_secs(60)).unwrap()
    });
    // The idle preview reader is not a frames subscriber: let one counter start the run.
    let helper = (idle_preview && k == 0).then(|| {
        Command::new(DURIAN)
            .args(["bus", "count", &run_id, "--wait", "60"])
            .stdout(Stdio::null())
            .spawn()
            .unwrap()
    });
    let out = sim.wait_with_output().unwrap();
    for mut s in subs.into_iter().chain(helper) {
        s.wait().unwrap();
    }
    let _ = std::fs::remove_dir_all(&dir);
    rate(&String::from_utf8_lossy(&out.stderr))
}

fn main() {
    let configs: [(&str, usize, bool, bool, bool); 6] = [
        ("alone", 0, false, false, false),
        ("log", 0, true, false, false),
        ("log+1sub", 1, true, true, false),
        ("log+2sub", 2, true, true, false),
        ("log+3sub", 3, true, true, false),
        ("log+idle-preview", 0, true, true, true),
    ];
    let mut best = vec![0.0f64; configs.len()];
    for rep in 0..2 {
        for (i, &(label, k, log, publish, idle)) in configs.iter().enumerate() {
            best[i] = best[i].max(run(label, k, log, publish, idle, rep));
        }
    }
    println!(
        "{:<18} {:>16} {:>8}",
        "configuration", "particle-steps/s", "ratio"
    );
    for (i, &(label, ..)) in configs.iter().enumerate() {
        println!("{label:<18} {:>16.3e} {:>8.3}", best[i], best[i] / best[0]);
    }
}
