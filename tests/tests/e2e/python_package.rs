//! The `durian` Python package (python/): it reads a real log field for
//! field as the Rust reader does, bit for bit, a truncated one too, and its
//! own pytest suite (python/tests: live runs, analyzers, bad input, the
//! README's example) passes against this build.

use durian_schema::mcap_log::{LogMessage, LogReader};
use durian_schema::v1::{Frame, Observables};
use durian_tests::{assert_success, durian_bin, python, python_dir, python_package_dir, scratch};
use serde_json::Value;
use std::path::Path;
use std::process::Command;

/// The frames and observables of `log` as the Rust reader gives them, and
/// whether it was cut off.
fn rust_read(log: &Path) -> (Vec<Frame>, Vec<Observables>, bool) {
    let mut reader = LogReader::open(log).unwrap();
    let (mut frames, mut observables) = (Vec::new(), Vec::new());
    for entry in reader.by_ref() {
        match entry.unwrap().message {
            LogMessage::Frame(f) => frames.push(f),
            LogMessage::Observables(o) => observables.push(o),
            _ => {}
        }
    }
    (frames, observables, reader.truncation().is_some())
}

fn bits(v: &Value) -> u64 {
    v.as_f64()
        .unwrap_or_else(|| panic!("{v} is no number"))
        .to_bits()
}

fn column_bits(v: &Value) -> Vec<u64> {
    v.as_array().unwrap().iter().map(bits).collect()
}

fn same_column(a: &[f64], b: &Value) -> bool {
    a.iter().map(|x| x.to_bits()).collect::<Vec<_>>() == column_bits(b)
}

/// Asserts that Python's reading of `log` equals Rust's, field by field.
fn compare(log: &Path) -> (usize, bool, String) {
    let (frames, observables, truncated) = rust_read(log);
    let out = Command::new(python())
        .arg(python_dir().join("read_with_package.py"))
        .arg(log)
        .output()
        .unwrap();
    assert_success(&out);
    let lines: Vec<Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let (last, items) = lines.split_last().unwrap();
    let py_frames: Vec<&Value> = items
        .iter()
        .filter(|v| v["kind"] == "frame")
        .map(|v| &v["fields"])
        .collect();
    let py_obs: Vec<&Value> = items
        .iter()
        .filter(|v| v["kind"] == "observables")
        .map(|v| &v["fields"])
        .collect();
    assert_eq!(py_frames.len(), frames.len(), "{}", log.display());
    assert_eq!(py_obs.len(), observables.len(), "{}", log.display());
    for (f, p) in frames.iter().zip(&py_frames) {
        assert_eq!(p["run_id"], f.run_id.as_str());
        assert_eq!(p["drag"], f.drag.as_str());
        assert_eq!(p["step"].as_u64().unwrap(), f.step);
        let scalars = [
            ("time", f.time),
            ("strain", f.strain),
            ("tilt", f.tilt),
            ("lx", f.lx),
            ("ly", f.ly),
            ("shear_rate", f.shear_rate),
            ("sigma_xx", f.sigma_xx),
            ("sigma_xy", f.sigma_xy),
            ("sigma_yy", f.sigma_yy),
            ("energy", f.energy),
            ("dissipation", f.dissipation),
        ];
        for (name, value) in scalars {
            assert_eq!(bits(&p[name]), value.to_bits(), "frame {}: {name}", f.step);
        }
        let columns = [
            ("x", &f.x),
            ("y", &f.y),
            ("vx", &f.vx),
            ("vy", &f.vy),
            ("ux", &f.ux),
            ("uy", &f.uy),
            ("radius", &f.radius),
        ];
        for (name, values) in columns {
            assert!(same_column(values, &p[name]), "frame {}: {name}", f.step);
        }
        // Nothing more, nothing less than the message's fields.
        assert_eq!(
            p.as_object().unwrap().len(),
            scalars.len() + columns.len() + 3
        );
    }
    for (o, p) in observables.iter().zip(&py_obs) {
        assert_eq!(p["step"].as_u64().unwrap(), o.step);
        assert_eq!(p["contacts"].as_u64().unwrap(), o.contacts);
        for (name, value) in [
            ("time", o.time),
            ("strain", o.strain),
            ("sigma_xy", o.sigma_xy),
            ("energy", o.energy),
            ("gamma", o.gamma),
            ("max_overlap", o.max_overlap),
        ] {
            assert_eq!(
                bits(&p[name]),
                value.to_bits(),
                "observables {}: {name}",
                o.step
            );
        }
    }
    // Both readers agree on whether the file was cut off.
    assert_eq!(last["truncation"].is_string(), truncated, "{last}");
    (
        frames.len(),
        truncated,
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn the_python_package_reads_every_field_as_the_rust_reader_does() {
    let dir = scratch("python-package-read");
    let run = dir.join("run");
    let out = Command::new(durian_bin())
        .args([
            "sim",
            "--quiet",
            "--n",
            "300",
            "--shear-rate",
            "1e-2",
            "--strain",
            "0.6",
        ])
        .args([
            "--frame-strain",
            "1e-3",
            "--seed",
            "8",
            "--threads",
            "1",
            "--out",
        ])
        .arg(&run)
        .output()
        .unwrap();
    assert_success(&out);
    let log = run.join("frames.mcap");
    let (all, truncated, _) = compare(&log);
    assert_eq!(all, 601);
    assert!(!truncated);

    // Cut in the middle of a chunk, as a killed simulator leaves a log.
    let bytes = std::fs::read(&log).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10]).unwrap();
    let (some, truncated, stderr) = compare(&cut);
    assert!(
        truncated && 0 < some && some < all,
        "{some} of {all} frames"
    );
    assert!(
        stderr.contains("TruncatedLogWarning")
            && stderr.contains("truncated or damaged after byte"),
        "no warning: {stderr}"
    );
}

#[test]
fn the_python_packages_own_tests_pass() {
    let dir = scratch("python-package-pytest");
    let out = Command::new(python())
        .args(["-m", "pytest", "-q", "-p", "no:cacheprovider", "--basetemp"])
        .arg(dir.join("tmp"))
        .arg(python_package_dir().join("tests"))
        .env("DURIAN", durian_bin())
        .current_dir(&dir)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "pytest failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Not vacuous: the suite ran its tests.
    assert!(stdout.contains(" passed"), "{stdout}");
    assert!(!stdout.contains("skipped"), "{stdout}");
}
