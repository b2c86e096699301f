//! `durian sweep`: a mini sweep end to end, resuming after an interruption,
//! the Slurm job-array script run the way a cluster would run a task, and
//! the same sweep submitted to a real Slurm (`.ci/slurm-localhost` starts a
//! one-node cluster; CI sets DURIAN_TEST_SLURM=1 so that a missing one fails).

use durian_tests::leftovers::processes_naming;
use durian_tests::{assert_success, durian_bin, scratch};
use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn sweep_file(dir: &Path, rates: &str) -> PathBuf {
    let path = dir.join("mini.toml");
    std::fs::write(
        &path,
        format!(
            "[sweep]\nname = \"mini\"\noutput_dir = \"{}\"\nrates = {rates}\nsizes = [300]\njobs = 1\n\n[sim]\nstrain = 0.2\n\n[[analyzer]]\nname = \"rheology\"\nfrom = 0.05\n\n[[analyzer]]\nname = \"dissipation\"\nfrom = 0.05\n",
            dir.join("runs").display()
        ),
    )
    .unwrap();
    path
}

/// `durian ARGS` run in `dir`.
fn durian(dir: &Path, args: &[&dyn AsRef<OsStr>]) -> Output {
    Command::new(durian_bin())
        .args(args.iter().map(|a| a.as_ref()))
        .current_dir(dir)
        .output()
        .unwrap()
}

fn done(dir: &Path, run: &str) -> PathBuf {
    dir.join("runs/mini").join(run).join("done")
}

