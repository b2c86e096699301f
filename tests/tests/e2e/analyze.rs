//! Analyzers as processes: from a log and live beside the simulator.

use durian_schema::mcap_log::{LogMessage, LogReader};
use durian_tests::{durian_bin, scratch};
use std::path::Path;
use std::process::{Command, Stdio};

fn ok(out: std::process::Output) -> String {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn results(path: &Path) -> Vec<LogMessage> {
    LogReader::open(path)
        .unwrap()
        .map(|e| e.unwrap().message)
        .collect()
}

#[test]
fn the_sum_rule_holds_within_the_reported_error_on_a_real_run() {
    let dir = scratch("analyze-sum-rule");
    ok(Command::new(durian_bin())
        .args([
            "sim",
            "--quiet",
            "--n",
            "600",
            "--shear-rate",
            "1e-2",
            "--strain",
            "1.5",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap());
    for name in ["dissipation", "rheology"] {
        ok(Command::new(durian_bin())
            .args(["analyze", name, "--log"])
            .arg(dir.join("frames.mcap"))
            .output()
            .unwrap());
    }
    let d = json(&dir.join("dissipation.json"));
    let rel = d["sum_rule_relative_difference"].as_f64().unwrap();
    let err = d["sum_rule_error"].as_f64().unwrap();
    assert!(err > 0.0 && err < 0.05, "{err}");
    assert!(rel.abs() <= 2.0 * err, "sum rule off by {rel} +- {err}");
    // The two analyzers agree on the stress: L^2 <sigma_xy> is the virial mean.
    let r = json(&dir.join("rheology.json"));
    let sigma = r["sigma_xy"]["mean"].as_f64().unwrap();
    let area = 600.0 * std::f64::consts::PI * (0.25 + 0.49) / 2.0 / 0.9;
    let virial = d["virial"]["mean"].as_f64().unwrap();
    assert!((sigma * area / virial - 1.0).abs() < 1e-9);
    // Periodic results went into the analyzer's own MCAP, with a final set.
    let msgs = results(&dir.join("dissipation.mcap"));
    let finals = msgs
        .iter()
        .filter(|m| matches!(m, LogMessage::Result(r) if r.r#final))
        .count();
    let periodic = msgs
        .iter()
        .filter(|m| matches!(m, LogMessage::Result(r) if !r.r#final))
        .count();
    assert!(
        finals == 3 && periodic > 3,
        "{finals} final, {periodic} periodic"
    );
}

#[test]
fn live_and_replayed_analyses_are_bit_identical() {
    let dir = scratch("analyze-live");
    let run = format!("test-analyze-{}", std::process::id());
    let sim = Command::new(durian_bin())
        .args([
            "sim",
            "--quiet",
            "--publish",
            "--wait-subscribers",
            "7",
            "--wait-limit",
            "30",
            "--n",
            "600",
            "--strain",
            "0.3",
        ])
        .args(["--run-id", &run, "--out"])
        .arg(dir.join("sim"))
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let names = [
        "rheology",
        "dissipation",
        "velocity",
        "diffusion",
        "vacf",
        "velocity_field",
        "displacement_field",
    ];
    let live: Vec<_> = names
        .iter()
        .map(|name| {
            Command::new(durian_bin())
                .args([
                    "analyze", name, "--live", &run, "--param", "from=0.1", "--param", "to=0.3",
                    "--out",
                ])
                .arg(dir.join("live"))
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    ok(sim.wait_with_output().unwrap());
    for child in live {
        ok(child.wait_with_output().unwrap());
    }
    for name in [
        "rheology",
        "dissipation",
        "velocity_field",
        "displacement_field",
    ] {
        ok(Command::new(durian_bin())
            .args([
                "analyze", name, "--param", "from=0.1", "--param", "to=0.3", "--log",
            ])
            .arg(dir.join("sim/frames.mcap"))
            .arg("--out")
            .arg(dir.join("replay"))
            .output()
            .unwrap());
        let (a, b) = (
            dir.join("live").join(format!("{name}.json")),
            dir.join("replay").join(format!("{name}.json")),
        );
        assert_eq!(
            std::fs::read(&a).unwrap(),
            std::fs::read(&b).unwrap(),
            "{name} summaries differ"
        );
        let (a, b) = (
            results(&dir.join(format!("live/{name}.mcap"))),
            results(&dir.join(format!("replay/{name}.mcap"))),
        );
        // Debug text: exact for floats (shortest round trip) and, unlike
        // ==, equal for the NaNs that mark uncovered spectrum nodes.
        let text = |m: &Vec<LogMessage>| m.iter().map(|m| format!("{m:?}")).collect::<Vec<_>>();
        assert!(
            a.len() > 5 && text(&a) == text(&b),
            "{name} results differ ({} vs {})",
            a.len(),
            b.len()
        );
    }
}

#[test]
fn results_are_published_on_the_bus_for_viewers() {
    let dir = scratch("analyze-bus");
    let run = format!("test-results-{}", std::process::id());
    ok(Command::new(durian_bin())
        .args([
            "sim", "--quiet", "--n", "400", "--strain", "0.05", "--run-id", &run, "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap());
    let reader = durian_schema::bus::ResultsSubscriber::new(&run, "dissipation").unwrap();
    let mut child = Command::new(durian_bin())
        .args(["analyze", "dissipation", "--report-strain", "0.002"])
        .args(["--param", "from=0", "--param", "to=0.05", "--log"])
        .arg(dir.join("frames.mcap"))
        .spawn()
        .unwrap();
    // Samples live in the publisher's memory: read while the analyzer runs.
    let mut got = Vec::new();
    while child.try_wait().unwrap().is_none() {
        got.extend(reader.drain().unwrap());
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    assert!(child.wait().unwrap().success());
    let logged: Vec<_> = results(&dir.join("dissipation.mcap"))
        .into_iter()
        .filter_map(|m| match m {
            LogMessage::Result(r) => Some(r),
            _ => None,
        })
        .collect();
    // What the viewer saw is what was logged, in order.
    assert!(got.len() > 3, "{} results seen", got.len());
    let start = logged
        .iter()
        .position(|r| *r == got[0])
        .expect("a logged result");
    assert!(got[..] == logged[start..start + got.len()]);
    assert!(
        got.iter()
            .all(|r| r.analyzer == "dissipation" && r.path.starts_with("dissipation/"))
    );
}

#[test]
fn displacements_rebuilt_from_positions_match_the_cumulative_ones() {
    // A log without cumulative displacements (as from another simulator)
    // goes through appendix A's minimum image and mid-point rule.
    let dir = scratch("analyze-positions");
    ok(Command::new(durian_bin())
        .args(["sim", "--quiet", "--n", "600", "--strain", "0.12", "--out"])
        .arg(dir.join("sim"))
        .output()
        .unwrap());
    let mut writer =
        durian_schema::mcap_log::LogWriter::create(dir.join("positions.mcap"), Default::default())
            .unwrap();
    for m in results(&dir.join("sim/frames.mcap")) {
        writer
            .send(match m {
                LogMessage::Frame(mut f) => {
                    f.ux.clear();
                    f.uy.clear();
                    LogMessage::Frame(f)
                }
                other => other,
            })
            .unwrap();
    }
    writer.finish().unwrap();
    let analyze = |log: &str, out: &str| {
        ok(Command::new(durian_bin())
            .args(["analyze", "displacement_field", "--no-publish"])
            .args(["--param", "from=0.05", "--param", "windows=[0.001, 0.01]"])
            .arg("--log")
            .arg(dir.join(log))
            .arg("--out")
            .arg(dir.join(out))
            .output()
            .unwrap());
        json(&dir.join(out).join("displacement_field.json"))
    };
    let (exact, rebuilt) = (
        analyze("sim/frames.mcap", "exact"),
        analyze("positions.mcap", "rebuilt"),
    );
    assert_eq!(
        rebuilt["displacements"],
        "rebuilt from positions (mid-point rule)"
    );
    // Origins a window apart by half its frames (the default overlap 0.5),
    // from the frames the shortest window's origins span.
    let window = |w: usize, key: &str| exact["windows"][w][key].as_u64().unwrap();
    let lag = |w| window(w, "lag_frames");
    assert_eq!(window(0, "origin_spacing"), lag(0).div_ceil(2));
    assert_eq!(window(1, "origin_spacing"), lag(1).div_ceil(2));
    assert!(
        lag(1) >= 4,
        "a window of {} frames shows no spacing",
        lag(1)
    );
    let span = (window(0, "origins") - 1) * window(0, "origin_spacing") + lag(0);
    let expected = (span - lag(1)) / window(1, "origin_spacing") + 1;
    assert!(
        window(1, "origins").abs_diff(expected) <= 1,
        "{} origins, expected {expected}",
        window(1, "origins")
    );
    for w in 0..2 {
        let (a, b) = (&exact["windows"][w], &rebuilt["windows"][w]);
        assert_eq!(a["origins"], b["origins"]);
        assert!(a["origins"].as_u64().unwrap() > [50, 10][w]);
        let (xa, xb) = (a["xi"].as_f64().unwrap(), b["xi"].as_f64().unwrap());
        assert!((xa / xb - 1.0).abs() < 1e-3, "xi {xa} vs {xb}");
        for key in ["transverse_exponent_uy_kx", "eps_exponent_kx"] {
            let (ea, eb) = (
                a[key]["exponent"].as_f64().unwrap(),
                b[key]["exponent"].as_f64().unwrap(),
            );
            assert!((ea - eb).abs() < 1e-3, "{key}: {ea} vs {eb}");
        }
    }
}

#[test]
fn the_default_window_follows_a_shortened_run_and_one_beyond_it_is_refused() {
    // As a new user would: the default analyses on a run to 0.3.
    let dir = scratch("analyze-empty-window");
    ok(Command::new(durian_bin())
        .args([
            "sim", "--quiet", "--n", "300", "--drag", "pair", "--strain", "0.3",
        ])
        .args(["--shear-rate", "1e-2", "--out"])
        .arg(&dir)
        .output()
        .unwrap());
    let analyze = |params: &[&str]| {
        let mut c = Command::new(durian_bin());
        c.args(["analyze", "dissipation", "--no-publish", "--log"])
            .arg(dir.join("frames.mcap"));
        for p in params {
            c.args(["--param", p]);
        }
        let out = c.output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr).into_owned();
        (out.status.code(), err)
    };
    // Left out, the window is the run's last two thirds.
    let (code, err) = analyze(&[]);
    assert_eq!(code, Some(0), "{err}");
    let summary = json(&dir.join("dissipation.json"));
    let window = summary["window"].as_array().unwrap();
    let (from, to) = (window[0].as_f64().unwrap(), window[1].as_f64().unwrap());
    assert!(from == 0.1 && (to - 0.3).abs() < 1e-12, "{summary}");
    assert!(summary.get("no_data").is_none(), "{summary}");
    // A start the run never reaches: refused before the log is read, with
    // the key, the run's end and what to do.
    std::fs::remove_file(dir.join("dissipation.json")).unwrap();
    let (code, err) = analyze(&["from=0.5", "to=1.5"]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("from = 0.5: the run ends at strain 0.3")
            && err.contains("leave the window's keys out"),
        "{err}"
    );
    assert!(!dir.join("dissipation.json").exists(), "nothing analysed");
    // A window inside the run that holds too few records: no data (status 4),
    // naming the window and what the run covers.
    let (code, err) = analyze(&["from=0.2999", "to=0.3"]);
    assert_eq!(code, Some(4), "{err}");
    assert!(
        err.contains("0.2999..0.3") && err.contains("0.0000..0.3000"),
        "{err}"
    );
    let summary = json(&dir.join("dissipation.json"));
    assert!(
        summary["no_data"].as_str().unwrap().contains("0.2999..0.3"),
        "{summary}"
    );
}
