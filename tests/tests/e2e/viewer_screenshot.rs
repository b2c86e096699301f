//! The viewer's default layout renders: a small run's recording (`durian
//! launch`, viewer in save mode) is served by the `rerun` web viewer of the
//! SDK's version, opened in headless Chromium by `tests/web/screenshot.mjs`
//! (playwright-core), and every panel of the layout must show something
//! other than a flat background. The screenshot is kept under
//! target/tmp/viewer-screenshot/.
//!
//! It needs Chromium (/usr/bin/chromium, or DURIAN_CHROMIUM) and Node.js
//! with npm (playwright-core is installed once into ~/.cache/durian/node, or
//! taken from DURIAN_NODE_MODULES); without them it says so and is skipped,
//! unless DURIAN_TEST_SCREENSHOT=1 (CI sets it) makes a missing piece fail.

use durian_tests::{assert_success, durian_bin, python, repo, scratch, target_tmp};
use std::net::{TcpListener, TcpStream};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The browser window, in CSS pixels (device scale 1).
const VIEWPORT: (u32, u32) = (1600, 1000);

/// Where the layout's views are, in fractions of the page (x0, y0, x1, y1):
/// below the top bar and above the time panel, the blueprint and selection
/// panels collapsed (at 1600x1000: pixels 0..1600 x 28..850).
const VIEW_AREA: [f64; 4] = [0.0, 0.028, 1.0, 0.85];

/// One view of the layout: the entity it shows (which the recording must
/// hold), its content (below its tab, with a margin) in fractions of
/// VIEW_AREA, and what it must at least show there.
struct Panel {
    name: &'static str,
    entity: &'static str,
    area: [f64; 4],
    /// Standard deviation of the luminance (0..255): a flat background is 0.
    min_std: f64,
    /// Fraction of coloured pixels (data: particles, series, colour maps,
    /// plot markers; the UI's text, axes and grid are grey). 0 for text.
    min_colored: f64,
}

/// The default layout (viewer/src/layout.rs), column shares 1.2 : 1 : 1.
#[rustfmt::skip]
const PANELS: &[Panel] = &[
    // Left: the particles over the legend (row shares 5 : 1).
    panel("particles", "/particles",         [0.010, 0.050, 0.365, 0.820], 10.0, 0.05),
    panel("legend",    "/legend",            [0.010, 0.875, 0.365, 0.990], 3.0, 0.0),
    // Middle: four time series.
    panel("sigma_xy",  "/stress/sigma_xy",   [0.385, 0.040, 0.680, 0.240], 3.0, 0.001),
    panel("pressure",  "/stress/pressure",   [0.385, 0.290, 0.680, 0.490], 3.0, 0.001),
    panel("U",         "/energy/U",          [0.385, 0.540, 0.680, 0.740], 3.0, 0.001),
    panel("Gamma",     "/dissipation/Gamma", [0.385, 0.790, 0.680, 0.990], 3.0, 0.001),
    // Right: three rendered plots.
    panel("P(Gamma)",  "/results/dissipation/p_gamma",           [0.695, 0.045, 0.990, 0.325], 3.0, 0.0003),
    panel("C_vy map",  "/results/velocity_field/vy/correlation", [0.695, 0.375, 0.990, 0.660], 3.0, 0.02),
    panel("S_vy",      "/results/velocity_field/vy/spectrum_kx", [0.695, 0.710, 0.990, 0.990], 3.0, 0.002),
];

const fn panel(
    name: &'static str,
    entity: &'static str,
    area: [f64; 4],
    min_std: f64,
    min_colored: f64,
) -> Panel {
    Panel {
        name,
        entity,
        area,
        min_std,
        min_colored,
    }
}

/// A panel's box in fractions of the page.
fn page_box(area: [f64; 4]) -> [f64; 4] {
    let [x0, y0, x1, y1] = VIEW_AREA;
    let (w, h) = (x1 - x0, y1 - y0);
    [
        x0 + area[0] * w,
        y0 + area[1] * h,
        x0 + area[2] * w,
        y0 + area[3] * h,
    ]
}