#[test]
fn an_interrupted_sweep_finishes_only_the_rest() {
    let dir = scratch("sweep-resume");
    let file = sweep_file(&dir, "[1e-2, 5e-3, 4e-3]");
    let runs = [
        "mean-n300-g1e-2-s1",
        "mean-n300-g5e-3-s1",
        "mean-n300-g4e-3-s1",
    ];
    let sweep = Command::new(durian_bin())
        .arg("sweep")
        .arg(&file)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t = Instant::now();
    while !done(&dir, runs[0]).exists() {
        assert!(
            t.elapsed() < Duration::from_secs(120),
            "the first run never finished"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // Until the next run has begun its log, so that one is cut short.
    let next = dir.join("runs/mini").join(runs[1]).join("frames.mcap");
    while !next.exists() && t.elapsed() < Duration::from_secs(120) {
        std::thread::sleep(Duration::from_millis(5));
    }
    Command::new("kill")
        .args(["-INT", &sweep.id().to_string()])
        .status()
        .unwrap();
    let out = sweep.wait_with_output().unwrap();
    assert!(
        !out.status.success(),
        "an interrupted sweep is not a success"
    );
    let first = std::fs::metadata(done(&dir, runs[0]))
        .unwrap()
        .modified()
        .unwrap();
    let finished_before = runs.iter().filter(|r| done(&dir, r).exists()).count();
    assert!(finished_before < 3, "the sweep was not interrupted");
    // A run cut short (no `done`, its shear short of the target) may end
    // with its analyzers' summaries complete (they read it to its end
    // record), yet the report counts it unfinished. (A run whose shear was
    // done when the signal came may be counted finished: its results are.)
    let cut: Vec<&str> = runs
        .iter()
        .copied()
        .filter(|r| {
            let log = dir.join("runs/mini").join(r).join("frames.mcap");
            !done(&dir, r).exists()
                && log.exists()
                && !durian_schema::mcap_log::inspect(&log).is_ok_and(|i| i.shear_completed())
        })
        .collect();
    let out = durian(
        &dir,
        &[
            &"report",
            &dir.join("runs/mini"),
            &"--out",
            &dir.join("cut"),
        ],
    );
    let said = String::from_utf8_lossy(&out.stderr).into_owned()
        + &std::fs::read_to_string(dir.join("cut/report.md")).unwrap_or_default();
    if out.status.success() {
        // "Left out, unfinished: a, b." (run names have no dots).
        let left_out = said
            .split("Left out, unfinished: ")
            .nth(1)
            .and_then(|rest| rest.split('.').next())
            .unwrap_or_default();
        for r in &cut {
            assert!(left_out.contains(r), "{r}: {said}");
        }
        // ... and a run that finished is not among them (the first always is).
        for r in runs.iter().filter(|r| done(&dir, r).exists()) {
            assert!(!left_out.contains(r), "{r} finished: {said}");
        }
    } else {
        assert!(said.contains("unfinished"), "{said}");
    }

    let out = durian(&dir, &[&"sweep", &file]);
    assert_success(&out);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(&format!("({finished_before} finished before, skipped)")),
        "{stderr}"
    );
    assert!(runs.iter().all(|r| done(&dir, r).exists()));
    // The finished run was left alone, and every run has its results.
    assert_eq!(
        std::fs::metadata(done(&dir, runs[0]))
            .unwrap()
            .modified()
            .unwrap(),
        first
    );
    for r in runs {
        let json = dir.join("runs/mini").join(r).join("rheology.json");
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap();
        assert_eq!(v["complete"], true, "{r}");
    }

    // A run still going (a log, no `done`, no complete summaries) is left
    // out of the report and named.
    let going = dir.join("runs/mini/mean-n300-g2e-3-s1");
    std::fs::create_dir_all(&going).unwrap();
    std::fs::copy(
        dir.join("runs/mini").join(runs[0]).join("frames.mcap"),
        going.join("frames.mcap"),
    )
    .unwrap();

    // The report of the finished sweep: every plot and the table.
    let out = durian(&dir, &[&"report", &dir.join("runs/mini")]);
    assert_success(&out);
    for stem in [
        "flow_curve",
        "xi",
        "d_e",
        "t_eff",
        "collapse_xi",
        "collapse_d_e",
        "p_gamma",
        "c_vy",
        "msd",
        "spectra",
        "p_dvy",
        "p_dvy_scaled",
        "c_prime_vy",
    ] {
        for ext in ["png", "svg"] {
            let f = dir.join("runs/mini").join(format!("{stem}.{ext}"));
            assert!(
                f.metadata().is_ok_and(|m| m.len() > 1000),
                "{} missing or empty",
                f.display()
            );
        }
    }
    let md = std::fs::read_to_string(dir.join("runs/mini/report.md")).unwrap();
    assert!(
        md.contains("| 1e-2 | 1 |")
            && md.contains("| 4e-3 | 1 |")
            && md.contains("Herschel-Bulkley")
            && md.contains("3 runs in 1 family. Left out, unfinished: mean-n300-g2e-3-s1.")
            && md.contains("## What the runs cost")
            && md.contains("3 of 3 runs recorded their wall time"),
        "{md}"
    );

    // Fits over part of the range: every rate stays in the table.
    let part = dir.join("part");
    let out = durian(
        &dir,
        &[
            &"report",
            &dir.join("runs/mini"),
            &"--fit-rates",
            &"4e-3..5e-3",
            &"--out",
            &part,
        ],
    );
    assert_success(&out);
    let md = std::fs::read_to_string(part.join("report.md")).unwrap();
    assert!(
        md.contains("Fits over gdot 4e-3 .. 5e-3") && md.contains("| 1e-2 | 1 |"),
        "{md}"
    );
    let out = durian(
        &dir,
        &[
            &"report",
            &dir.join("runs/mini"),
            &"--fit-rates",
            &"5e-3..4e-3",
            &"--out",
            &part,
        ],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains("need 0 < low <= high"),
        "{stderr}"
    );
}

#[test]
fn the_slurm_script_runs_one_task_per_run() {
    let dir = scratch("sweep-slurm");
    let file = sweep_file(&dir, "[1e-2, 5e-3]");
    // Written, not submitted (whether or not sbatch is here).
    let out = durian(&dir, &[&"sweep", &file, &"--slurm", &"--no-submit"]);
    assert_success(&out);
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("not submitted"),
        "{out:?}"
    );
    let script = dir.join("runs/mini/sweep.slurm");
    let text = std::fs::read_to_string(&script).unwrap();
    assert!(
        text.contains("#SBATCH --array=0-1") && text.contains("--only \"$SLURM_ARRAY_TASK_ID\""),
        "{text}"
    );
    assert_success(
        &Command::new("bash")
            .arg("-n")
            .arg(&script)
            .output()
            .unwrap(),
    );
    // A task as Slurm starts it: the script with its array index.
    let task = Command::new("bash")
        .arg(&script)
        .env("SLURM_ARRAY_TASK_ID", "1")
        .output()
        .unwrap();
    assert_success(&task);
    assert!(done(&dir, "mean-n300-g5e-3-s1").exists());
    assert!(
        !done(&dir, "mean-n300-g1e-2-s1").exists(),
        "task 1 ran only run 1"
    );
}

