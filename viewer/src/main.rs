//! `durian-viewer --live RUN`: streams a running (or replayed) run to Rerun:
//! the lossy preview feed (it never slows the simulator) and every
//! analyzer's results, found on the bus as they appear, including analyzers
//! started later. Modes: `connect` to a running viewer, `serve` a web viewer
//! on loopback, `save` an `.rrd`; `auto` picks; `--rrd` always saves a copy.

use anyhow::{Context, anyhow, bail};
use clap::Parser;
use durian_schema::bus;
use durian_schema::source::{FrameSource, Item, LiveSource, Streams};
use durian_viewer::{layout, results, scene, set_strain};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

#[derive(Parser, Debug)]
#[command(
    name = "durian-viewer",
    version,
    about = "Stream a durian run and its analyzers' results to Rerun"
)]
struct Args {
    /// The run on the bus.
    #[arg(long)]
    live: String,
    /// auto, connect, serve or save.
    #[arg(long, default_value = "auto")]
    mode: String,
    /// The viewer's gRPC address (connect, serve, auto).
    #[arg(long, default_value = "rerun+http://127.0.0.1:9876/proxy")]
    url: String,
    /// Also (for save: only) record into this .rrd.
    #[arg(long)]
    rrd: Option<PathBuf>,
    /// The web viewer's port (serve).
    #[arg(long, default_value_t = 9090)]
    web_port: u16,
    /// vx, vy, speed or radius.
    #[arg(long, default_value = "vy")]
    color_by: String,
    /// At most this many particle snapshots per second.
    #[arg(long, default_value_t = 10.0)]
    max_fps: f64,
    /// Result path prefixes to show (default: all but the field analyzers' non-headline fields).
    #[arg(long)]
    show: Vec<String>,
    /// How long to wait for the run to appear (seconds).
    #[arg(long, default_value_t = 60.0)]
    wait: f64,
}

/// The `host:port` of a `rerun+http://host:port/proxy` address.
fn socket_of(url: &str) -> anyhow::Result<std::net::SocketAddr> {
    let rest = url.split_once("://").map_or(url, |(_, r)| r);
    let hostport = rest.split('/').next().unwrap_or(rest);
    use std::net::ToSocketAddrs;
    hostport
        .to_socket_addrs()
        .ok()
        .and_then(|mut a| a.next())
        .ok_or_else(|| anyhow!("--url {url}: no host:port in it"))
}

fn listening(addr: std::net::SocketAddr) -> bool {
    std::net::TcpStream::connect_timeout(&addr, Duration::from_millis(300)).is_ok()
}

fn on_path(program: &str) -> bool {
    std::env::var_os("PATH")
        .is_some_and(|p| std::env::split_paths(&p).any(|d| d.join(program).is_file()))
}

/// The recording stream for the chosen mode, and the mode it came to.
fn recording(args: &Args) -> anyhow::Result<(rerun::RecordingStream, &'static str)> {
    use rerun::sink::{FileSink, GrpcSink, LogSink};
    let builder = || {
        rerun::RecordingStreamBuilder::new("durian")
            .recording_id(args.live.clone())
            .recording_name(args.live.clone())
    };
    let file = || -> anyhow::Result<Option<Box<dyn LogSink>>> {
        Ok(match &args.rrd {
            Some(p) => Some(Box::new(
                FileSink::new(p).with_context(|| p.display().to_string())?,
            )),
            None => None,
        })
    };
    let addr = socket_of(&args.url)?;
    let grpc = || -> anyhow::Result<Box<dyn LogSink>> {
        let uri = args
            .url
            .parse()
            .map_err(|e| anyhow!("--url {}: {e}", args.url))?;
        Ok(Box::new(GrpcSink::new(uri)))
    };
    let mode = match args.mode.as_str() {
        "auto" if listening(addr) => "connect",
        "auto"
            if on_path("rerun")
                && (std::env::var_os("DISPLAY").is_some()
                    || std::env::var_os("WAYLAND_DISPLAY").is_some()) =>
        {
            let opts = rerun::SpawnOptions {
                port: addr.port(),
                ..Default::default()
            };
            rerun::spawn(&opts).map_err(|e| anyhow!("spawning the rerun viewer: {e}"))?;
            "connect"
        }
        "auto" | "save" => "save",
        "connect" => {
            if !listening(addr) {
                bail!(
                    "no Rerun viewer listens at {} (start one with `rerun`, or use --mode save)",
                    args.url
                );
            }
            "connect"
        }
        "serve" => {
            if !on_path("rerun") {
                bail!("--mode serve needs the `rerun` binary (pip install rerun-sdk==0.36.3)");
            }
            if !listening(addr) {
                // The viewer outlives this process so the run stays inspectable.
                std::process::Command::new("rerun")
                    .args([
                        "--serve-web",
                        "--bind",
                        "127.0.0.1",
                        "--port",
                        &addr.port().to_string(),
                    ])
                    .args(["--web-viewer-port", &args.web_port.to_string()])
                    .stdin(std::process::Stdio::null())
                    .stdout(std::process::Stdio::null())
                    .stderr(std::process::Stdio::null())
                    .spawn()
                    .context("starting rerun --serve-web")?;
                let deadline = Instant::now() + Duration::from_secs(20);
                while !listening(addr) {
                    if Instant::now() > deadline {
                        bail!("rerun --serve-web did not start listening on {addr}");
                    }
                    std::thread::sleep(Duration::from_millis(200));
                }
            }
            eprintln!(
                "durian-viewer: web viewer at http://127.0.0.1:{}/?url={}",
                args.web_port,
                args.url
                    .replace(':', "%3A")
                    .replace('/', "%2F")
                    .replace('+', "%2B")
            );
            "connect"
        }
        other => bail!("--mode {other:?}: expected auto, connect, serve or save"),
    };
    let mut sinks: Vec<Box<dyn LogSink>> = Vec::new();
    if mode == "connect" {
        sinks.push(grpc()?);
    }
    if let Some(f) = file()? {
        sinks.push(f);
    }
    if sinks.is_empty() {
        bail!("--mode save needs --rrd FILE");
    }
    Ok((builder().set_sinks(sinks)?, mode))
}

