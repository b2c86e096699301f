//! Random kills: the default pipeline at a small size, one of its processes
//! (the simulator, an analyzer, the viewer or the launcher itself) killed
//! with -9 at a random moment of the shear, from a seeded schedule. After
//! each kill: the log reads as a prefix of an uninterrupted run's (all of
//! it unless the simulator or the launcher was the victim); every surviving
//! process exits within a bound, the launcher naming the dead one; no
//! process of the run is left, nor any of its shared memory; a new launch
//! under the same run id works. A killed simulator resumed with
//! `durian sim --resume` writes the messages of an uninterrupted `durian sim`.

use durian_schema::mcap_log::{LogMessage, LogReader};
use durian_schema::rng::Rng;
use durian_schema::v1::RunEnd;
use durian_tests::leftovers::{alive, bus_leftovers, processes_naming, shm_entries};
use durian_tests::{assert_success, durian_bin, scratch};
use prost::Message;
use std::collections::BTreeSet;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// The schedule's seed: the same victims and moments on every run.
const SEED: u64 = 0x6b69_6c6c;
const TRIALS: usize = 20;
/// Every surviving process has exited this long after the kill.
const BOUND: Duration = Duration::from_secs(30);
const ANALYZERS: [&str; 7] = [
    "rheology",
    "dissipation",
    "velocity",
    "vacf",
    "diffusion",
    "velocity_field",
    "displacement_field",
];

