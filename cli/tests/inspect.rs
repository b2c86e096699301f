//! `durian inspect` on complete, truncated and foreign files.

use durian_schema::mcap_log::{LogWriter, WriterOptions};
use durian_schema::testing::SyntheticRun;
use std::path::{Path, PathBuf};
use std::process::Command;

fn dir() -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("inspect-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn durian(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_durian"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn write_run(path: &Path, frames: usize) {
    let mut run = SyntheticRun::new("inspect-run", 300, 1e-3, 3);
    let mut w = LogWriter::create(
        path,
        WriterOptions {
            chunk_size: 64 << 10,
            ..Default::default()
        },
    )
    .unwrap();
    for m in run.messages(frames) {
        w.send(m).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn complete_log() {
    let path = dir().join("complete.mcap");
    write_run(&path, 40);
    let (ok, out, err) = durian(&["inspect", path.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(out.contains("status    complete"), "{out}");
    assert!(
        out.contains("inspect-run") && out.contains("N=300"),
        "{out}"
    );
    assert!(out.contains("completed at strain"), "{out}");
    let frames_line = out.lines().find(|l| l.contains("/durian/frames")).unwrap();
    assert!(frames_line.contains(" 40 messages"), "{frames_line}");

    let (ok, json, _) = durian(&["inspect", "--json", path.to_str().unwrap()]);
    assert!(ok);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["complete"], true);
    assert_eq!(v["run_id"], "inspect-run");
    let range = v["strain_range"].as_array().unwrap();
    assert_eq!(range[0].as_f64().unwrap(), 0.0);
    // 40 frames, one frame interval (1e-3 strain) apart.
    assert!(
        (range[1].as_f64().unwrap() - 39e-3).abs() < 1e-9,
        "{range:?}"
    );
}

#[test]
fn truncated_log() {
    let full = dir().join("full.mcap");
    write_run(&full, 60);
    let bytes = std::fs::read(&full).unwrap();
    let path = dir().join("truncated.mcap");
    std::fs::write(&path, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let (ok, out, err) = durian(&["inspect", path.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(
        out.contains("TRUNCATED") && out.contains("truncated.mcap"),
        "{out}"
    );
    assert!(out.contains("end       none recorded"), "{out}");
    let frames: u64 = out
        .lines()
        .find(|l| l.contains("/durian/frames"))
        .and_then(|l| l.split_whitespace().nth(1))
        .unwrap()
        .parse()
        .unwrap();
    assert!(frames > 0 && frames < 60, "{frames} frames survive the cut");
}

#[test]
fn not_a_log() {
    let path = dir().join("notes.mcap");
    std::fs::write(&path, "these are my notes, not a log\n").unwrap();
    let (ok, _, err) = durian(&["inspect", path.to_str().unwrap()]);
    assert!(!ok);
    assert!(
        err.contains("notes.mcap") && err.contains("not an MCAP"),
        "{err}"
    );
    let (ok, _, err) = durian(&["inspect", "/nonexistent/x.mcap"]);
    assert!(!ok);
    assert!(err.contains("/nonexistent/x.mcap"), "{err}");
}