/// When this process started (for the timing in its messages).
fn started() -> Instant {
    static START: std::sync::OnceLock<Instant> = std::sync::OnceLock::new();
    *START.get_or_init(Instant::now)
}

fn main() -> std::process::ExitCode {
    started();
    match run(Args::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("durian-viewer: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(args: Args) -> anyhow::Result<()> {
    let color_by: scene::ColorBy = args
        .color_by
        .parse()
        .map_err(|e: String| anyhow!("--color-by {e}"))?;
    if args.max_fps.is_nan() || args.max_fps <= 0.0 {
        bail!("--max-fps {}: must be positive", args.max_fps);
    }
    let (rec, mode) = recording(&args)?;
    layout::default_blueprint().send(&rec, layout::activation())?;
    scene::style_series(&rec)?;
    // Results arrive on their own services, polled beside the frames from
    // the start: their history holds only the last RESULTS_HISTORY, so a
    // subscriber that joins late misses earlier ones.
    let done = Arc::new(AtomicBool::new(false));
    let shown = Arc::new(AtomicU64::new(0));
    let results_thread = {
        let (rec, done, shown, run) = (rec.clone(), done.clone(), shown.clone(), args.live.clone());
        let selection = results::Selection {
            show: args.show.clone(),
        };
        std::thread::spawn(move || results_loop(&rec, &run, &selection, &done, &shown))
    };

    let streams = Streams {
        frames: false,
        observables: false,
        preview: true,
    };
    let mut source = LiveSource::connect(&args.live, streams, Duration::from_secs_f64(args.wait))?;
    let info = source.run_info().clone();
    rec.log_static(
        "run",
        &rerun::TextDocument::from_markdown(format!(
            "**{}**: N = {}, L = {:.3}, phi = {}, {} drag, {} contacts, shear rate {:e}, target strain {}, dt {}, seed {}",
            info.run_id, info.n, info.lx, info.phi, info.drag, info.contact, info.shear_rate, info.target_strain, info.dt, info.seed
        )),
    )?;
    eprintln!(
        "durian-viewer: {} ({mode}{})",
        info.run_id,
        args.rrd
            .as_ref()
            .map(|p| format!(", saving {}", p.display()))
            .unwrap_or_default()
    );

    let period = Duration::from_secs_f64(1.0 / args.max_fps);
    let mut last_particles: Option<Instant> = None;
    let (mut frames, mut drawn) = (0u64, 0u64);
    let mut last_status = Instant::now();
    let outcome = loop {
        let item = match source.next_item() {
            Ok(Some(item)) => item,
            Ok(None) => break Ok(()),
            Err(e) => break Err(e),
        };
        match item {
            Item::Frame(f) => {
                frames += 1;
                set_strain(&rec, f.strain);
                rec.set_time_sequence("step", f.step as i64);
                scene::log_series(&rec, &f)?;
                // Decimated: the viewer re-uploads every point of every snapshot.
                if last_particles.is_none_or(|t| t.elapsed() >= period) {
                    last_particles = Some(Instant::now());
                    scene::log_particles(&rec, &f, color_by)?;
                    drawn += 1;
                }
            }
            Item::Observables(_) => {}
            Item::End(e) => eprintln!(
                "durian-viewer: run ended ({}) at strain {:.4} ({:.2} s)",
                e.reason,
                e.strain,
                started().elapsed().as_secs_f64()
            ),
        }
        if last_status.elapsed() >= Duration::from_secs(1) {
            last_status = Instant::now();
            eprint!(
                "\rviewer: {frames} preview frames, {drawn} drawn, {} dropped, {} results   ",
                source.dropped,
                shown.load(Ordering::Relaxed)
            );
        }
    };
    done.store(true, Ordering::Relaxed);
    let _ = results_thread.join();
    rec.flush_blocking()
        .map_err(|e| anyhow!("flushing the recording: {e}"))?;
    eprintln!(
        "\ndurian-viewer: {frames} preview frames ({drawn} drawn, {} dropped by the lossy feed), {} results",
        source.dropped,
        shown.load(Ordering::Relaxed)
    );
    match outcome {
        Ok(()) => Ok(()),
        Err(durian_schema::source::SourceError::Bus(bus::BusError::Interrupted)) => Ok(()),
        Err(e) => Err(e.into()),
    }
}

/// Polls every analyzer's results service until the run is over and every
/// analyzer has gone (they publish their final results after the run's end).
fn results_loop(
    rec: &rerun::RecordingStream,
    run: &str,
    selection: &results::Selection,
    done: &AtomicBool,
    shown: &AtomicU64,
) {
    let node = match bus::node("durian-viewer") {
        Ok(n) => n,
        Err(e) => {
            eprintln!("durian-viewer: results: {e}");
            return;
        }
    };
    let mut subs: BTreeMap<String, bus::ResultsSubscriber> = BTreeMap::new();
    let mut logger = results::Logger::default();
    let mut last_scan = Instant::now() - Duration::from_secs(10);
    let mut last_cleanup = Instant::now();
    let mut done_at: Option<Instant> = None;
    loop {
        // Results have no history: subscribe to a new analyzer quickly.
        if last_scan.elapsed() >= Duration::from_millis(100) {
            last_scan = Instant::now();
            for name in bus::result_services(run).unwrap_or_default() {
                if subs.contains_key(&name) {
                    continue;
                }
                // A service still being created fails to open: next scan.
                match bus::ResultsSubscriber::new(run, &name) {
                    Ok(s) => {
                        eprintln!(
                            "durian-viewer: following results/{name} ({:.2} s)",
                            started().elapsed().as_secs_f64()
                        );
                        subs.insert(name, s);
                    }
                    Err(e) => eprintln!("durian-viewer: results/{name} not ready: {e}"),
                }
            }
        }
        for (name, sub) in &subs {
            match sub.drain() {
                Ok(rs) => {
                    for r in rs.iter().filter(|r| selection.wants(&r.path)) {
                        if let Err(e) = logger.log(rec, r) {
                            eprintln!("durian-viewer: {name}: {e}");
                        }
                    }
                }
                Err(e) => eprintln!("durian-viewer: {name}: {e}"),
            }
        }
        shown.store(logger.logged, Ordering::Relaxed);
        if done.load(Ordering::Relaxed) {
            let t = *done_at.get_or_insert_with(Instant::now);
            // A killed analyzer's publisher counts until its dead node is cleaned.
            if last_cleanup.elapsed() >= Duration::from_millis(500) {
                last_cleanup = Instant::now();
                let _ = node.try_cleanup_dead_nodes();
            }
            let publishing = subs.values().any(|s| s.publishers() > 0);
            // Analyzers finish after the run's end; wait for them, not forever.
            if (!publishing && t.elapsed() > Duration::from_millis(500))
                || t.elapsed() > Duration::from_secs(60)
            {
                for sub in subs.values() {
                    for r in sub
                        .drain()
                        .unwrap_or_default()
                        .iter()
                        .filter(|r| selection.wants(&r.path))
                    {
                        let _ = logger.log(rec, r);
                    }
                }
                shown.store(logger.logged, Ordering::Relaxed);
                return;
            }
        }
        // Bursts of results (a report) must not overflow the lossy buffer.
        std::thread::sleep(Duration::from_millis(20));
    }
}
