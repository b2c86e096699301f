//! `durian launch` and `durian replay` end to end: real processes, the
//! Rerun recording checked by the `rerun` CLI of the SDK's version, plug-in
//! analyzers in Rust and Python.

use durian_schema::mcap_log::LogReader;
use durian_tests::{assert_success, durian_bin, python, repo, scratch};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The `rerun` CLI of the test environment (PyPI rerun-sdk, next to its python).
fn rerun_cli() -> PathBuf {
    python().parent().expect("venv bin").join("rerun")
}

/// A launch file for a small, fast run with `analyzers` (TOML) appended.
fn launch_file(dir: &Path, strain: f64, analyzers: &str, viewer: &str) -> PathBuf {
    let path = dir.join("launch.toml");
    std::fs::write(
        &path,
        format!(
            "[run]\nname = \"tiny\"\noutput_dir = \"{}\"\nanalyzer_threads = 1\n\n[sim]\nn = 300\nshear_rate = 1e-2\nstrain = {strain}\n\n{analyzers}\n[viewer]\n{viewer}\n",
            dir.join("runs").display()
        ),
    )
    .unwrap();
    path
}

const BUILTIN: &str = r#"
[[analyzer]]
name = "rheology"
from = 0.05

[[analyzer]]
name = "dissipation"
from = 0.05

[[analyzer]]
name = "velocity_field"
from = 0.05
"#;

fn plugins() -> String {
    format!(
        r#"
[[analyzer]]
name = "contacts"
command = ["{{bin_dir}}/examples/contacts", "--live", "{{run_id}}", "--out", "{{run_dir}}", "--param", "from=0.05"]

[[analyzer]]
name = "stress_stats"
command = ["{}", "{}", "--live", "{{run_id}}", "--out", "{{run_dir}}", "--param", "from=0.05", "--durian", "{}"]
frames = false
"#,
        python().display(),
        repo()
            .join("analyzers/examples/python/stress_stats.py")
            .display(),
        durian_bin().display()
    )
}