#[test]
fn a_bad_sweep_file_is_refused_before_anything_runs() {
    let dir = scratch("sweep-bad");
    let file = dir.join("bad.toml");
    // Its output folder is inside the scratch dir, so "nothing created" is checked.
    std::fs::write(
        &file,
        format!(
            "[sweep]\nname = \"x\"\noutput_dir = \"{}\"\nrates = [1e-3]\n\n[sim]\nphi = 1.5\n",
            dir.join("runs").display()
        ),
    )
    .unwrap();
    let out = durian(&dir, &[&"sweep", &file]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains("bad.toml") && stderr.contains("phi"),
        "{stderr}"
    );
    assert!(!dir.join("runs").exists());
}

/// Whether a Slurm controller answers with a usable node.
fn slurm_is_up() -> bool {
    Command::new("sinfo")
        .args(["-h", "-o", "%T"])
        .output()
        .is_ok_and(|o| {
            o.status.success()
                && String::from_utf8_lossy(&o.stdout)
                    .lines()
                    .any(|l| ["idle", "mixed", "allocated"].contains(&l.trim()))
        })
}

#[test]
fn a_sweep_runs_as_a_slurm_job_array_and_resubmits_only_the_rest() {
    if !slurm_is_up() {
        assert!(
            std::env::var_os("DURIAN_TEST_SLURM").is_none(),
            "DURIAN_TEST_SLURM is set but no Slurm node answers (sinfo); start one with .ci/slurm-localhost"
        );
        eprintln!("no Slurm here (sinfo): skipped; .ci/slurm-localhost starts one");
        return;
    }
    let dir = scratch("sweep-sbatch");
    let file = sweep_file(&dir, "[1e-2, 5e-3]");
    let runs = ["mean-n300-g1e-2-s1", "mean-n300-g5e-3-s1"];
    // Run 0 finished before: the array holds only run 1.
    assert_success(&durian(&dir, &[&"sweep", &file, &"--only", &"0"]));
    let first = std::fs::metadata(done(&dir, runs[0]))
        .unwrap()
        .modified()
        .unwrap();
    let out = durian(&dir, &[&"sweep", &file, &"--slurm"]);
    assert_success(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let job = stdout
        .lines()
        .find_map(|l| l.strip_prefix("Submitted batch job "))
        .unwrap_or_else(|| panic!("no job id from sbatch: {stdout}"))
        .trim()
        .to_string();
    let script = std::fs::read_to_string(dir.join("runs/mini/sweep.slurm")).unwrap();
    assert!(script.contains("#SBATCH --array=1\n"), "{script}");

    // Slurm keeps a finished job in `scontrol show job` for a few minutes.
    let t = Instant::now();
    let state = loop {
        let show = Command::new("scontrol")
            .args(["show", "job", &job])
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&show.stdout).to_string();
        let states: Vec<&str> = text
            .split_whitespace()
            .filter_map(|w| w.strip_prefix("JobState="))
            .collect();
        if !states.is_empty()
            && states
                .iter()
                .all(|s| !["PENDING", "RUNNING", "CONFIGURING", "COMPLETING"].contains(s))
        {
            break text;
        }
        assert!(
            t.elapsed() < Duration::from_secs(300),
            "job {job} still not finished: {text}"
        );
        std::thread::sleep(Duration::from_millis(500));
    };
    let task_out = dir.join(format!("runs/mini/slurm-{job}_1.out"));
    assert!(
        state.contains("JobState=COMPLETED") && state.contains("ExitCode=0:0"),
        "{state}\n{}",
        std::fs::read_to_string(&task_out).unwrap_or_default()
    );
    let task_text = std::fs::read_to_string(&task_out).unwrap_or_default();
    assert!(
        task_text.contains("mean-n300-g5e-3-s1 finished"),
        "the task's output file {task_out:?}: {task_text}"
    );
    assert!(
        done(&dir, runs[1]).exists(),
        "the array task finished run 1"
    );
    assert_eq!(
        std::fs::metadata(done(&dir, runs[0]))
            .unwrap()
            .modified()
            .unwrap(),
        first,
        "run 0 was not run again"
    );
    // Nothing left: a second --slurm submits nothing.
    let again = durian(&dir, &[&"sweep", &file, &"--slurm"]);
    assert_success(&again);
    assert!(
        String::from_utf8_lossy(&again.stdout).contains("nothing to submit"),
        "{again:?}"
    );
    // The report reads what came back.
    assert_success(&durian(&dir, &[&"report", &dir.join("runs/mini")]));
    let md = std::fs::read_to_string(dir.join("runs/mini/report.md")).unwrap();
    assert!(
        md.contains("| 1e-2 | 1 |") && md.contains("| 5e-3 | 1 |"),
        "{md}"
    );
}