/// How long the page may take to load and settle: the small run's recording
/// took about 35 s to show every panel and settled within 60 s on a 2-core
/// machine with Chromium's software renderer (the default launch's took
/// 95 s, and 225 s to settle). The browser's run is bounded beyond that by
/// its last screenshot and closing.
const LOAD_TIMEOUT: Duration = Duration::from_secs(240);
const BROWSER_BOUND: Duration = Duration::from_secs(240 + 120);

/// The `rerun` CLI of the test environment (PyPI rerun-sdk, next to its python).
fn rerun_cli() -> PathBuf {
    python().parent().expect("venv bin").join("rerun")
}

/// A process in its own process group, stopped with its whole group when
/// dropped (a failed assertion included): the `rerun` entry point is a
/// Python wrapper around the real binary. Chromium's processes leave node's
/// group (Playwright starts the browser in a group of its own, its crash
/// handler in a session of its own): they are found by `marker`, the
/// browser profile's path, which each names in its command line.
struct Group {
    child: Child,
    marker: Option<PathBuf>,
    stopped: bool,
}

impl Group {
    fn spawn(cmd: &mut Command, marker: Option<PathBuf>) -> Group {
        let child = cmd
            .process_group(0)
            .spawn()
            .unwrap_or_else(|e| panic!("{cmd:?}: {e}"));
        Group {
            child,
            marker,
            stopped: false,
        }
    }

    fn signal(&self, signal: &str) {
        let _ = Command::new("kill")
            .args([signal, "--", &format!("-{}", self.child.id())])
            .stderr(Stdio::null())
            .status();
    }

    /// Waits until the leader exits, at most `bound`: then stops the group.
    fn wait_within(&mut self, bound: Duration, what: &str) -> std::process::ExitStatus {
        let t = Instant::now();
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                return status;
            }
            if t.elapsed() > bound {
                self.stop();
                panic!(
                    "{what} did not finish within {} s: stopped",
                    bound.as_secs()
                );
            }
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    /// SIGTERM first where a browser is to be closed (the script closes it),
    /// then SIGKILL to the group and to every process that names the marker.
    fn stop(&mut self) {
        if std::mem::replace(&mut self.stopped, true) {
            return;
        }
        if self.marker.is_some() && self.child.try_wait().unwrap().is_none() {
            self.signal("-TERM");
            let t = Instant::now();
            while self.child.try_wait().unwrap().is_none() && t.elapsed() < Duration::from_secs(5) {
                std::thread::sleep(Duration::from_millis(100));
            }
        }
        self.signal("-KILL");
        let _ = self.child.wait();
        if let Some(marker) = &self.marker {
            kill_naming(marker);
        }
    }
}

impl Drop for Group {
    fn drop(&mut self) {
        self.stop();
    }
}

/// SIGKILL to every process whose command line names `marker`.
fn kill_naming(marker: &Path) {
    let marker = marker.as_os_str().as_encoded_bytes();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let cmdline = std::fs::read(entry.path().join("cmdline")).unwrap_or_default();
        if pid != std::process::id() && cmdline.windows(marker.len()).any(|w| w == marker) {
            let _ = Command::new("kill")
                .args(["-KILL", &pid.to_string()])
                .stderr(Stdio::null())
                .status();
        }
    }
}

