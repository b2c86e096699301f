//! `durian-viewer --live RUN`: streams a running (or replayed) run to Rerun:
//! the lossy preview feed (it never slows the simulator) and every
//! analyzer's results, found on the bus as they appear, including analyzers
//! started later. Modes: `connect` to a running viewer, `serve` a web viewer
//! on loopback, `save` an `.rrd`; `auto` picks; `--rrd` always saves a copy.

use anyhow::{Context, anyhow, bail};
use clap::Parser;
use durian_schema::bus;
use durian_schema::executables::on_path;
use durian_schema::source::{FrameSource, Item, LiveSource, Streams};
use durian_schema::v1;
use durian_schema::viewer_options::{ColorBy, ViewerMode};
use durian_viewer::{layout, results, scene, set_strain};
use std::collections::BTreeMap;
use std::os::unix::process::CommandExt;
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
    /// Where the recording goes (off: refused, there is nothing to do).
    #[arg(long, value_enum, default_value_t = ViewerMode::Auto)]
    mode: ViewerMode,
    /// The viewer's gRPC address (connect, serve, auto).
    #[arg(long, default_value = "rerun+http://127.0.0.1:9876/proxy")]
    url: String,
    /// Also (for save: only) record into this .rrd.
    #[arg(long)]
    rrd: Option<PathBuf>,
    /// The web viewer's port (serve).
    #[arg(long, default_value_t = 9090)]
    web_port: u16,
    /// The particle quantity that sets the colour.
    #[arg(long, value_enum, default_value_t = ColorBy::Vy)]
    color_by: ColorBy,
    /// At most this many particle snapshots per second.
    #[arg(long, default_value_t = 10.0)]
    max_fps: f64,
    /// Result path prefixes to show (default: all but the field analyzers' non-headline fields).
    #[arg(long)]
    show: Vec<String>,
    /// How long to wait for the run to appear (seconds).
    #[arg(long, default_value_t = 60.0)]
    wait: f64,
    /// Also write the last rendering of every plot here as PNG, at the end.
    #[arg(long)]
    plots: Option<PathBuf>,
    /// An analyzer whose results to follow before joining the run
    /// (repeatable): the run waits for the viewer, so none of that
    /// analyzer's results is missed, even a short run's final burst, which
    /// can be longer than a results service's history. Given up on 30 s
    /// after the run appears.
    #[arg(long = "results-of", value_name = "ANALYZER")]
    results_of: Vec<String>,
    /// Only check that the mode can work here (e.g. `rerun` for serve, a
    /// listening viewer for connect) and exit: 0 if so, else 1 with why.
    #[arg(long)]
    check: bool,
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

