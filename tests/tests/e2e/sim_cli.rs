//! `durian sim` as a user runs it: defaults, Ctrl-C, kill -9 and resume.

use durian_schema::mcap_log::{LogMessage, LogReader};
use durian_schema::v1::RunInfo;
use durian_tests::{assert_success, durian_bin, scratch};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn inspect(log: &Path) -> serde_json::Value {
    let out = Command::new(durian_bin())
        .args(["inspect", "--json"])
        .arg(log)
        .output()
        .unwrap();
    assert_success(&out);
    serde_json::from_slice(&out.stdout).unwrap()
}

fn messages(log: &Path) -> Vec<LogMessage> {
    LogReader::open(log)
        .unwrap()
        .map(|e| e.unwrap().message)
        .map(|m| match m {
            // Wall-clock start differs between two runs of the same parameters.
            LogMessage::Run(mut r) => {
                r.start_time_unix_ns = 0;
                LogMessage::Run(r)
            }
            m => m,
        })
        .collect()
}

#[test]
fn default_run_completes_and_its_log_inspects() {
    let dir = scratch("sim-default");
    let t = Instant::now();
    let out = Command::new(durian_bin())
        .args(["sim", "--quiet", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert_success(&out);
    assert!(t.elapsed() < Duration::from_secs(60), "{:?}", t.elapsed());
    let v = inspect(&dir.join("frames.mcap"));
    assert_eq!(v["complete"], true);
    assert_eq!(v["end_reason"], "completed");
    let frames = v["channels"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["topic"] == "/durian/frames")
        .unwrap();
    // N = 1240, gdot = 1e-3, strain 1.5, a frame every 1e-3 strain.
    assert_eq!(frames["messages"], 1501);
    let range = v["strain_range"].as_array().unwrap();
    assert!((range[1].as_f64().unwrap() - 1.5).abs() < 1e-9);
}

fn long_run(dir: &Path, run_id: &str) -> Command {
    let mut cmd = Command::new(durian_bin());
    cmd.args([
        "sim",
        "--quiet",
        "--n",
        "2000",
        "--strain",
        "3",
        "--checkpoint-strain",
        "0.1",
        "--threads",
        "1",
        "--run-id",
        run_id,
        "--out",
    ])
    .arg(dir);
    cmd
}

#[test]
fn sigint_stops_cleanly_with_a_complete_log() {
    let dir = scratch("sim-sigint");
    let mut child = long_run(&dir, "sigint")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let log = dir.join("frames.mcap");
    let deadline = Instant::now() + Duration::from_secs(30);
    while !log.exists() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(700));
    Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    let status = child.wait().unwrap();
    assert!(!status.success(), "an interrupted run exits non-zero");
    let v = inspect(&log);
    assert_eq!(v["complete"], true, "{v}");
    assert_eq!(v["end_reason"], "interrupted");
}

/// The run's `RunInfo` record.
fn run_info(log: &Path) -> RunInfo {
    messages(log)
        .into_iter()
        .find_map(|m| match m {
            LogMessage::Run(r) => Some(r),
            _ => None,
        })
        .expect("a RunInfo record")
}

/// Where two log messages differ (kind, step, first differing field).
fn describe(a: &LogMessage, b: &LogMessage) -> String {
    match (a, b) {
        (LogMessage::Observables(a), LogMessage::Observables(b)) => {
            format!("observables at step {}: {a:?} vs {b:?}", a.step)
        }
        (LogMessage::Frame(a), LogMessage::Frame(b)) => {
            let first = |u: &[f64], v: &[f64]| u.iter().zip(v).position(|(p, q)| p != q);
            format!(
                "frame at step {} (vs {}): first differing x {:?}, vx {:?}, ux {:?}",
                a.step,
                b.step,
                first(&a.x, &b.x),
                first(&a.vx, &b.vx),
                first(&a.ux, &b.ux)
            )
        }
        _ => "different kinds of message".into(),
    }
}

#[test]
fn resume_after_kill_equals_an_uninterrupted_run() {
    let killed = scratch("sim-killed");
    let whole = scratch("sim-whole");
    let mut child = long_run(&killed, "resume").spawn().unwrap();
    // Kill -9 once two checkpoints have been written (strain 0.2).
    let ck = killed.join("checkpoint.bin");
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut seen = None;
    loop {
        assert!(Instant::now() < deadline, "no checkpoint appeared");
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before it could be killed"
        );
        if let Ok(m) = std::fs::metadata(&ck) {
            let t = m.modified().unwrap();
            match seen {
                None => seen = Some(t),
                Some(first) if t != first => break,
                _ => {}
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(150));
    Command::new("kill")
        .args(["-9", &child.id().to_string()])
        .status()
        .unwrap();
    child.wait().unwrap();
    assert_eq!(inspect(&killed.join("frames.mcap"))["complete"], false);

    let out = Command::new(durian_bin())
        .args(["sim", "--quiet", "--resume"])
        .arg(&killed)
        .output()
        .unwrap();
    assert_success(&out);
    let out = long_run(&whole, "resume").output().unwrap();
    assert_success(&out);

    let a = messages(&killed.join("frames.mcap"));
    let b = messages(&whole.join("frames.mcap"));
    assert_eq!(a.len(), b.len());
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        assert!(
            x == y,
            "message {i} differs after resume: {}",
            describe(x, y)
        );
    }
    assert_eq!(
        inspect(&killed.join("frames.mcap"))["end_reason"],
        "completed"
    );
}

#[test]
fn an_unstable_run_stops_with_a_clear_message_and_a_valid_log() {
    let dir = scratch("sim-unstable");
    // Massless pair drag at a fixed time step just inside the packing's
    // bound but with a strain of 0.01 per step: a particle soon jumps
    // beyond the skin.
    let out = Command::new(durian_bin())
        .args([
            "sim",
            "--quiet",
            "--drag",
            "pair",
            "--integrator",
            "euler",
            "--n",
            "400",
            "--dt",
            "1",
            "--shear-rate",
            "1e-2",
            "--strain",
            "0.5",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("the run failed")
            && err.contains("Verlet skin")
            && err.contains("A smaller --dt"),
        "{err}"
    );
    let v = inspect(&dir.join("frames.mcap"));
    assert_eq!(v["complete"], true);
    assert_eq!(v["end_reason"], "failed");

    // Mean drag refuses a time step above the packing's stability bound up front.
    let out = Command::new(durian_bin())
        .args(["sim", "--quiet", "--n", "400", "--dt", "0.5", "--out"])
        .arg(dir.join("refused"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("sim.dt = 0.5") && err.contains("stable bound"),
        "{err}"
    );
    // So does pair drag at a fixed step, massless and with mass, with its
    // own bound (about 1 here, some 5 times mean drag's).
    for (mass, fixed) in [("0", &["--integrator", "euler"][..]), ("0.05", &[][..])] {
        let out = Command::new(durian_bin())
            .args([
                "sim", "--quiet", "--n", "400", "--drag", "pair", "--dt", "5",
            ])
            .args(fixed)
            .args(["--mass", mass, "--out"])
            .arg(dir.join(format!("refused-pair-{mass}")))
            .output()
            .unwrap();
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("sim.dt = 5") && err.contains("stable bound") && err.contains("pair drag"),
            "{err}"
        );
    }
}

#[test]
fn a_run_continues_from_the_last_frame_of_another() {
    let first = scratch("sim-first");
    let second = scratch("sim-second");
    let run = |args: &[&str], dir: &Path| {
        let out = Command::new(durian_bin())
            .args(["sim", "--quiet", "--n", "500", "--strain", "0.05"])
            .args(args)
            .arg("--out")
            .arg(dir)
            .output()
            .unwrap();
        assert_success(&out);
    };
    run(&[], &first);
    let packing = first.join("frames.mcap");
    run(&["--packing", packing.to_str().unwrap()], &second);
    let a = messages(&packing);
    let b = messages(&second.join("frames.mcap"));
    let last = a.iter().rev().find_map(|m| match m {
        LogMessage::Frame(f) => Some(f.clone()),
        _ => None,
    });
    let (first_b, info_b) = (
        b.iter().find_map(|m| match m {
            LogMessage::Frame(f) => Some(f.clone()),
            _ => None,
        }),
        b.iter().find_map(|m| match m {
            LogMessage::Run(r) => Some(r.clone()),
            _ => None,
        }),
    );
    let (last, first_b, info_b) = (last.unwrap(), first_b.unwrap(), info_b.unwrap());
    assert!(
        (info_b.initial_strain - 0.05).abs() < 1e-12,
        "{}",
        info_b.initial_strain
    );
    assert!(info_b.packing.contains("frames.mcap"));
    assert!((first_b.strain - last.strain).abs() < 1e-12);
    assert_eq!(first_b.radius, last.radius);
    for i in 0..last.x.len() {
        assert!((first_b.x[i] - last.x[i]).abs() < 1e-9 && (first_b.y[i] - last.y[i]).abs() < 1e-9);
    }
    // The continuation shears on: its strain runs from 0.05 to 0.10.
    let end = b.iter().find_map(|m| match m {
        LogMessage::End(e) => Some(e.strain),
        _ => None,
    });
    assert!((end.unwrap() - 0.10).abs() < 1e-9);
}

#[test]
fn a_continued_runs_replay_counts_towards_its_own_target_strain() {
    // A run from strain 0.05 to 0.10: its log says initial 0.05, target 0.10.
    let first = scratch("replay-target-first");
    let second = scratch("replay-target-second");
    for (dir, packing) in [(&first, None), (&second, Some(first.join("frames.mcap")))] {
        let mut c = Command::new(durian_bin());
        c.args(["sim", "--quiet", "--n", "300", "--strain", "0.05", "--out"])
            .arg(dir);
        if let Some(p) = packing {
            c.arg("--packing").arg(p);
        }
        assert_success(&c.output().unwrap());
    }
    let log = second.join("frames.mcap");
    let info = run_info(&log);
    assert!(
        (info.initial_strain - 0.05).abs() < 1e-12 && (info.target_strain - 0.10).abs() < 1e-12
    );
    // Paced to about 3 s, so that the progress is printed along the way.
    let rate = (info.target_strain - info.initial_strain) / info.shear_rate / 3.0;
    let out = Command::new(durian_bin())
        .args(["bus", "play"])
        .arg(&log)
        .args(["--run-id", &format!("replay-target-{}", std::process::id())])
        .args(["--rate", &rate.to_string()])
        .output()
        .unwrap();
    assert_success(&out);
    let err = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = err
        .split(['\r', '\n'])
        .filter(|l| l.contains("replaying"))
        .collect();
    assert!(!lines.is_empty(), "no progress printed: {err}");
    for l in &lines {
        assert!(
            l.contains(" / 0.1000 "),
            "not the run's own target 0.1: {l}"
        );
        let reached: f64 = l
            .trim_start()
            .strip_prefix("strain ")
            .and_then(|r| r.split_whitespace().next())
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("{l}"));
        assert!((0.05..=0.1 + 1e-9).contains(&reached), "{l}");
        // The whole replay takes 3 s: a fraction of the wrong span would
        // promise more.
        let eta: f64 = l
            .split("ETA ")
            .nth(1)
            .and_then(|e| e.split_whitespace().next())
            .and_then(|v| v.parse().ok())
            .unwrap_or(0.0);
        assert!(eta <= 4.0, "{l}");
    }
}

#[test]
fn a_run_without_a_log_writes_nothing_and_says_so() {
    let dir = scratch("sim-no-log");
    let out_dir = dir.join("run");
    let out = Command::new(durian_bin())
        .args(["sim", "--no-log", "--n", "100", "--strain", "0.01", "--out"])
        .arg(&out_dir)
        .output()
        .unwrap();
    assert_success(&out);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("no log") && !stderr.contains("frames.mcap"),
        "{stderr}"
    );
    assert!(!out_dir.exists(), "--no-log made {}", out_dir.display());
}

