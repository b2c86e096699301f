//! The live bus across real processes and real shared memory.

use durian_schema::mcap_log::{LogMessage, LogReader};
use durian_schema::source::{FrameSource, Item, LiveSource, ReplaySource, Streams};
use durian_tests::{durian_bin, scratch};
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// A run id no other test (or developer) uses.
fn run_id(name: &str) -> String {
    format!("test-{name}-{}", std::process::id())
}

fn sim(run: &str, dir: &Path, args: &[&str]) -> Child {
    Command::new(durian_bin())
        .args([
            "sim",
            "--quiet",
            "--publish",
            "--threads",
            "1",
            "--run-id",
            run,
            "--out",
        ])
        .arg(dir)
        .args(args)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn record(run: &str, out: &Path) -> Child {
    Command::new(durian_bin())
        .args(["bus", "record", run, "--wait", "60", "--out"])
        .arg(out)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn finish(child: Child) -> Output {
    child.wait_with_output().unwrap()
}

fn messages(log: &Path) -> Vec<LogMessage> {
    LogReader::open(log)
        .unwrap()
        .map(|e| e.unwrap().message)
        .collect()
}

/// Equal sequences, or a short account of where they part.
fn assert_same<T: PartialEq + std::fmt::Debug>(a: &[T], b: &[T], what: &str) {
    if let Some(i) = (0..a.len().min(b.len())).find(|&i| a[i] != b[i]) {
        panic!(
            "{what}: item {i} differs (lengths {} and {})",
            a.len(),
            b.len()
        );
    }
    assert_eq!(a.len(), b.len(), "{what}: one is a prefix of the other");
}

fn frames(log: &Path) -> Vec<u64> {
    messages(log)
        .into_iter()
        .filter_map(|m| match m {
            LogMessage::Frame(f) => Some(f.step),
            _ => None,
        })
        .collect()
}

fn wait_for_file(path: &Path, limit: Duration) {
    let deadline = Instant::now() + limit;
    while !path.exists() {
        assert!(
            Instant::now() < deadline,
            "{} did not appear",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn two_subscribers_receive_every_frame_once_in_order() {
    let dir = scratch("bus-two");
    let run = run_id("two");
    let s = sim(
        &run,
        &dir.join("sim"),
        &["--n", "600", "--strain", "0.3", "--wait-subscribers", "2"],
    );
    let a = record(&run, &dir.join("a.mcap"));
    let b = record(&run, &dir.join("b.mcap"));
    let (s, a, b) = (finish(s), finish(a), finish(b));
    for o in [&s, &a, &b] {
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let log = messages(&dir.join("sim/frames.mcap"));
    assert!(log.len() > 3000);
    for rec in ["a.mcap", "b.mcap"] {
        assert_same(&messages(&dir.join(rec)), &log, rec);
    }
}

#[test]
fn a_slow_reader_holds_the_simulator_back_rather_than_queueing_its_lead() {
    // The reader keeps at most one frame of its own; the rest waits in the
    // subscriber's shared-memory buffer, so the simulator cannot get more
    // than that buffer ahead (a reader that queued everything it could
    // receive would let the simulator run to the end at once and hold its
    // whole lead in memory).
    let dir = scratch("bus-slow-reader");
    let run = run_id("slow-reader");
    let mut s = sim(
        &run,
        &dir.join("sim"),
        &["--n", "500", "--strain", "0.1", "--wait-subscribers", "1"],
    );
    let mut live = LiveSource::connect(&run, Streams::default(), Duration::from_secs(60)).unwrap();
    let (mut frames, mut at_exit) = (0u64, None);
    let mut items = Vec::new();
    while let Some(item) = live.next_item().unwrap() {
        if matches!(item, Item::Frame(_)) {
            frames += 1;
            std::thread::sleep(Duration::from_millis(20));
            if at_exit.is_none() && s.try_wait().unwrap().is_some() {
                at_exit = Some(frames);
            }
        }
        items.push(item);
    }
    let out = finish(s);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut replay = ReplaySource::open(dir.join("sim/frames.mcap"), Streams::default()).unwrap();
    let mut replay_items = Vec::new();
    while let Some(item) = replay.next_item().unwrap() {
        replay_items.push(item);
    }
    assert_same(&items, &replay_items, "slow reader vs replay");
    let ahead = frames - at_exit.unwrap_or(frames);
    let bound = durian_schema::bus::FRAME_BUFFER as u64 + 1;
    assert!(
        ahead <= bound,
        "the simulator ended {ahead} frames ahead of its reader (at most {bound} may wait for it)"
    );
}

#[test]
fn live_and_replay_sources_yield_the_same_items() {
    let dir = scratch("bus-live-replay");
    let run = run_id("live-replay");
    let s = sim(
        &run,
        &dir.join("sim"),
        &["--n", "500", "--strain", "0.1", "--wait-subscribers", "1"],
    );
    let mut live = LiveSource::connect(&run, Streams::default(), Duration::from_secs(60)).unwrap();
    let mut live_items = Vec::new();
    while let Some(item) = live.next_item().unwrap() {
        live_items.push(item);
    }
    let out = finish(s);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut replay = ReplaySource::open(dir.join("sim/frames.mcap"), Streams::default()).unwrap();
    assert_eq!(replay.run_info(), live.run_info());
    let mut replay_items = Vec::new();
    while let Some(item) = replay.next_item().unwrap() {
        replay_items.push(item);
    }
    assert!(matches!(replay_items.last(), Some(Item::End(_))));
    assert_same(&live_items, &replay_items, "live vs replay");
}

#[test]
fn a_reader_far_behind_a_finished_publisher_still_gets_the_end() {
    // A replay publishes as fast as its reader takes frames and is done
    // while the reader still has a full buffer of frames to work through
    // (at N = 19840, seconds of analysis): the publisher must stay until
    // the reader has taken the end, or the reader may find it gone with
    // the end (seen in the thesis study), and a complete run looks cut
    // short. 400 ms a frame puts the reader's every call for the end
    // beyond the publisher's first 200 ms.
    let dir = scratch("bus-behind-end");
    let run = run_id("behind-end");
    let made = Command::new(durian_bin())
        .args(["sim", "--quiet", "--n", "300", "--strain", "0.01", "--out"])
        .arg(dir.join("sim"))
        .output()
        .unwrap();
    assert!(
        made.status.success(),
        "{}",
        String::from_utf8_lossy(&made.stderr)
    );
    let log = dir.join("sim/frames.mcap");
    let player = Command::new(durian_bin())
        .args(["bus", "play", "--run-id", &run, "--wait-subscribers", "1"])
        .arg(&log)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut live = LiveSource::connect(&run, Streams::default(), Duration::from_secs(60)).unwrap();
    let mut items = Vec::new();
    while let Some(item) = live.next_item().unwrap() {
        if matches!(item, Item::Frame(_)) {
            std::thread::sleep(Duration::from_millis(400));
        }
        items.push(item);
    }
    drop(live);
    let out = finish(player);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut replay = ReplaySource::open(&log, Streams::default()).unwrap();
    let mut replay_items = Vec::new();
    while let Some(item) = replay.next_item().unwrap() {
        replay_items.push(item);
    }
    assert!(matches!(items.last(), Some(Item::End(_))));
    assert_same(&items, &replay_items, "slow reader of a replay vs the log");
}

#[test]
fn a_late_subscriber_still_learns_the_run() {
    let dir = scratch("bus-late");
    let run = run_id("late");
    // Long enough to be running still when the recorder joins 0.8 s in.
    let s = sim(&run, &dir.join("sim"), &["--n", "1500", "--strain", "3.0"]);
    wait_for_file(&dir.join("sim/frames.mcap"), Duration::from_secs(60));
    std::thread::sleep(Duration::from_millis(800));
    let r = record(&run, &dir.join("late.mcap"));
    let (s, r) = (finish(s), finish(r));
    assert!(
        s.status.success() && r.status.success(),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    let log = messages(&dir.join("sim/frames.mcap"));
    let late = messages(&dir.join("late.mcap"));
    assert!(late[0] == log[0], "the run info arrives from history");
    let (all, got) = (
        frames(&dir.join("sim/frames.mcap")),
        frames(&dir.join("late.mcap")),
    );
    assert!(
        !got.is_empty() && got.len() < all.len(),
        "joined mid-run: {} of {}",
        got.len(),
        all.len()
    );
    // What it got is the tail of the run, without gaps.
    assert_same(&all[all.len() - got.len()..], &got, "late frames");
}

#[test]
fn killing_a_subscriber_does_not_stall_the_simulator() {
    let dir = scratch("bus-kill-sub");
    let run = run_id("kill-sub");
    let t = Instant::now();
    let s = sim(
        &run,
        &dir.join("sim"),
        &["--n", "1500", "--strain", "1.0", "--wait-subscribers", "1"],
    );
    let mut r = record(&run, &dir.join("victim.mcap"));
    wait_for_file(&dir.join("victim.mcap"), Duration::from_secs(60));
    std::thread::sleep(Duration::from_millis(500));
    Command::new("kill")
        .args(["-STOP", &r.id().to_string()])
        .status()
        .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    Command::new("kill")
        .args(["-9", &r.id().to_string()])
        .status()
        .unwrap();
    r.wait().unwrap();
    let out = finish(s);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(t.elapsed() < Duration::from_secs(60));
    let log = dir.join("sim/frames.mcap");
    assert_eq!(LogReader::open(&log).unwrap().count(), messages(&log).len());
    let mut reader = LogReader::open(&log).unwrap();
    while reader.next_entry().is_some() {}
    assert!(reader.is_complete());
    assert_eq!(frames(&log).len(), 1001);
}

#[test]
fn killing_the_simulator_is_noticed_and_the_name_is_reusable() {
    let dir = scratch("bus-kill-sim");
    let run = run_id("kill-sim");
    let mut s = sim(
        &run,
        &dir.join("sim"),
        &["--n", "1500", "--strain", "3.0", "--wait-subscribers", "1"],
    );
    let r = record(&run, &dir.join("orphan.mcap"));
    wait_for_file(&dir.join("orphan.mcap"), Duration::from_secs(60));
    std::thread::sleep(Duration::from_millis(700));
    Command::new("kill")
        .args(["-9", &s.id().to_string()])
        .status()
        .unwrap();
    s.wait().unwrap();
    let t = Instant::now();
    let out = finish(r);
    assert!(
        t.elapsed() < Duration::from_secs(5),
        "noticed after {:?}",
        t.elapsed()
    );
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("vanished"), "{err}");
    // The subscriber kept what it had received, in a complete log.
    let kept = frames(&dir.join("orphan.mcap"));
    assert!(!kept.is_empty());
    let mut reader = LogReader::open(dir.join("orphan.mcap")).unwrap();
    while reader.next_entry().is_some() {}
    assert!(reader.is_complete());

    // A new run under the same name starts without manual clean-up.
    let s = sim(
        &run,
        &dir.join("again"),
        &["--n", "400", "--strain", "0.05", "--wait-subscribers", "1"],
    );
    let r = record(&run, &dir.join("again.mcap"));
    let (s, r) = (finish(s), finish(r));
    assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_same(
        &messages(&dir.join("again.mcap")),
        &messages(&dir.join("again/frames.mcap")),
        "rerun",
    );
}

#[test]
fn a_preview_subscriber_that_never_reads_does_not_slow_the_simulator() {
    let dir = scratch("bus-preview");
    let run = run_id("preview");
    // Every frame goes to the preview; 1001 frames. A blocking preview would
    // hold each one for the 1 s wait limit.
    let s = sim(
        &run,
        &dir.join("sim"),
        &[
            "--n",
            "800",
            "--strain",
            "1.0",
            "--preview-every",
            "1",
            "--wait-subscribers",
            "1",
        ],
    );
    let preview = Streams {
        frames: false,
        observables: false,
        preview: true,
    };
    let _idle = LiveSource::connect(&run, preview, Duration::from_secs(60)).unwrap();
    // A lossless subscriber is needed for the simulator to start; it reads.
    let r = record(&run, &dir.join("reader.mcap"));
    let t = Instant::now();
    let (s, r) = (finish(s), finish(r));
    assert!(s.status.success() && r.status.success());
    assert!(t.elapsed() < Duration::from_secs(30), "{:?}", t.elapsed());
    let err = String::from_utf8_lossy(&s.stderr);
    assert!(!err.contains("given up"), "{err}");
    assert_eq!(frames(&dir.join("reader.mcap")).len(), 1001);
}

#[test]
fn ls_and_echo_show_a_live_run_and_sigint_stops_a_subscriber_cleanly() {
    let dir = scratch("bus-ls");
    let run = run_id("ls");
    let s = sim(
        &run,
        &dir.join("sim"),
        &["--n", "1500", "--strain", "2.0", "--wait-subscribers", "1"],
    );
    let mut r = record(&run, &dir.join("rec.mcap"));
    wait_for_file(&dir.join("rec.mcap"), Duration::from_secs(60));
    std::thread::sleep(Duration::from_millis(300));
    let ls = Command::new(durian_bin())
        .args(["bus", "ls"])
        .output()
        .unwrap();
    let ls = String::from_utf8_lossy(&ls.stdout).into_owned();
    let block: Vec<&str> = ls.lines().skip_while(|l| *l != run).take(7).collect();
    assert!(!block.is_empty(), "{run} not listed:\n{ls}");
    let frames = block
        .iter()
        .find(|l| l.trim_start().starts_with("frames"))
        .unwrap();
    assert!(
        frames.contains("1 publisher(s), 1 subscriber(s)"),
        "{frames}"
    );
    let echo = Command::new(durian_bin())
        .args(["bus", "echo", &run, "--every", "100"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(600));
    // SIGINT the recorder: it stops and keeps a complete log of what it got.
    Command::new("kill")
        .args(["-INT", &r.id().to_string()])
        .status()
        .unwrap();
    let status = r.wait().unwrap();
    assert!(!status.success());
    let mut reader = LogReader::open(dir.join("rec.mcap")).unwrap();
    let mut n = 0;
    while let Some(e) = reader.next_entry() {
        e.unwrap();
        n += 1;
    }
    assert!(reader.is_complete() && n > 10, "{n} messages");
    let s = finish(s);
    assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
    let echo = finish(echo);
    let text = String::from_utf8_lossy(&echo.stdout);
    assert!(text.contains("# step strain sigma_xy"), "{text}");
    assert!(text.contains("# end: completed"), "{text}");
    let rows = text.lines().filter(|l| !l.starts_with('#')).count();
    assert!(rows > 10, "{rows} rows");
}

/// `kill -SIG pid`.
fn signal(child: &Child, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill {sig}");
}

#[test]
fn an_analyzer_left_behind_reports_exactly_the_items_it_missed() {
    let dir = scratch("bus-gap");
    let run = run_id("gap");
    let s = sim(
        &run,
        &dir.join("sim"),
        &[
            "--n",
            "1240",
            "--shear-rate",
            "1e-4",
            "--strain",
            "0.3",
            "--wait-subscribers",
            "1",
            "--wait-observables",
            "1",
            "--wait-limit",
            "0.2",
        ],
    );
    let analyzer = Command::new(durian_bin())
        .args(["analyze", "rheology", "--no-publish", "--live", &run])
        .args(["--param", "from=0", "--out"])
        .arg(dir.join("rheology"))
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Stopped once the shear is under way, past the wait limit, then resumed.
    let log = dir.join("sim/frames.mcap");
    let t = Instant::now();
    while std::fs::metadata(&log).map_or(0, |m| m.len()) < 300_000 {
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "the run never got going"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    signal(&analyzer, "-STOP");
    std::thread::sleep(Duration::from_secs(1));
    signal(&analyzer, "-CONT");
    let (s, a) = (finish(s), finish(analyzer));
    let sim_err = String::from_utf8_lossy(&s.stderr);
    assert!(s.status.success(), "{sim_err}");
    // The simulator counts what it gave up; the analyzer must say the same.
    let given_up: u64 = sim_err
        .lines()
        .find_map(|l| {
            l.strip_prefix("durian: ")?
                .split(" deliveries")
                .next()?
                .parse()
                .ok()
        })
        .unwrap_or_else(|| panic!("the simulator gave nothing up: {sim_err}"));
    let err = String::from_utf8_lossy(&a.stderr);
    assert_eq!(
        a.status.code(),
        Some(3),
        "degraded, not ok nor failed: {err}"
    );
    assert!(err.contains("missed") && err.contains("partial"), "{err}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("rheology/rheology.json")).unwrap())
            .unwrap();
    assert_eq!(summary["complete"], false);
    let missed = &summary["missed"];
    let (obs, frames) = (
        missed["observables"].as_u64().unwrap(),
        missed["frames"].as_u64().unwrap(),
    );
    assert_eq!(obs + frames, given_up, "{missed}");
    // What it used plus what it missed is every observables record of the run.
    let recorded = messages(&log)
        .iter()
        .filter(|m| matches!(m, LogMessage::Observables(_)))
        .count() as u64;
    let used = summary["sigma_xy"]["samples"].as_u64().unwrap();
    assert_eq!(used + obs, recorded, "{missed}");
    for g in missed["gaps"].as_array().unwrap() {
        let (after, before) = (g["after"].as_f64().unwrap(), g["before"].as_f64().unwrap());
        assert!(
            0.0 <= after && after < before && before <= 0.3 + 1e-9,
            "{g}"
        );
    }
}