/// The recording stream for the chosen mode, and the mode it came to.
fn recording(args: &Args) -> anyhow::Result<(rerun::RecordingStream, ViewerMode)> {
    use rerun::sink::{FileSink, GrpcSink, LogSink};
    let builder = || {
        // The run id names the recording in the viewer's list; setting an id
        // turns off sending the recording's properties, so turn it back on.
        rerun::RecordingStreamBuilder::new("durian")
            .recording_id(args.live.clone())
            .recording_name(args.live.clone())
            .send_properties(true)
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
    let mode = match mode_for(args, addr) {
        Ok(m) => m,
        // Every mode saves the recording: one that cannot stream still does.
        Err(e) if args.rrd.is_some() && !args.check => {
            eprintln!("durian-viewer: WARNING: {e:#}; only saving the recording");
            ViewerMode::Save
        }
        Err(e) => return Err(e),
    };
    // Not empty: Save comes only with --rrd.
    let mut sinks: Vec<Box<dyn LogSink>> = Vec::new();
    if mode == ViewerMode::Connect {
        sinks.push(grpc()?);
    }
    if let Some(f) = file()? {
        sinks.push(f);
    }
    Ok((builder().set_sinks(sinks)?, mode))
}

/// The mode that `--mode` comes to here, Connect or Save: starts what it
/// needs (a spawned viewer, a web server) unless `--check`.
fn mode_for(args: &Args, addr: std::net::SocketAddr) -> anyhow::Result<ViewerMode> {
    Ok(match args.mode {
        ViewerMode::Auto if listening(addr) => ViewerMode::Connect,
        ViewerMode::Auto
            if on_path("rerun")
                && !args.check
                && (std::env::var_os("DISPLAY").is_some()
                    || std::env::var_os("WAYLAND_DISPLAY").is_some()) =>
        {
            let opts = rerun::SpawnOptions {
                port: addr.port(),
                ..Default::default()
            };
            rerun::spawn(&opts).map_err(|e| anyhow!("spawning the rerun viewer: {e}"))?;
            ViewerMode::Connect
        }
        ViewerMode::Auto | ViewerMode::Save if args.check || args.rrd.is_some() => ViewerMode::Save,
        ViewerMode::Auto | ViewerMode::Save => bail!("--mode save needs --rrd FILE"),
        ViewerMode::Connect => {
            if !listening(addr) {
                bail!(
                    "no Rerun viewer listens at {} (start one with `rerun`, or use --mode save)",
                    args.url
                );
            }
            ViewerMode::Connect
        }
        ViewerMode::Off => bail!("--mode off: there is no recording to make"),
        ViewerMode::Serve => {
            if !on_path("rerun") {
                bail!(
                    "--mode serve needs the `rerun` binary on PATH (pip install rerun-sdk==0.36.3), or use --mode save"
                );
            }
            let page = format!(
                "http://127.0.0.1:{}/?url={}",
                args.web_port,
                args.url
                    .replace(':', "%3A")
                    .replace('/', "%2F")
                    .replace('+', "%2B")
            );
            if args.check {
                return Ok(ViewerMode::Connect);
            }
            if listening(addr) {
                eprintln!(
                    "durian-viewer: web viewer at {page} (a server that was already running)"
                );
            } else {
                // The viewer outlives this process so the run stays
                // inspectable; in its own process group, so that one kill
                // stops the `rerun` wrapper and the server it starts.
                let server = std::process::Command::new("rerun")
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
                    .env("RERUN_ANALYTICS", "false")
                    .process_group(0)
                    .spawn()
                    .context("starting rerun --serve-web")?;
                let deadline = Instant::now() + Duration::from_secs(20);
                while !listening(addr) {
                    if Instant::now() > deadline {
                        bail!("rerun --serve-web did not start listening on {addr}");
                    }
                    std::thread::sleep(Duration::from_millis(200));
                }
                eprintln!(
                    "durian-viewer: web viewer at {page}; it keeps serving after the run ends (stop it with `kill -- -{}`)",
                    server.id()
                );
            }
            ViewerMode::Connect
        }
    })
}

/// When this process started (for the timing in its messages).
fn started() -> Instant {
    static START: std::sync::OnceLock<Instant> = std::sync::OnceLock::new();
    *START.get_or_init(Instant::now)
}

fn main() -> std::process::ExitCode {
    started();
    // The guide's page of this command line (`durian reference` asks for it).
    if std::env::args().nth(1).as_deref() == Some("--markdown-help") {
        let options = clap_markdown::MarkdownOptions::new().show_footer(false);
        print!("{}", clap_markdown::help_markdown_custom::<Args>(&options));
        return std::process::ExitCode::SUCCESS;
    }
    match run(Args::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("durian-viewer: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(args: Args) -> anyhow::Result<()> {
    let color_by = args.color_by;
    if args.max_fps.is_nan() || args.max_fps <= 0.0 {
        bail!("--max-fps {}: must be positive", args.max_fps);
    }
    if args.check {
        let addr = socket_of(&args.url)?;
        let mode = mode_for(&args, addr)?;
        eprintln!(
            "durian-viewer: --mode {:?} can work here ({mode})",
            args.mode
        );
        return Ok(());
    }
    let (rec, mode) = recording(&args)?;
    layout::default_blueprint().send(&rec, layout::activation())?;
    scene::style_series(&rec)?;
    // Results arrive on their own services, polled beside the frames from
    // the start: their history holds only the last RESULTS_HISTORY, so a
    // subscriber that joins late misses earlier ones.
    let done = Arc::new(AtomicBool::new(false));
    let shown = Arc::new(AtomicU64::new(0));
    let following = Arc::new(std::sync::Mutex::new(Vec::<String>::new()));
    let join_results = {
        let (rec, done, shown, run) = (rec.clone(), done.clone(), shown.clone(), args.live.clone());
        let selection = results::Selection {
            show: args.show.clone(),
        };
        let plots = args.plots.clone();
        // One thread follows the bus, another draws: rendering a burst of
        // plots must not keep the poller from a new analyzer's service.
        let (tx, rx) = std::sync::mpsc::channel();
        let following = following.clone();
        let poller =
            std::thread::spawn(move || poll_results(&run, &selection, &done, &following, tx));
        let drawer = std::thread::spawn(move || {
            let logger = draw_results(&rec, rx, &shown);
            if let Some(dir) = plots
                && let Err(e) = logger.write_plots(&dir)
            {
                eprintln!("durian-viewer: writing the plots: {e}");
            }
        });
        move || {
            let _ = poller.join();
            let _ = drawer.join();
        }
    };

    let streams = Streams {
        frames: false,
        observables: false,
        preview: true,
    };
    wait_for_results(
        &args.live,
        &args.results_of,
        &following,
        Duration::from_secs_f64(args.wait),
    );
    let mut source = LiveSource::connect(&args.live, streams, Duration::from_secs_f64(args.wait))?;
    let info = source.run_info().clone();
    rec.log_static(
        "run",
        &rerun::TextDocument::from_markdown(format!(
            "**{}**: N = {}, L = {:.2}, phi = {:.3}, {} drag, {} contacts, shear rate {:e}, target strain {}, dt {}, seed {}",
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
            Item::Observables(_) | Item::Gap(_) => {}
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
    join_results();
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

/// Draws the results as they come, everything waiting at once.
fn draw_results(
    rec: &rerun::RecordingStream,
    rx: std::sync::mpsc::Receiver<v1::Result>,
    shown: &AtomicU64,
) -> results::Logger {
    let mut logger = results::Logger::default();
    while let Ok(first) = rx.recv() {
        let batch: Vec<v1::Result> = std::iter::once(first).chain(rx.try_iter()).collect();
        for e in logger.log_batch(rec, &batch) {
            eprintln!("durian-viewer: {e}");
        }
        shown.store(logger.logged, Ordering::Relaxed);
    }
    logger
}

/// How long the analyzers named by --results-of have, once the run is on
/// the bus, to make their results services.
const RESULTS_WAIT: Duration = Duration::from_secs(30);

/// Waits until the poller follows the results of every analyzer in `names`
/// of run `run`: they make their services once the run is on the bus
/// (after its packing is relaxed, which `wait` bounds), then within
/// [`RESULTS_WAIT`]; past either, says which it does not follow yet.
fn wait_for_results(
    run: &str,
    names: &[String],
    following: &std::sync::Mutex<Vec<String>>,
    wait: Duration,
) {
    if names.is_empty() {
        return;
    }
    let on_bus = || {
        bus::runs().is_ok_and(|runs| runs.get(run).is_some_and(|s| s.iter().any(|s| s == "run")))
    };
    let until = Instant::now() + wait;
    while !on_bus() && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(50));
    }
    let until = Instant::now() + RESULTS_WAIT;
    loop {
        let missing: Vec<&String> = {
            let f = following.lock().expect("poller alive");
            names.iter().filter(|n| !f.contains(n)).collect()
        };
        if missing.is_empty() {
            return;
        }
        if Instant::now() > until {
            eprintln!(
                "durian-viewer: WARNING: no results service of {missing:?} {:.0} s after the run appeared: joining the run without them",
                RESULTS_WAIT.as_secs_f64()
            );
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Polls every analyzer's results service until the run is over and every
/// analyzer has gone (they publish their final results after the run's
/// end), passing on the selected results.
fn poll_results(
    run: &str,
    selection: &results::Selection,
    done: &AtomicBool,
    following: &std::sync::Mutex<Vec<String>>,
    tx: std::sync::mpsc::Sender<v1::Result>,
) {
    let node = match bus::node("durian-viewer") {
        Ok(n) => n,
        Err(e) => {
            eprintln!("durian-viewer: results: {e}");
            return;
        }
    };
    let mut subs: BTreeMap<String, bus::ResultsSubscriber> = BTreeMap::new();
    let mut last_scan = Instant::now() - Duration::from_secs(10);
    let mut last_cleanup = Instant::now();
    let mut done_at: Option<Instant> = None;
    let pass_on = |sub: &bus::ResultsSubscriber, name: &str| match sub.drain() {
        Ok(rs) => {
            for r in rs.into_iter().filter(|r| selection.wants(&r.path)) {
                let _ = tx.send(r);
            }
        }
        Err(e) => eprintln!("durian-viewer: {name}: {e}"),
    };
    loop {
        // Results keep a short history (bus::RESULTS_HISTORY), so a new
        // analyzer found within a few of its reports loses none: scan often.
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
                        following.lock().expect("viewer alive").push(name.clone());
                        subs.insert(name, s);
                    }
                    Err(e) => eprintln!("durian-viewer: results/{name} not ready: {e}"),
                }
            }
        }
        for (name, sub) in &subs {
            pass_on(sub, name);
        }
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
                for (name, sub) in &subs {
                    pass_on(sub, name);
                }
                return;
            }
        }
        // Bursts of results (a report) must not overflow the lossy buffer.
        std::thread::sleep(Duration::from_millis(20));
    }
}