/// A sweep file of one run long enough to be killed part way, with
/// checkpoints every 0.05 of strain, under `dir`.
fn one_run_sweep(dir: &Path) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join("kill.toml");
    std::fs::write(
        &path,
        format!(
            "[sweep]\nname = \"kill\"\noutput_dir = \"{}\"\nrates = [5e-4]\nsizes = [300]\njobs = 1\n\n\
             [sim]\nstrain = 0.4\nframe_strain = 2e-3\ncheckpoint_strain = 0.05\n\n\
             [[analyzer]]\nname = \"rheology\"\nfrom = 0.05\n\n\
             [[analyzer]]\nname = \"dissipation\"\nfrom = 0.05\n\n\
             [[analyzer]]\nname = \"velocity_field\"\nfrom = 0.05\n",
            dir.join("runs").display()
        ),
    )
    .unwrap();
    path
}

/// Every message of a run's log, encoded, without what names the run or
/// the moment it started (a sweep's run id is new at every launch).
fn log_messages(log: &Path) -> Vec<(u64, Vec<u8>)> {
    log_items(log, true).0
}

/// The messages of [`log_messages`], without the frames unless `frames`,
/// and the number of frames in the log.
fn log_items(log: &Path, frames: bool) -> (Vec<(u64, Vec<u8>)>, usize) {
    use durian_schema::mcap_log::{LogMessage, LogReader};
    use prost::Message;
    let mut reader = LogReader::open(log).unwrap_or_else(|e| panic!("{}: {e}", log.display()));
    let mut frame_count = 0;
    let out = reader
        .by_ref()
        .filter_map(|e| {
            let e = e.unwrap();
            if matches!(e.message, LogMessage::Frame(_)) {
                frame_count += 1;
                if !frames {
                    return None;
                }
            }
            let bytes = match e.message {
                LogMessage::Run(mut r) => {
                    r.run_id.clear();
                    r.start_time_unix_ns = 0;
                    // The resolved parameters name the run too.
                    r.config = r
                        .config
                        .lines()
                        .filter(|l| !l.starts_with("run_id = "))
                        .collect::<Vec<_>>()
                        .join("\n");
                    format!("{r:?}").into_bytes()
                }
                LogMessage::Observables(o) => o.encode_to_vec(),
                LogMessage::Frame(mut f) => {
                    f.run_id.clear();
                    f.encode_to_vec()
                }
                LogMessage::Result(r) => r.encode_to_vec(),
                LogMessage::End(x) => format!("{x:?}").into_bytes(),
            };
            Some((e.log_time, bytes))
        })
        .collect();
    assert!(reader.is_complete(), "{} is not complete", log.display());
    (out, frame_count)
}

/// An analyzer's summary without its run id.
fn summary(run: &Path, analyzer: &str) -> serde_json::Value {
    let path = run.join(format!("{analyzer}.json"));
    let mut v: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
    )
    .unwrap();
    v.as_object_mut().unwrap().remove("run_id");
    v
}