/// The one run directory under `dir/runs`.
fn run_dir(dir: &Path) -> PathBuf {
    let mut dirs: Vec<_> = std::fs::read_dir(dir.join("runs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(dirs.len(), 1, "{dirs:?}");
    dirs.pop().unwrap()
}

/// Whether the shear is under way: the one run's log under `dir/runs` has
/// grown past `bytes`.
fn log_bigger_than(dir: &Path, bytes: u64) -> bool {
    std::fs::read_dir(dir.join("runs"))
        .ok()
        .and_then(|mut d| d.next())
        .map(|e| e.unwrap().path().join("frames.mcap"))
        .is_some_and(|p| p.metadata().is_ok_and(|m| m.len() > bytes))
}

/// The `pgrep -f` pattern of analyzer `name` of the run under `dir` (the
/// tests run at once, and each has such an analyzer).
fn analyzer_of(dir: &Path, name: &str) -> String {
    format!(
        "analyze {name} --live tiny-[0-9-]+ --config {}/",
        dir.display()
    )
}

/// The pid of analyzer `name` of the launch in `dir`, once the shear is
/// under way (its log past `log_bytes`).
fn running_analyzer(dir: &Path, name: &str, log_bytes: u64) -> String {
    let t = Instant::now();
    loop {
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "the run never started"
        );
        let found = Command::new("pgrep")
            .args(["-f", &analyzer_of(dir, name)])
            .output()
            .unwrap();
        let pid = String::from_utf8_lossy(&found.stdout)
            .lines()
            .next()
            .map(str::to_owned);
        if let (Some(pid), true) = (pid, log_bigger_than(dir, log_bytes)) {
            return pid;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Reads the whole log: complete (footer read) with an end record.
fn complete_log(path: &Path) {
    let mut r = LogReader::open(path).unwrap();
    let ends = r
        .by_ref()
        .filter(|e| {
            matches!(
                e.as_ref().unwrap().message,
                durian_schema::mcap_log::LogMessage::End(_)
            )
        })
        .count();
    assert!(
        r.is_complete() && ends == 1,
        "{} is not complete ({ends} end records)",
        path.display()
    );
}

/// What `rerun rrd print --verbose` says of a recording.
fn printed(rrd: &Path) -> String {
    let print = Command::new(rerun_cli())
        .args(["rrd", "print", "--verbose"])
        .arg(rrd)
        .env("RERUN_ANALYTICS", "false")
        .output()
        .unwrap();
    assert_success(&print);
    String::from_utf8_lossy(&print.stdout).into_owned()
}

/// `durian launch FILE` (with `env` set), which must fail: its stderr.
fn launch_fails(file: &Path, env: &[(&str, &str)]) -> String {
    let out = Command::new(durian_bin())
        .arg("launch")
        .arg(file)
        .envs(env.iter().copied())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success(), "the launch succeeded:\n{stderr}");
    stderr
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(
        &std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
    )
    .unwrap()
}

#[test]
fn launch_runs_every_process_and_replay_reproduces_them() {
    let dir = scratch("launch");
    let file = launch_file(
        &dir,
        0.2,
        &(BUILTIN.to_owned() + &plugins()),
        "mode = \"save\"",
    );
    let out = Command::new(durian_bin())
        .arg("launch")
        .arg(&file)
        .output()
        .unwrap();
    assert_success(&out);
    let run = run_dir(&dir);
    complete_log(&run.join("frames.mcap"));
    // The launch ends with the outcomes, the headline numbers as the
    // summaries have them, and where the plots and the recording are.
    let stderr = String::from_utf8_lossy(&out.stderr);
    let sigma = json(&run.join("rheology.json"))["sigma_xy"]["mean"]
        .as_f64()
        .unwrap();
    for line in [
        "durian: sim ok, rheology ok, dissipation ok, velocity_field ok, contacts ok, stress_stats ok, viewer ok".to_string(),
        format!("sigma_xy = {} ± ", durian_sim::terminal_numbers::num(sigma)),
        "<Gamma> = ".into(),
        "sum rule <Gamma>/(L^2 <sigma_xy>) - 1 = ".into(),
        "xi = ".into(),
        format!("plots: {}/", run.join("plots").display()),
        format!("recording: {}", run.join("view.rrd").display()),
    ] {
        assert!(stderr.contains(&line), "{line:?} missing from:\n{stderr}");
    }
    // The viewer's plots as PNG files, e.g. the C_vy map.
    let png = std::fs::read(run.join("plots/velocity_field/vy/correlation.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG"), "not a PNG");
    assert_eq!(
        std::fs::read_to_string(run.join("launch.toml")).unwrap(),
        std::fs::read_to_string(&file).unwrap()
    );
    for name in [
        "rheology",
        "dissipation",
        "velocity_field",
        "contacts",
        "stress_stats",
    ] {
        let summary = json(&run.join(format!("{name}.json")));
        assert_eq!(summary["complete"], true, "{name}: {summary}");
        if name != "stress_stats" {
            complete_log(&run.join(format!("{name}.mcap")));
        }
    }
    // The Python plug-in saw the same observables as the built-in rheology.
    let (rh, py) = (
        json(&run.join("rheology.json")),
        json(&run.join("stress_stats.json")),
    );
    let (a, b) = (
        rh["sigma_xy"]["mean"].as_f64().unwrap(),
        py["sigma_xy"]["mean"].as_f64().unwrap(),
    );
    assert!((a / b - 1.0).abs() < 1e-9, "sigma_xy {a} vs {b}");

    // The recording verifies and holds the particles, the cell, the series
    // and the results of built-in and plug-in analyzers alike.
    let rrd = run.join("view.rrd");
    let verify = Command::new(rerun_cli())
        .args(["rrd", "verify"])
        .arg(&rrd)
        .env("RERUN_ANALYTICS", "false")
        .output()
        .unwrap();
    assert_success(&verify);
    let text = printed(&rrd);
    for entity in [
        "/particles",
        "/cell",
        "/stress/sigma_xy",
        "/results/dissipation/p_gamma",
        "/results/velocity_field/vy/correlation",
        "/results/velocity_field/vy/spectrum_kx",
        "/results/contacts/steady/z",
        "/results/stress_stats/",
        // The recording is named (the viewer lists it by its run id).
        "/__properties@RecordingInfo:name",
    ] {
        assert!(text.contains(entity), "{entity} missing from the recording");
    }

    // Replay: the same analyzers by the live code path, summaries bit for
    // bit, and the viewer shows the replayed run's results.
    let rep = dir.join("replay");
    let out = Command::new(durian_bin())
        .arg("replay")
        .arg(run.join("frames.mcap"))
        .arg("--out")
        .arg(&rep)
        .args(["--viewer", "save"])
        .output()
        .unwrap();
    assert_success(&out);
    for name in [
        "rheology",
        "dissipation",
        "velocity_field",
        "contacts",
        "stress_stats",
    ] {
        let (a, b) = (
            run.join(format!("{name}.json")),
            rep.join(format!("{name}.json")),
        );
        assert_eq!(
            std::fs::read(&a).unwrap(),
            std::fs::read(&b).unwrap(),
            "{name} summaries differ"
        );
    }
    let text = printed(&rep.join("view.rrd"));
    for entity in [
        "/particles",
        "/results/dissipation/p_gamma",
        "/results/stress_stats/",
    ] {
        assert!(
            text.contains(entity),
            "{entity} missing from the replay's recording"
        );
    }
}

#[test]
fn a_killed_analyzer_is_reported_and_the_run_completes() {
    let dir = scratch("launch-kill");
    let file = launch_file(&dir, 0.6, BUILTIN, "mode = \"off\"");
    let launcher = Command::new(durian_bin())
        .arg("launch")
        .arg(&file)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the shear is under way (the log grows), then kill one analyzer.
    let t = Instant::now();
    let victim = running_analyzer(&dir, "dissipation", 1_000_000);
    Command::new("kill").args(["-9", &victim]).status().unwrap();
    let out = launcher.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success(),
        "the launcher should report the failure"
    );
    assert!(
        stderr.contains("dissipation") && stderr.contains("signal 9"),
        "{stderr}"
    );
    assert!(
        stderr.contains("carrying on without dissipation"),
        "{stderr}"
    );
    let run = run_dir(&dir);
    complete_log(&run.join("frames.mcap"));
    for name in ["rheology", "velocity_field"] {
        assert_eq!(
            json(&run.join(format!("{name}.json")))["complete"],
            true,
            "{name}"
        );
    }
    assert!(
        t.elapsed() < Duration::from_secs(90),
        "the dead analyzer stalled the run"
    );
}

#[test]
fn a_malformed_launch_file_names_the_line_and_key() {
    let dir = scratch("launch-bad");
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        "[run]\nname = \"x\"\n\n[sim]\nn = 300\nshear_rate = 1e-2\nstrian = 0.2\n",
    )
    .unwrap();
    let stderr = launch_fails(&bad, &[]);
    assert!(
        stderr.contains("bad.toml") && stderr.contains("line 7") && stderr.contains("strian"),
        "{stderr}"
    );
    std::fs::write(
        &bad,
        "[[analyzer]]\nname = \"velocity_field\"\nfit_kmin = -1\n",
    )
    .unwrap();
    let stderr = launch_fails(&bad, &[]);
    assert!(
        stderr.contains("bad.toml:3") && stderr.contains("fit_kmin"),
        "{stderr}"
    );
    // A value that parses but cannot be used names its line too.
    std::fs::write(
        &bad,
        "[run]\nname = \"x\"\n\n[sim]\nn = 300\nshear_rate = -1\n",
    )
    .unwrap();
    let stderr = launch_fails(&bad, &[]);
    assert!(
        stderr.contains("bad.toml:6: sim.shear_rate = -1: "),
        "{stderr}"
    );
}

#[test]
fn ctrl_c_stops_everything_in_order_with_every_file_complete() {
    let dir = scratch("launch-int");
    let file = launch_file(&dir, 5.0, BUILTIN, "mode = \"save\"");
    let launcher = Command::new(durian_bin())
        .arg("launch")
        .arg(&file)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t = Instant::now();
    loop {
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "the run never started"
        );
        if log_bigger_than(&dir, 2_000_000) {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    // What a terminal's Ctrl-C does: SIGINT to the launcher (the children
    // are in their own process groups and hear it from the launcher).
    Command::new("kill")
        .args(["-INT", &launcher.id().to_string()])
        .status()
        .unwrap();
    let out = launcher.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("stopping"), "{stderr}");
    // The stop's doing, said as such: no process is reported as failed.
    assert!(!out.status.success(), "{stderr}");
    assert!(
        stderr.contains("sim INTERRUPTED")
            && stderr.contains("interrupted before its end: ")
            && !stderr.contains("FAILED")
            && !stderr.contains("process(es) failed"),
        "{stderr}"
    );
    let run = run_dir(&dir);
    complete_log(&run.join("frames.mcap"));
    let end = LogReader::open(run.join("frames.mcap"))
        .unwrap()
        .filter_map(|e| match e.unwrap().message {
            durian_schema::mcap_log::LogMessage::End(e) => Some(e),
            _ => None,
        })
        .next()
        .unwrap();
    assert_eq!(end.reason, "interrupted");
    assert!(end.strain < 5.0);
    for name in ["rheology", "dissipation", "velocity_field"] {
        complete_log(&run.join(format!("{name}.mcap")));
        assert!(json(&run.join(format!("{name}.json")))["analyzer"] == name);
    }
    let verify = Command::new(rerun_cli())
        .args(["rrd", "verify"])
        .arg(run.join("view.rrd"))
        .env("RERUN_ANALYTICS", "false")
        .output()
        .unwrap();
    assert_success(&verify);
}

#[test]
fn a_viewer_mode_that_cannot_work_is_refused_before_the_run_starts() {
    let dir = scratch("launch-serve");
    let file = launch_file(&dir, 0.1, BUILTIN, "mode = \"serve\"");
    // A PATH without `rerun` (the tests' venv has one).
    let stderr = launch_fails(&file, &[("PATH", "/usr/bin:/bin")]);
    assert!(
        stderr.contains("viewer mode serve") && stderr.contains("`rerun`"),
        "{stderr}"
    );
    assert!(!dir.join("runs").exists(), "a run directory was made");
    // Connect with nothing listening: refused the same way.
    let file = launch_file(
        &dir,
        0.1,
        BUILTIN,
        "mode = \"connect\"\nurl = \"rerun+http://127.0.0.1:9/proxy\"",
    );
    let stderr = launch_fails(&file, &[]);
    assert!(stderr.contains("no Rerun viewer listens"), "{stderr}");
    assert!(!dir.join("runs").exists(), "a run directory was made");
}

#[test]
fn an_analyzer_left_behind_makes_the_run_degraded_not_failed() {
    let dir = scratch("launch-degraded");
    // Long enough that the stopped analyzer's buffer fills before the end.
    let file = launch_file(&dir, 3.0, BUILTIN, "mode = \"off\"");
    let launcher = Command::new(durian_bin())
        .arg("launch")
        .arg(&file)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let victim = running_analyzer(&dir, "rheology", 200_000);
    // Past the launch's wait limit (10 s), then resumed: it reads on to the end.
    Command::new("kill")
        .args(["-STOP", &victim])
        .status()
        .unwrap();
    std::thread::sleep(Duration::from_secs(11));
    Command::new("kill")
        .args(["-CONT", &victim])
        .status()
        .unwrap();
    let out = launcher.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(
        stderr.contains("rheology DEGRADED") && stderr.contains("degraded: rheology"),
        "{stderr}"
    );
    let run = run_dir(&dir);
    complete_log(&run.join("frames.mcap"));
    let summary = json(&run.join("rheology.json"));
    assert_eq!(summary["complete"], false);
    let missed = &summary["missed"];
    let count = missed["observables"].as_u64().unwrap() + missed["frames"].as_u64().unwrap();
    assert!(count > 0, "{summary}");
    // The others read everything.
    for name in ["dissipation", "velocity_field"] {
        let s = json(&run.join(format!("{name}.json")));
        assert_eq!(s["complete"], true, "{name}");
        assert!(s.get("missed").is_none(), "{name}");
    }
}

/// The first thing a newcomer tries: the default launch with its strain
/// shortened to 0.3. Its analyzers' windows follow the run (0.1 .. 0.3), so
/// every one of them gives results, and the launch succeeds.
#[test]
fn the_default_launch_shortened_to_strain_0_3_gives_every_result() {
    let dir = scratch("launch-default-short");
    let default = std::fs::read_to_string(repo().join("launch.toml")).unwrap();
    let short = default
        .replace("strain = 1.5", "strain = 0.3")
        .replace("mode = \"auto\"", "mode = \"off\"")
        .replace(
            "output_dir = \"runs\"",
            &format!("output_dir = \"{}\"", dir.join("runs").display()),
        );
    assert_ne!(short, default);
    let file = dir.join("launch.toml");
    std::fs::write(&file, short).unwrap();
    let out = Command::new(durian_bin())
        .arg("launch")
        .arg(&file)
        .output()
        .unwrap();
    assert_success(&out);
    let run = run_dir(&dir);
    let mut analyzers = 0;
    for entry in std::fs::read_dir(&run).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "json") {
            let summary = json(&path);
            assert!(
                summary.get("no_data").is_none(),
                "{}: {summary}",
                path.display()
            );
            assert_eq!(summary["complete"], true, "{}", path.display());
            analyzers += 1;
        }
    }
    assert_eq!(
        analyzers, 7,
        "every analyzer of the default launch wrote its summary"
    );
    let rheology = json(&run.join("rheology.json"));
    let window = rheology["window"].as_array().unwrap();
    let (from, to) = (window[0].as_f64().unwrap(), window[1].as_f64().unwrap());
    assert!(from == 0.1 && (to - 0.3).abs() < 1e-12, "{rheology}");
}

/// A launch whose output folder cannot be written stops before anything
/// starts, and says which key to change.
#[test]
fn a_launch_into_a_folder_that_cannot_be_written_says_which_key_to_change() {
    let dir = scratch("launch-read-only");
    // The launch's output folder, runs/, is a regular file: no folder can
    // be made under it, whoever runs the test.
    std::fs::write(dir.join("runs"), b"").unwrap();
    let file = launch_file(&dir, 0.1, "", "mode = \"off\"");
    let stderr = launch_fails(&file, &[]);
    assert!(
        stderr.contains(
            "cannot make the run directory there; nothing was run: give [run] output_dir"
        ),
        "{stderr}"
    );
}