/// Whether `program --version` runs.
fn runs(program: &Path) -> bool {
    Command::new(program)
        .arg("--version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

fn chromium() -> PathBuf {
    std::env::var_os("DURIAN_CHROMIUM")
        .map(PathBuf::from)
        .unwrap_or_else(|| "/usr/bin/chromium".into())
}

/// The `node_modules` with playwright-core: DURIAN_NODE_MODULES, else
/// ~/.cache/durian/node, installed there from tests/web/package.json by
/// npm unless the same package.json was installed before (as .ci/run does).
fn node_modules() -> Result<PathBuf, String> {
    if let Some(dir) = std::env::var_os("DURIAN_NODE_MODULES") {
        return Ok(dir.into());
    }
    let home = std::env::var_os("HOME").ok_or("HOME is not set")?;
    let dir = Path::new(&home).join(".cache/durian/node");
    let wanted = std::fs::read_to_string(repo().join("tests/web/package.json")).unwrap();
    let stamp = dir.join("durian-package.json");
    if std::fs::read_to_string(&stamp).ok().as_deref() == Some(wanted.as_str()) {
        return Ok(dir.join("node_modules"));
    }
    if !runs(Path::new("npm")) {
        return Err("npm is missing (it installs playwright-core)".into());
    }
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("package.json"), &wanted).unwrap();
    let out = Command::new("npm")
        .args([
            "install",
            "--no-audit",
            "--no-fund",
            "--no-update-notifier",
            "--no-package-lock",
            "--loglevel=error",
        ])
        .current_dir(&dir)
        .output()
        .unwrap();
    if !out.status.success() {
        return Err(format!(
            "npm install playwright-core in {} failed: {}",
            dir.display(),
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    std::fs::write(&stamp, wanted).unwrap();
    Ok(dir.join("node_modules"))
}

/// What the browser needs, or why it cannot run here.
fn browser_pieces() -> Result<PathBuf, String> {
    if !chromium().exists() {
        return Err(format!(
            "no Chromium at {} (apt-get install chromium)",
            chromium().display()
        ));
    }
    if !runs(Path::new("node")) {
        return Err("node is missing".into());
    }
    node_modules()
}

/// A free TCP port on loopback.
fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A small run with the default launch file's analyzers, the viewer saving
/// its recording; returns the `view.rrd`. The shear is slow enough (some
/// 60,000 steps, 300 frames) for the run to last a few seconds: the viewer
/// finds the analyzers' result feeds some 0.5 s after it starts, and a run
/// over before then leaves results out of the recording.
fn small_run(dir: &Path) -> PathBuf {
    let analyzers: String = [
        "rheology",
        "dissipation",
        "velocity",
        "vacf",
        "diffusion",
        "velocity_field",
        "displacement_field",
    ]
    .iter()
    .map(|name| format!("[[analyzer]]\nname = \"{name}\"\nfrom = 0.05\n\n"))
    .collect();
    let file = dir.join("launch.toml");
    std::fs::write(
        &file,
        format!(
            "[run]\nname = \"shot\"\noutput_dir = \"{}\"\n\n[sim]\nn = 300\nshear_rate = 5e-5\nstrain = 0.3\n\n{analyzers}[viewer]\nmode = \"save\"\n",
            dir.join("runs").display()
        ),
    )
    .unwrap();
    let mut launch = Group::spawn(
        Command::new(durian_bin())
            .arg("launch")
            .arg(&file)
            .stdout(Stdio::null())
            .stderr(Stdio::piped()),
        None,
    );
    let mut stderr = launch.child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut stderr, &mut s).ok();
        s
    });
    let status = launch.wait_within(Duration::from_secs(300), "durian launch");
    let stderr = reader.join().unwrap();
    assert!(status.success(), "durian launch failed: {stderr}");
    let run = std::fs::read_dir(dir.join("runs"))
        .unwrap()
        .next()
        .expect("a run directory")
        .unwrap()
        .path();
    let rrd = run.join("view.rrd");
    assert!(rrd.exists(), "{} is missing: {stderr}", rrd.display());
    rrd
}

#[test]
fn the_default_layout_renders_every_panel_in_a_browser() {
    let node_modules = match browser_pieces() {
        Ok(dir) => dir,
        Err(why) => {
            assert!(
                std::env::var_os("DURIAN_TEST_SCREENSHOT").is_none(),
                "DURIAN_TEST_SCREENSHOT is set but the browser cannot run: {why}"
            );
            eprintln!("viewer screenshot skipped: {why}");
            return;
        }
    };
    let dir = scratch("viewer-screenshot");
    let rrd = small_run(&dir);
    let verify = Command::new(rerun_cli())
        .args(["rrd", "verify"])
        .arg(&rrd)
        .env("RERUN_ANALYTICS", "false")
        .output()
        .unwrap();
    assert_success(&verify);
    // Every panel's entity is in the recording (else the run, not the
    // layout, is at fault).
    let print = Command::new(rerun_cli())
        .args(["rrd", "print", "--verbose"])
        .arg(&rrd)
        .env("RERUN_ANALYTICS", "false")
        .output()
        .unwrap();
    assert_success(&print);
    let printed = String::from_utf8_lossy(&print.stdout);
    let missing: Vec<_> = PANELS
        .iter()
        .filter(|p| !printed.contains(&format!(" - {} - ", p.entity)))
        .map(|p| p.entity)
        .collect();
    assert!(
        missing.is_empty(),
        "the recording {} lacks {missing:?}",
        rrd.display()
    );

    // The recording served by the web viewer (HTTP) and its gRPC proxy,
    // both on loopback.
    let (grpc, web) = (free_port(), free_port());
    let serve_log = dir.join("rerun-serve.log");
    let mut server = Group::spawn(
        Command::new(rerun_cli())
            .arg(&rrd)
            .args(["--serve-web", "--bind", "127.0.0.1"])
            .args(["--port", &grpc.to_string()])
            .args(["--web-viewer-port", &web.to_string()])
            .env("RERUN_ANALYTICS", "false")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&serve_log).unwrap()),
        None,
    );
    let t = Instant::now();
    while TcpStream::connect(("127.0.0.1", web)).is_err() {
        let log = || std::fs::read_to_string(&serve_log).unwrap_or_default();
        if let Some(status) = server.child.try_wait().unwrap() {
            panic!("rerun --serve-web exited ({status}): {}", log());
        }
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "rerun --serve-web did not listen on {web}: {}",
            log()
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    let url = format!(
        "http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy&renderer=webgl"
    );

    let regions: Vec<_> = PANELS
        .iter()
        .map(|p| serde_json::json!({"name": p.name, "box": page_box(p.area)}))
        .collect();
    // The screenshot and its statistics at a stable path (CI prints it).
    let kept = target_tmp().join("viewer-screenshot");
    let _ = std::fs::remove_dir_all(&kept);
    std::fs::create_dir_all(&kept).unwrap();
    let (shot, stats) = (kept.join("viewer.png"), kept.join("viewer.json"));
    let profile = dir.join("chromium-profile");
    let mut node = Group::spawn(
        Command::new("node")
            .arg(repo().join("tests/web/screenshot.mjs"))
            .arg("--url")
            .arg(&url)
            .arg("--out")
            .arg(&shot)
            .args(["--viewport", &format!("{}x{}", VIEWPORT.0, VIEWPORT.1)])
            .args(["--timeout", &LOAD_TIMEOUT.as_secs().to_string()])
            .args(["--regions", &serde_json::Value::from(regions).to_string()])
            .arg("--node-modules")
            .arg(&node_modules)
            .arg("--chromium")
            .arg(chromium())
            .arg("--user-data-dir")
            .arg(&profile)
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(&stats).unwrap())
            .stderr(Stdio::inherit()),
        Some(profile.clone()),
    );
    let status = node.wait_within(BROWSER_BOUND, "the browser (tests/web/screenshot.mjs)");
    drop(node);
    drop(server);
    let _ = std::fs::remove_dir_all(&profile);
    assert!(
        status.success(),
        "tests/web/screenshot.mjs failed: {status}"
    );

    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    eprintln!(
        "loaded after {} s, settled: {}",
        report["loaded_s"], report["settled"]
    );
    let mut failures = Vec::new();
    for (p, r) in PANELS.iter().zip(report["regions"].as_array().unwrap()) {
        assert_eq!(r["name"], p.name);
        let (std, colored) = (r["std"].as_f64().unwrap(), r["colored"].as_f64().unwrap());
        eprintln!("  {r}");
        if std < p.min_std || colored < p.min_colored {
            failures.push(format!(
                "{}: std {std} (at least {}), coloured {colored} (at least {})",
                p.name, p.min_std, p.min_colored
            ));
        }
    }
    assert!(
        failures.is_empty() && report["settled"] == true,
        "panels blank or the page never settled (see {}): {failures:?}; {report}",
        shot.display()
    );
}