#[test]
fn a_sweep_killed_mid_run_resumes_it_to_the_uninterrupted_runs_log_and_summaries() {
    let dir = scratch("sweep-kill");
    let run = "mean-n300-g5e-4-s1";
    let whole = dir.join("whole");
    let out = durian(&dir, &[&"sweep", &one_run_sweep(&whole)]);
    assert_success(&out);
    let whole_run = whole.join("runs/kill").join(run);
    let whole_log = whole_run.join("frames.mcap");
    let whole_bytes = std::fs::metadata(&whole_log).unwrap().len();

    // The same sweep, every process of it killed with -9 in the middle of
    // the shear, after a checkpoint.
    let killed = dir.join("killed");
    let file = one_run_sweep(&killed);
    let killed_run = killed.join("runs/kill").join(run);
    let log = killed_run.join("frames.mcap");
    kill_sweep_when(&file, &killed, "half the shear", || {
        killed_run.join("checkpoint.bin").exists()
            && std::fs::metadata(&log).is_ok_and(|m| m.len() > whole_bytes / 2)
    });
    assert!(!killed_run.join("done").exists(), "killed after the end");
    assert!(
        !durian_schema::mcap_log::inspect(&log).unwrap().complete,
        "the kill came after the log was closed"
    );

    let out = durian(&dir, &[&"sweep", &file]);
    assert_success(&out);
    let said =
        std::fs::read_to_string(killed.join("runs/kill").join(format!("{run}.log"))).unwrap();
    assert!(said.contains("resuming"), "{said}");
    assert!(killed_run.join("done").exists());
    let (resumed, uninterrupted) = (log_messages(&log), log_messages(&whole_log));
    if resumed != uninterrupted {
        let i = resumed.iter().zip(&uninterrupted).position(|(a, b)| a != b);
        panic!(
            "the resumed run's log differs from the uninterrupted one's: {} vs {} messages, first difference at {i:?}: {:?} vs {:?}",
            resumed.len(),
            uninterrupted.len(),
            i.map(|i| String::from_utf8_lossy(&resumed[i].1)),
            i.map(|i| String::from_utf8_lossy(&uninterrupted[i].1)),
        );
    }
    // Its cost adds both sittings up; the uninterrupted run had one.
    let cost = |run: &Path| {
        let d: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(run.join("digest.json")).unwrap())
                .unwrap();
        d["cost"].clone()
    };
    let (c, w) = (cost(&killed_run), cost(&whole_run));
    assert_eq!(
        (c["sittings"].as_u64(), w["sittings"].as_u64()),
        (Some(2), Some(1)),
        "{c} {w}"
    );
    assert!(c["wall_seconds"].as_f64().unwrap() > 0.0, "{c}");
    // The simulator's work is the same, interrupted or not.
    for key in ["steps", "strain", "integrator", "threads"] {
        assert_eq!(c[key], w[key], "{key}: {c} {w}");
    }
    for analyzer in ["rheology", "dissipation", "velocity_field"] {
        let (a, b) = (
            summary(&killed_run, analyzer),
            summary(&whole_run, analyzer),
        );
        assert_eq!(a["complete"], true, "{analyzer}: {a}");
        assert!(a == b, "{analyzer}: resumed {a}\nuninterrupted {b}");
    }
}