/// The root launch.toml's pipeline (every built-in analyzer, windows fitted
/// to the run) at N = 300 and a rate at which the shear to 0.6 takes about
/// 2 s here; the viewer only saves, so it runs without a display.
fn launch_file(path: &Path, strain: f64) -> PathBuf {
    let analyzers: String = ANALYZERS
        .iter()
        .map(|a| {
            let extra = match *a {
                "vacf" => "max_window = 0.1\n",
                "diffusion" => "plateau_from = 0.1\nmax_window = 0.2\nwindows = [0.01, 0.1]\n",
                _ => "",
            };
            format!("[[analyzer]]\nname = \"{a}\"\nfrom = 0.05\n{extra}\n")
        })
        .collect();
    std::fs::write(
        path,
        format!(
            "[run]\nname = \"kills\"\n\n[sim]\nn = 300\nphi = 0.9\ndrag = \"mean\"\n\
             integrator = \"heun\"\nshear_rate = 5e-4\nstrain = {strain}\nseed = 1\n\
             frame_strain = 1e-3\ncheckpoint_strain = 0.05\n\n{analyzers}[viewer]\nmode = \"save\"\n"
        ),
    )
    .unwrap();
    path.to_path_buf()
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Victim {
    Sim,
    Analyzer(&'static str),
    Viewer,
    Launcher,
}

impl Victim {
    fn name(self) -> &'static str {
        match self {
            Victim::Sim => "sim",
            Victim::Analyzer(a) => a,
            Victim::Viewer => "viewer",
            Victim::Launcher => "launcher",
        }
    }

    /// The launcher's line when it sees this process killed.
    fn reported(self) -> String {
        let role = match self {
            Victim::Sim => "Source",
            Victim::Analyzer(_) => "Analyzer",
            _ => "Viewer",
        };
        format!("{} ({role}) stopped: killed by signal 9", self.name())
    }

    /// Its pid among the trial's processes.
    fn find(self, procs: &[(u32, String)], launcher: u32) -> Option<u32> {
        let pattern = match self {
            Victim::Launcher => return Some(launcher),
            Victim::Sim => " sim --config ".to_string(),
            Victim::Analyzer(a) => format!(" analyze {a} --live "),
            Victim::Viewer => "durian-viewer --live ".to_string(),
        };
        procs
            .iter()
            .find(|(_, line)| line.contains(&pattern))
            .map(|p| p.0)
    }
}

struct Plan {
    victim: Victim,
    /// The kill comes once the log has grown past this many bytes ...
    at_bytes: u64,
    /// ... and this much later.
    then: Duration,
}

/// Each kind of victim equally often, in a random order within each round
/// of four; a random analyzer; a random moment of the shear.
fn schedule(rng: &mut Rng, log_bytes: u64) -> Vec<Plan> {
    let mut plans = Vec::new();
    while plans.len() < TRIALS {
        let mut kinds = [0, 1, 2, 3];
        for i in (1..kinds.len()).rev() {
            kinds.swap(i, (rng.uniform() * (i + 1) as f64) as usize);
        }
        for kind in kinds {
            let victim = match kind {
                0 => Victim::Sim,
                1 => Victim::Analyzer(ANALYZERS[(rng.uniform() * ANALYZERS.len() as f64) as usize]),
                2 => Victim::Viewer,
                _ => Victim::Launcher,
            };
            let start = 100_000.0;
            let at_bytes = (start + rng.uniform() * (0.9 * log_bytes as f64 - start)) as u64;
            let then = Duration::from_secs_f64(0.3 * rng.uniform());
            plans.push(Plan {
                victim,
                at_bytes,
                then,
            });
        }
    }
    plans.truncate(TRIALS);
    plans
}

/// A log's messages, encoded: (log time, protobuf bytes) of each.
struct LogItems {
    physics: Vec<(u64, Vec<u8>)>,
    end: Option<RunEnd>,
    complete: bool,
}

/// Reads the whole of a log, which must read without error.
fn read(log: &Path) -> LogItems {
    let mut reader = LogReader::open(log).unwrap_or_else(|e| panic!("{}: {e}", log.display()));
    let (mut physics, mut end) = (Vec::new(), None);
    for entry in reader.by_ref() {
        let entry = entry.unwrap_or_else(|e| panic!("{}: {e}", log.display()));
        let bytes = match entry.message {
            // The run info differs by run id, start time and version.
            LogMessage::Run(_) => continue,
            LogMessage::Observables(o) => o.encode_to_vec(),
            LogMessage::Frame(mut f) => {
                f.run_id.clear();
                f.encode_to_vec()
            }
            LogMessage::End(e) => {
                end = Some(e);
                continue;
            }
            LogMessage::Result(_) => panic!("{}: a result in the run's log", log.display()),
        };
        physics.push((entry.log_time, bytes));
    }
    LogItems {
        physics,
        end,
        complete: reader.is_complete(),
    }
}

/// Every message of a log (the run info without its start time), encoded.
fn all_messages(log: &Path) -> Vec<(u64, Vec<u8>)> {
    LogReader::open(log)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            let bytes = match e.message {
                LogMessage::Run(mut r) => {
                    r.start_time_unix_ns = 0;
                    r.encode_to_vec()
                }
                LogMessage::Observables(o) => o.encode_to_vec(),
                LogMessage::Frame(f) => f.encode_to_vec(),
                LogMessage::Result(r) => r.encode_to_vec(),
                LogMessage::End(x) => x.encode_to_vec(),
            };
            (e.log_time, bytes)
        })
        .collect()
}

fn size(path: &Path) -> u64 {
    path.metadata().map(|m| m.len()).unwrap_or(0)
}

fn kill(pid: u32) -> bool {
    Command::new("kill")
        .args(["-9", &pid.to_string()])
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// The value after `flag` in a command line.
fn flag_value<'a>(line: &'a str, flag: &str) -> Option<&'a str> {
    let mut words = line.split_whitespace();
    words.find(|w| *w == flag)?;
    words.next()
}

/// A trial's `durian launch`, killed and reaped if the trial ends early.
struct Launcher(std::process::Child);