/// Every log names the binary that wrote it: `durian`'s own revision (its
/// build script reads it; the libraries are handed it at start), the same
/// string `durian --version` prints.
#[test]
fn a_log_names_the_revision_of_the_binary_that_wrote_it() {
    let dir = scratch("sim-version");
    let out = Command::new(durian_bin())
        .args(["sim", "--quiet", "--n", "300", "--steps", "20", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert_success(&out);
    let recorded = run_info(&dir.join("frames.mcap")).software_version;
    let version = env!("CARGO_PKG_VERSION");
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let rev = Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .current_dir(&repo)
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_owned());
    match rev {
        // cargo rebuilds the binary when HEAD moves, so it is this commit's.
        Some(rev) => assert_eq!(recorded, format!("{version}+{rev}")),
        None => assert_eq!(recorded, version),
    }
    let printed = Command::new(durian_bin())
        .arg("--version")
        .output()
        .unwrap();
    assert_success(&printed);
    assert_eq!(
        String::from_utf8_lossy(&printed.stdout).trim(),
        format!("durian {recorded}")
    );
}

/// A disk that fills mid-run (here a file size limit, which fails writes as
/// a full disk does): the OS's own words, what is kept, and the command that
/// continues the run, which then completes it.
#[test]
fn a_full_disk_names_the_os_error_and_the_resume_that_completes_the_run() {
    let dir = scratch("sim-full-disk");
    let run = dir.join("run");
    // 3000 blocks of 1 KiB: past the first checkpoint (strain 0.1), short of
    // the whole run. SIGXFSZ ignored, the write fails with EFBIG instead.
    let script = format!(
        "trap '' XFSZ; ulimit -f 3000; exec {} sim --quiet --n 300 --shear-rate 1e-2 --strain 0.5 --seed 4 --out {}",
        durian_bin().display(),
        run.display()
    );
    let out = Command::new("bash").args(["-c", &script]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("File too large (os error 27)"), "{err}");
    assert!(
        err.contains(&format!("`durian sim --resume {}`", run.display())),
        "{err}"
    );
    // The resume the message names completes the run.
    let out = Command::new(durian_bin())
        .args(["sim", "--quiet", "--resume"])
        .arg(&run)
        .output()
        .unwrap();
    assert_success(&out);
    let summary = inspect(&run.join("frames.mcap"));
    assert_eq!(summary["complete"], true, "{summary}");
    assert_eq!(summary["end_reason"], "completed", "{summary}");
}

/// An output folder that cannot be written is refused before the packing is
/// relaxed (a minute at N = 19840): a read-only tmpfs where this machine
/// lets the test mount one, else a folder under a regular file.
#[test]
fn an_output_folder_that_cannot_be_written_is_refused_before_the_packing() {
    let dir = scratch("sim-read-only");
    let ro = dir.join("read-only");
    std::fs::create_dir_all(&ro).unwrap();
    let mounted = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "ro,size=1m", "durian-test"])
        .arg(&ro)
        .output()
        .is_ok_and(|o| o.status.success());
    let out_dir = if mounted {
        ro.join("run")
    } else {
        eprintln!("no read-only tmpfs here (mount refused): a folder under a file instead");
        std::fs::write(dir.join("a-file"), b"").unwrap();
        dir.join("a-file/run")
    };
    let start = Instant::now();
    let out = Command::new(durian_bin())
        .args(["sim", "--n", "19840", "--out"])
        .arg(&out_dir)
        .output()
        .unwrap();
    let took = start.elapsed();
    if mounted {
        let _ = Command::new("umount").arg(&ro).status();
    }
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains(&format!(
            "{}: cannot write the run there (",
            out_dir.display()
        )) && err.contains("nothing was run"),
        "{err}"
    );
    assert!(
        !err.contains("relaxing"),
        "refused after the packing began: {err}"
    );
    assert!(took < Duration::from_secs(10), "took {took:?}");
}