/// `durian sweep FILE`, started.
fn start_sweep(file: &Path) -> std::process::Child {
    Command::new(durian_bin())
        .arg("sweep")
        .arg(file)
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

/// Waits until `until()` holds, with `child` running all the while (two
/// minutes at most); `what` names what is awaited.
fn wait_while_running(child: &mut std::process::Child, what: &str, until: impl Fn() -> bool) {
    let t = Instant::now();
    while !until() {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the sweep ended before {what}"
        );
        assert!(
            t.elapsed() < Duration::from_secs(120),
            "{what}: not within 2 min"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The sweep of `file` started and, once `until()` holds, every process
/// whose command line names `dir` (the sweep, its launch, the simulator
/// and the analyzers) killed with -9 at once.
fn kill_sweep_when(file: &Path, dir: &Path, what: &str, until: impl Fn() -> bool) {
    let mut sweep = start_sweep(file);
    wait_while_running(&mut sweep, what, until);
    Command::new("pkill")
        .args(["-9", "-f"])
        .arg(dir.display().to_string())
        .status()
        .unwrap();
    let _ = sweep.wait();
}

#[test]
fn a_sweep_stopped_while_a_run_resumes_leaves_no_simulator_running() {
    // A sweep stops its runs with a SIGINT to each `durian launch`; a
    // launch resuming a run passes it on to its `durian sim --resume`,
    // which would otherwise shear on unsupervised.
    let dir = scratch("sweep-stop-resume");
    let file = dir.join("stop.toml");
    std::fs::write(
        &file,
        format!(
            "[sweep]\nname = \"stop\"\noutput_dir = \"{}\"\nrates = [1e-4]\nsizes = [600]\njobs = 1\n\n\
             [sim]\nstrain = 2.0\nframe_strain = 2e-3\ncheckpoint_strain = 0.02\n\n\
             [[analyzer]]\nname = \"rheology\"\nfrom = 0.05\n",
            dir.join("runs").display()
        ),
    )
    .unwrap();
    let run = dir.join("runs/stop/mean-n600-g1e-4-s1");
    // First sitting: every process killed with -9 after the first checkpoint.
    kill_sweep_when(&file, &dir, "a checkpoint", || {
        run.join("checkpoint.bin").exists()
    });
    // Second sitting: stopped as a user stops a sweep, once the run resumes.
    let mut second = start_sweep(&file);
    let resuming = run.join(durian_sim::run_dir::RESUMING_LOG);
    wait_while_running(&mut second, "the resumed shear", || resuming.exists());
    std::thread::sleep(Duration::from_millis(500));
    let sim = format!("sim --resume {}", run.display());
    let resumed = || processes_naming(&[&sim]);
    assert!(!resumed().is_empty(), "no simulator resuming the run");
    Command::new("kill")
        .args(["-INT", &second.id().to_string()])
        .status()
        .unwrap();
    let stopped = Instant::now();
    let _ = second.wait();
    // The simulator has stopped with the sweep (a moment for its exit; left
    // alone it would shear on for about 15 s more).
    while !resumed().is_empty() {
        assert!(
            stopped.elapsed() < Duration::from_secs(3),
            "a simulator shears on after the sweep stopped: {:?}",
            resumed()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(
        !run.join("done").exists(),
        "the run finished before the stop"
    );
    // Third sitting: the run goes on from its checkpoint to the end.
    let out = Command::new(durian_bin())
        .arg("sweep")
        .arg(&file)
        .output()
        .unwrap();
    assert_success(&out);
    assert!(run.join("done").exists());
    assert!(
        durian_schema::mcap_log::inspect(run.join("frames.mcap"))
            .unwrap()
            .shear_completed()
    );
}

#[test]
fn an_only_run_stopped_by_a_sigint_to_it_alone_resumes_and_counts_both_sittings() {
    // A Slurm task, or a user's `kill -INT`, reaches the `durian sweep
    // --only K` process and not its process group.
    let dir = scratch("sweep-only-stop");
    let file = one_run_sweep(&dir);
    let run = dir.join("runs/kill/mean-n300-g5e-4-s1");
    let mut first = Command::new(durian_bin())
        .args(["sweep", "--only", "0"])
        .arg(&file)
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_while_running(&mut first, "a checkpoint", || {
        run.join("checkpoint.bin").exists()
    });
    Command::new("kill")
        .args(["-INT", &first.id().to_string()])
        .status()
        .unwrap();
    let stopped = Instant::now();
    let status = first.wait().unwrap();
    assert!(
        !status.success(),
        "an interrupted --only run exited {status}"
    );
    // The run's `durian launch` (and through it the rest of its pipeline).
    let launch = format!("--run-dir {}", run.display());
    while !processes_naming(&[&launch]).is_empty() {
        assert!(
            stopped.elapsed() < Duration::from_secs(5),
            "the run goes on after its --only process stopped: {:?}",
            processes_naming(&[&launch])
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(
        !run.join("done").exists(),
        "the run finished before the stop"
    );
    // The pool's record: a line `START SECONDS` per sitting.
    let record = std::fs::read_to_string(run.join("sittings.txt")).unwrap_or_default();
    let first_seconds: Vec<f64> = record
        .lines()
        .filter_map(|l| l.split_once(' ')?.1.trim().parse().ok())
        .collect();
    assert_eq!(
        first_seconds.len(),
        1,
        "the stopped sitting is recorded: {record:?}"
    );

    let out = durian(&dir, &[&"sweep", &"--only", &"0", &file]);
    assert_success(&out);
    assert!(run.join("done").exists());
    let digest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("digest.json")).unwrap()).unwrap();
    let cost = &digest["cost"];
    assert_eq!(cost["sittings"].as_u64(), Some(2), "{cost}");
    assert!(
        cost["wall_seconds"].as_f64().unwrap() > first_seconds[0],
        "the wall time adds the second sitting to the first's {} s: {cost}",
        first_seconds[0]
    );
}

#[test]
fn a_sweep_without_frames_keeps_the_rest_of_each_log_and_still_reports() {
    let dir = scratch("sweep-thin");
    let sweep = |name: &str, keep: bool| {
        let file = dir.join(format!("{name}.toml"));
        std::fs::write(
            &file,
            format!(
                "[sweep]\nname = \"{name}\"\noutput_dir = \"{}\"\nrates = [1e-2]\nsizes = [300]\njobs = 1\nkeep_frames = {keep}\n\n\
                 [sim]\nstrain = 0.2\n\n[[analyzer]]\nname = \"rheology\"\nfrom = 0.05\n\n[[analyzer]]\nname = \"dissipation\"\nfrom = 0.05\n",
                dir.join("runs").display()
            ),
        )
        .unwrap();
        let out = durian(&dir, &[&"sweep", &file]);
        assert_success(&out);
        (
            dir.join("runs").join(name).join("mean-n300-g1e-2-s1"),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let (thin, said) = sweep("thin", false);
    assert!(said.contains("dropped its 201 frames"), "{said}");
    let (whole, said) = sweep("whole", true);
    assert!(!said.contains("dropped"), "{said}");
    // The thinned log is the whole one less its frames.
    let (kept, none) = log_items(&thin.join("frames.mcap"), true);
    let (rest, frames) = log_items(&whole.join("frames.mcap"), false);
    assert_eq!((none, frames), (0, 201));
    assert!(
        kept.len() > 100 && kept == rest,
        "{} vs {} messages",
        kept.len(),
        rest.len()
    );
    for analyzer in ["rheology", "dissipation"] {
        assert!(
            summary(&thin, analyzer) == summary(&whole, analyzer),
            "{analyzer}"
        );
    }
    let out = durian(&dir, &[&"report", &dir.join("runs/thin")]);
    assert_success(&out);
    let md = std::fs::read_to_string(dir.join("runs/thin/report.md")).unwrap();
    assert!(md.contains("| 1e-2 | 1 |"), "{md}");
}

#[test]
fn a_study_reduced_to_its_digests_reports_the_same_and_is_not_run_again() {
    let dir = scratch("sweep-digest");
    let file = dir.join("digest.toml");
    std::fs::write(
        &file,
        format!(
            "[sweep]\nname = \"d\"\noutput_dir = \"{}\"\nrates = [1e-2, 5e-3, 2e-3]\nsizes = [300]\njobs = 1\nkeep_frames = false\n\n\
             [sim]\nstrain = 0.2\n\n[[analyzer]]\nname = \"rheology\"\nfrom = 0.05\n\n[[analyzer]]\nname = \"dissipation\"\nfrom = 0.05\n\n\
             [[analyzer]]\nname = \"velocity\"\nfrom = 0.05\n\n[[analyzer]]\nname = \"vacf\"\nfrom = 0.05\n",
            dir.join("runs").display()
        ),
    )
    .unwrap();
    assert_success(&durian(&dir, &[&"sweep", &file]));
    let runs = dir.join("runs/d");
    let report = |out: &str| {
        let out = dir.join(out);
        assert_success(&durian(&dir, &[&"report", &runs, &"--out", &out]));
        (
            std::fs::read_to_string(out.join("report.md")).unwrap(),
            std::fs::read_to_string(out.join("report.json")).unwrap(),
            std::fs::read(out.join("p_dvy_scaled.svg")).unwrap(),
        )
    };
    let whole = report("whole");
    assert!(whole.0.contains("| 5e-3 | 1 |"), "{}", whole.0);
    // What a sitting commits: each run's digest and done marker, nothing else.
    let mut kept = 0;
    for entry in std::fs::read_dir(&runs).unwrap() {
        let path = entry.unwrap().path();
        if !path.is_dir() {
            std::fs::remove_file(&path).unwrap();
            continue;
        }
        for f in std::fs::read_dir(&path).unwrap() {
            let f = f.unwrap().path();
            let name = f.file_name().unwrap().to_string_lossy().into_owned();
            if name == "digest.json" || name == "done" {
                kept += 1;
            } else if f.is_dir() {
                std::fs::remove_dir_all(&f).unwrap();
            } else {
                std::fs::remove_file(&f).unwrap();
            }
        }
    }
    assert_eq!(kept, 6);
    let digests = report("digests");
    assert!(
        whole.0 == digests.0,
        "{}\n--- from digests:\n{}",
        whole.0,
        digests.0
    );
    assert!(whole.1 == digests.1, "report.json differs");
    assert!(whole.2 == digests.2, "the P(|dv_y|) collapse plot differs");
    // A sweep started again on such a checkout runs nothing.
    let out = durian(&dir, &[&"sweep", &file]);
    assert_success(&out);
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(said.contains("3 finished before, skipped"), "{said}");
}