impl Drop for Launcher {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

/// What one trial saw; `problems` are the checks it failed.
struct Outcome {
    killed: bool,
    items: usize,
    launcher: Option<ExitStatus>,
    /// From the kill until the last survivor had exited.
    survivors: Duration,
    note: String,
    problems: Vec<String>,
}

fn trial(k: usize, plan: &Plan, reference: &LogItems, root: &Path) -> Outcome {
    let dir = root.join(format!("trial-{k:02}"));
    std::fs::create_dir_all(&dir).unwrap();
    let needle = dir.display().to_string();
    let file = launch_file(&dir.join("launch.toml"), 0.6);
    let run = dir.join("run");
    let log = run.join("frames.mcap");
    let shm_before = shm_entries();
    let mut launcher = Launcher(
        Command::new(durian_bin())
            .arg("launch")
            .arg(&file)
            .arg("--run-dir")
            .arg(&run)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let launcher = &mut launcher.0;
    let mut pipe = launcher.stderr.take().unwrap();
    let stderr = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = pipe.read_to_string(&mut s);
        s
    });
    let t = Instant::now();
    while size(&log) <= plan.at_bytes {
        if let Some(status) = launcher.try_wait().unwrap() {
            panic!(
                "trial {k}: the launch ended ({status}) before the kill:\n{}",
                stderr.join().unwrap()
            );
        }
        assert!(t.elapsed() < Duration::from_secs(60), "trial {k}: no shear");
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(plan.then);
    let procs = processes_naming(&[&needle]);
    let pids: BTreeSet<u32> = procs.iter().map(|p| p.0).collect();
    let run_id = procs
        .iter()
        .find_map(|(_, line)| flag_value(line, "--run-id"))
        .map(str::to_owned)
        .unwrap_or_else(|| panic!("trial {k}: no simulator among {procs:#?}"));
    let killed = plan.victim.find(&procs, launcher.id()).is_some_and(kill);
    let at = Instant::now();

    let mut problems = Vec::new();
    let mut launcher_status = None;
    loop {
        if launcher_status.is_none() {
            launcher_status = launcher.try_wait().unwrap();
        }
        let running: Vec<&(u32, String)> = procs
            .iter()
            .filter(|(pid, _)| *pid != launcher.id() && alive(*pid))
            .collect();
        if running.is_empty() && launcher_status.is_some() {
            break;
        }
        if at.elapsed() > BOUND {
            problems.push(format!(
                "still running {} s after the kill: {}{}",
                BOUND.as_secs(),
                if launcher_status.is_none() {
                    "the launcher, "
                } else {
                    ""
                },
                running
                    .iter()
                    .map(|(p, l)| format!("{p} ({l})"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
            for (pid, _) in &procs {
                kill(*pid);
            }
            launcher_status = Some(launcher.wait().unwrap());
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let survivors = at.elapsed();
    let stderr = stderr.join().unwrap();
    let mut note = String::new();

    // (b) The launcher names the dead process, and fails; the analyzers
    // that lost their simulator say so.
    if plan.victim != Victim::Launcher && killed {
        if launcher_status.is_some_and(|s| s.success()) {
            problems.push("the launcher succeeded".into());
        }
        if !stderr.contains(&plan.victim.reported()) {
            problems.push(format!(
                "the launcher did not say {:?}",
                plan.victim.reported()
            ));
        }
        if plan.victim == Victim::Sim && !stderr.contains("vanished (killed?)") {
            problems.push("no analyzer said that the simulator vanished".into());
        }
    }
    // Without a launcher to report them, the survivors' last words are in
    // their logs: the simulator stopped (as on Ctrl-C) or completed, the
    // analyzers and the viewer finished.
    if plan.victim == Victim::Launcher && killed {
        let last_line = |name: &str| {
            let text =
                std::fs::read_to_string(run.join(format!("logs/{name}.log"))).unwrap_or_default();
            text.split(['\n', '\r'])
                .map(str::trim)
                .rfind(|l| !l.is_empty())
                .unwrap_or("")
                .to_owned()
        };
        let sim = last_line("sim");
        if !(sim.starts_with("durian: interrupted") || sim.starts_with("durian: completed")) {
            problems.push(format!("the simulator's last words: {sim:?}"));
        }
        for name in ANALYZERS {
            let last = last_line(name);
            // A launcher killed early stops the run before the analyzers'
            // strain window holds a block-averaged error's worth of frames:
            // then "no data", naming the window and the run's strains, is
            // the clear end (how early depends on the machine's load).
            let no_data =
                last.starts_with("durian: no data: ") && last.contains("the run covers strain");
            if !(last.starts_with(&format!("durian: {name}: ")) || no_data) {
                problems.push(format!("{name}'s last words: {last:?}"));
            }
        }
        let viewer = last_line("viewer");
        if !viewer.starts_with("durian-viewer: ") {
            problems.push(format!("the viewer's last words: {viewer:?}"));
        }
        note = format!("sim: {}", sim.trim_start_matches("durian: "));
        note.truncate(note.find(" (resume").unwrap_or(note.len()));
    }
    // (a) The log is a prefix of the uninterrupted run's, whole unless
    // the simulator (or the launcher) went.
    let got = read(&log);
    let same = got
        .physics
        .iter()
        .zip(&reference.physics)
        .position(|(a, b)| a != b);
    if let Some(i) = same {
        problems.push(format!("item {i} of the log differs from the reference's"));
    }
    if got.physics.len() > reference.physics.len() {
        problems.push("the log is longer than the reference".into());
    }
    let whole = got.physics.len() == reference.physics.len()
        && got.complete
        && got.end.as_ref() == reference.end.as_ref();
    // Without its launcher the simulator stops as on Ctrl-C: its log ends
    // with the end record.
    if plan.victim == Victim::Launcher && killed && !(got.complete && got.end.is_some()) {
        problems.push(format!(
            "the log of a run whose launcher was killed is not closed: complete {}, end {:?}",
            got.complete,
            got.end.as_ref().map(|e| &e.reason)
        ));
    }
    let sim_went = matches!(plan.victim, Victim::Sim | Victim::Launcher);
    if !whole && (!sim_went || !killed) {
        problems.push(format!(
            "the log is not whole: {} of {} items, complete {}, end {:?}",
            got.physics.len(),
            reference.physics.len(),
            got.complete,
            got.end.map(|e| e.reason)
        ));
    }
    // (c) No process of the run is left.
    let left = processes_naming(&[&needle, &run_id]);
    if !left.is_empty() {
        problems.push(format!("processes left running: {left:?}"));
        for (pid, _) in &left {
            kill(*pid);
        }
    }
    // (d) Nor any of its shared memory.
    let bus = bus_leftovers(&shm_before, &run_id, &pids);
    if !bus.is_empty() {
        problems.push(format!("left on the bus: {bus:#?}"));
    }
    // A killed simulator resumes to the uninterrupted run's messages.
    if plan.victim == Victim::Sim && killed && !whole {
        note = resume(&dir, &run, &run_id, &mut problems);
    }
    // (e) A new launch under the same run id works.
    let again = Command::new(durian_bin())
        .arg("launch")
        .arg(launch_file(&dir.join("again.toml"), 0.15))
        .arg("--run-dir")
        .arg(dir.join("again"))
        .args(["--run-id", &run_id])
        .output()
        .unwrap();
    if !again.status.success() {
        problems.push(format!(
            "a new launch under {run_id} failed:\n{}",
            String::from_utf8_lossy(&again.stderr)
        ));
    } else if !read(&dir.join("again/frames.mcap")).complete {
        problems.push("the new launch's log is not complete".into());
    }
    if problems.is_empty() {
        let _ = std::fs::remove_dir_all(&dir);
    } else {
        problems.push(format!("the launcher's stderr:\n{stderr}"));
    }
    Outcome {
        killed,
        items: got.physics.len(),
        launcher: launcher_status,
        survivors,
        note,
        problems,
    }
}

/// `durian sim --resume` of the killed run, against an uninterrupted
/// `durian sim` of the same parameters and run id.
fn resume(dir: &Path, run: &Path, run_id: &str, problems: &mut Vec<String>) -> String {
    let had_checkpoint = run.join("checkpoint.bin").exists();
    let out = Command::new(durian_bin())
        .args(["sim", "--quiet", "--resume"])
        .arg(run)
        .output()
        .unwrap();
    if !had_checkpoint {
        let err = String::from_utf8_lossy(&out.stderr);
        if out.status.success() || !err.contains("checkpoint.bin") {
            problems.push(format!("resume without a checkpoint: {err}"));
        }
        return "no checkpoint yet: resume refused".into();
    }
    if !out.status.success() {
        problems.push(format!(
            "resume failed: {}",
            String::from_utf8_lossy(&out.stderr)
        ));
        return "resume failed".into();
    }
    let whole = dir.join("whole");
    let out = Command::new(durian_bin())
        .args(["sim", "--quiet", "--config"])
        .arg(run.join("launch.toml"))
        .args(["--run-id", run_id, "--out"])
        .arg(&whole)
        .output()
        .unwrap();
    assert_success(&out);
    let (a, b) = (
        all_messages(&run.join("frames.mcap")),
        all_messages(&whole.join("frames.mcap")),
    );
    if a != b {
        let i = a.iter().zip(&b).position(|(x, y)| x != y);
        problems.push(format!(
            "the resumed log differs from the uninterrupted one: {} vs {} messages, first difference at {i:?}",
            a.len(),
            b.len()
        ));
        return "resumed: DIFFERENT".into();
    }
    format!("resumed: {} messages identical", a.len())
}

#[test]
fn random_kills_leave_a_prefix_of_the_log_and_nothing_behind() {
    let started = Instant::now();
    let bin = durian_bin();
    let viewer = bin.with_file_name("durian-viewer");
    assert!(
        viewer.exists(),
        "{} is missing: build the workspace (cargo build --release --workspace)",
        viewer.display()
    );
    let root = scratch("random-kills");
    let reference_run = root.join("reference");
    let out = Command::new(&bin)
        .arg("launch")
        .arg(launch_file(&root.join("reference.toml"), 0.6))
        .arg("--run-dir")
        .arg(&reference_run)
        .output()
        .unwrap();
    assert_success(&out);
    let reference = read(&reference_run.join("frames.mcap"));
    assert!(reference.complete && reference.end.is_some());
    let bytes = size(&reference_run.join("frames.mcap"));
    eprintln!(
        "reference: {} items, {bytes} bytes, {:.1} s",
        reference.physics.len(),
        started.elapsed().as_secs_f64()
    );

    let plans = schedule(&mut Rng::new(SEED), bytes);
    let mut failed = Vec::new();
    for (k, plan) in plans.iter().enumerate() {
        let t = Instant::now();
        let o = trial(k, plan, &reference, &root);
        eprintln!(
            "trial {k:2}: kill -9 {:<18} at log > {:>8} B + {:>3} ms: {}; log {}/{} items; launcher {}; survivors gone {:.1} s after; {} [{:.1} s]{}",
            plan.victim.name(),
            plan.at_bytes,
            plan.then.as_millis(),
            if o.killed { "killed" } else { "already gone" },
            o.items,
            reference.physics.len(),
            o.launcher
                .map(|s| s.to_string())
                .unwrap_or_else(|| "?".into()),
            o.survivors.as_secs_f64(),
            o.note,
            t.elapsed().as_secs_f64(),
            if o.problems.is_empty() {
                ""
            } else {
                "  FAILED"
            }
        );
        for p in &o.problems {
            failed.push(format!("trial {k} ({}): {p}", plan.victim.name()));
        }
    }
    eprintln!(
        "{TRIALS} trials (seed {SEED:#x}) in {:.0} s",
        started.elapsed().as_secs_f64()
    );
    assert!(failed.is_empty(), "{}", failed.join("\n"));
}
