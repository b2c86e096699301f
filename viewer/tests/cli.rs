//! The viewer binary's handling of bad input (and, being an integration
//! test, it makes `cargo test` build `durian-viewer` for the e2e tests).

use std::process::Command;

fn viewer(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_durian-viewer"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn bad_arguments_are_refused_with_the_reason() {
    let (ok, err) = viewer(&["--live", "x", "--mode", "fancy"]);
    assert!(
        // The mode is schema's ViewerMode: clap lists its values.
        !ok && err.contains("fancy") && err.contains("auto, connect, serve, save"),
        "{err}"
    );
    let (ok, err) = viewer(&["--live", "x", "--mode", "save"]);
    assert!(!ok && err.contains("--rrd"), "{err}");
    let (ok, err) = viewer(&[
        "--live",
        "x",
        "--color-by",
        "mood",
        "--mode",
        "save",
        "--rrd",
        "/tmp/x.rrd",
    ]);
    assert!(!ok && err.contains("mood"), "{err}");
}

#[test]
fn a_run_that_never_appears_is_named_in_the_error() {
    let dir = std::env::temp_dir().join(format!("durian-viewer-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let rrd = dir.join("v.rrd");
    let run = format!("no-such-run-{}", std::process::id());
    let (ok, err) = viewer(&[
        "--live",
        &run,
        "--mode",
        "save",
        "--rrd",
        rrd.to_str().unwrap(),
        "--wait",
        "0.3",
    ]);
    assert!(!ok && err.contains(&run), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