/// A second live run under a run id already on the bus: the id, the process
/// that holds it, and `--run-id`.
#[test]
fn a_second_live_run_under_a_live_run_id_names_the_holder_and_run_id() {
    let dir = scratch("sim-same-run-id");
    let run_id = format!("dup-{}", std::process::id());
    let mut first = long_run(&dir.join("first"), &run_id)
        .arg("--publish")
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Its services exist once `bus ls` lists the run.
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let ls = Command::new(durian_bin())
            .args(["bus", "ls"])
            .output()
            .unwrap();
        if String::from_utf8_lossy(&ls.stdout).contains(&run_id) {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "the first run never appeared on the bus"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    let out = long_run(&dir.join("second"), &run_id)
        .arg("--publish")
        .output()
        .unwrap();
    let _ = Command::new("kill")
        .args(["-INT", &first.id().to_string()])
        .status();
    let _ = first.wait();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains(&format!(
            "run id {run_id:?} is already live on the bus (published by process {})",
            first.id()
        )) && err.contains("--run-id ID"),
        "{err}"
    );
}

/// The other mistakes of `sim`, `launch` and `analyze` that a user makes
/// first: each message says what is wrong and what to give instead.
#[test]
fn mistakes_of_sim_launch_and_analyze_say_what_to_do() {
    let dir = scratch("sim-mistakes");
    let status = |args: &[&str], code: i32| {
        let out = Command::new(durian_bin())
            .args(args)
            .current_dir(&*dir)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(code), "{args:?}");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let durian = |args: &[&str]| status(args, 1);
    // A flag that needs another: clap's usage error (status 2) names it.
    let err = status(&["launch", "--resume"], 2);
    assert!(err.contains("--run-dir <RUN_DIR>"), "{err}");
    let err = durian(&["analyze", "rheology", "--live", "some-run"]);
    assert!(
        err.contains("--live needs --out DIR: a live run has no log folder"),
        "{err}"
    );
    // A folder whose checkpoint is another run's.
    for seed in ["1", "2"] {
        let out = Command::new(durian_bin())
            .args([
                "sim",
                "--quiet",
                "--n",
                "300",
                "--shear-rate",
                "1e-2",
                "--strain",
                "0.15",
            ])
            .args(["--seed", seed, "--out", seed])
            .current_dir(&*dir)
            .output()
            .unwrap();
        assert_success(&out);
    }
    std::fs::copy(dir.join("2/checkpoint.bin"), dir.join("1/checkpoint.bin")).unwrap();
    let err = durian(&["sim", "--resume", "1"]);
    assert!(
        err.contains(
            "the folder mixes two runs, and a run resumes from its own log and checkpoint"
        ),
        "{err}"
    );
}
