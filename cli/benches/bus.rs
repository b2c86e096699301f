//! What publishing and recording cost the simulator, as ratios measured in
//! one run: the simulator alone; with the MCAP log; with the log and 1, 2, 3
//! lossless subscribers that keep up (`durian bus count`); with the log and
//! a preview subscriber that never reads; with the log, one subscriber and
//! the viewer (`durian-viewer --mode save`, every frame on the preview), to
//! compare with the log and one subscriber.
//!
//!     cargo bench --profile release -p durian-cli --bench bus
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

struct Config {
    label: &'static str,
    subscribers: usize,
    log: bool,
    publish: bool,
    idle_preview: bool,
    viewer: bool,
}

fn run(c: &Config, rep: usize) -> f64 {
    let (label, k, log, publish, idle_preview) =
        (c.label, c.subscribers, c.log, c.publish, c.idle_preview);
    let run_id = format!("bench-{}-{label}-{rep}", std::process::id());
    let dir = std::env::temp_dir().join(&run_id);
    // The viewer starts first and waits for the run, as under `durian launch`.
    let viewer = c.viewer.then(|| {
        Command::new(std::path::Path::new(DURIAN).with_file_name("durian-viewer"))
            .args(["--live", &run_id, "--mode", "save", "--rrd"])
            .arg(std::env::temp_dir().join(format!("{run_id}.rrd")))
            .stderr(Stdio::null())
            .spawn()
            .expect("durian-viewer (build the workspace first)")
    });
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
        if c.viewer {
            cmd.args(["--preview-every", "1"]);
        }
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
    for mut s in subs.into_iter().chain(helper).chain(viewer) {
        s.wait().unwrap();
    }
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_file(std::env::temp_dir().join(format!("{run_id}.rrd")));
    rate(&String::from_utf8_lossy(&out.stderr))
}

fn main() {
    let c = |label, subscribers, log, publish, idle_preview, viewer| Config {
        label,
        subscribers,
        log,
        publish,
        idle_preview,
        viewer,
    };
    let configs = [
        c("alone", 0, false, false, false, false),
        c("log", 0, true, false, false, false),
        c("log+1sub", 1, true, true, false, false),
        c("log+2sub", 2, true, true, false, false),
        c("log+3sub", 3, true, true, false, false),
        c("log+idle-preview", 0, true, true, true, false),
        c("log+1sub+viewer", 1, true, true, false, true),
    ];
    let mut best = vec![0.0f64; configs.len()];
    for rep in 0..2 {
        for (i, config) in configs.iter().enumerate() {
            best[i] = best[i].max(run(config, rep));
        }
    }
    println!(
        "{:<18} {:>16} {:>8}",
        "configuration", "particle-steps/s", "ratio"
    );
    for (i, config) in configs.iter().enumerate() {
        println!(
            "{:<18} {:>16.3e} {:>8.3}",
            config.label,
            best[i],
            best[i] / best[0]
        );
    }
    // The viewer's own cost: against the same pipeline without it.
    println!("viewer / log+1sub: {:.3}", best[6] / best[2]);
}
