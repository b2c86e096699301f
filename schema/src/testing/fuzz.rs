//! Fuzzing on stable Rust, for the tests of every crate: seeded cases (the
//! same on every run, so CI's are fixed and a failure replays by its name),
//! each on a thread of its own with a time limit, failures collected with
//! their inputs. A panic is caught only to say which case it was; the code
//! under test must not panic.
//!
//! - `DURIAN_FUZZ_SCALE=K`: K times the CI's cases (default 1, about a
//!   minute for every fuzz test of the workspace on a 2-core machine).
//! - `DURIAN_FUZZ_SEED=S`: another family of cases (default 0).
//! - `DURIAN_FUZZ_CASE=TARGET:I`: only case I of TARGET (to replay a failure).
//! - `DURIAN_FUZZ_SKIP=TARGET:I,...`: leave those cases out.
//! - `DURIAN_FUZZ_VERBOSE=1` (with `--nocapture`): name each case before
//!   it runs (a case that aborts the process, as a refused allocation
//!   does, is the last one named).

use crate::rng::Rng;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// Longer than any case takes by orders of magnitude: a case still running
/// then is a reader that does not end.
pub const CASE_TIME_LIMIT: Duration = Duration::from_secs(30);

fn env_u64(name: &str, default: u64) -> u64 {
    match std::env::var(name) {
        Ok(v) => v
            .trim()
            .parse()
            .unwrap_or_else(|_| panic!("{name}={v:?}: expected a whole number")),
        Err(_) => default,
    }
}

/// Whether case `index` of `target` runs: the one `DURIAN_FUZZ_CASE`
/// names, if it is set, and none that `DURIAN_FUZZ_SKIP` lists.
pub fn wanted(target: &str, index: u64) -> bool {
    let named = |list: &str| {
        list.split(',')
            .filter_map(|c| c.split_once(':'))
            .any(|(t, i)| t == target && i.parse() == Ok(index))
    };
    if let Ok(one) = std::env::var("DURIAN_FUZZ_CASE") {
        return named(&one);
    }
    !named(&std::env::var("DURIAN_FUZZ_SKIP").unwrap_or_default())
}

/// The cases of `target` to run: `ci` of them times `DURIAN_FUZZ_SCALE`
/// (as [`wanted`] says).
pub fn cases(target: &str, ci: u64) -> Vec<u64> {
    if let Ok(one) = std::env::var("DURIAN_FUZZ_CASE") {
        // Only its index: a case beyond the scale's range still runs.
        return one
            .split_once(':')
            .filter(|(t, _)| *t == target)
            .and_then(|(_, i)| i.parse().ok())
            .into_iter()
            .collect();
    }
    (0..ci * env_u64("DURIAN_FUZZ_SCALE", 1))
        .filter(|&i| wanted(target, i))
        .collect()
}

/// The generator of case `index` of `target`: the same numbers on every run.
pub fn rng(target: &str, index: u64) -> Rng {
    let mut h = env_u64("DURIAN_FUZZ_SEED", 0) ^ 0xcbf2_9ce4_8422_2325;
    for b in target.bytes() {
        h = (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3);
    }
    let mut r = Rng::new(h ^ index.wrapping_mul(0x9e37_79b9_7f4a_7c15));
    r.next_u64();
    r
}

/// Uniform in `0..n` (`n > 0`).
pub fn below(rng: &mut Rng, n: usize) -> usize {
    (rng.next_u64() % n as u64) as usize
}

/// What a case reports when it ends.
#[derive(Debug, Default)]
pub struct Outcome {
    /// The most heap the case held and the bound it had to stay under,
    /// where the test measures it (with a counting allocator).
    pub memory: Option<(u64, u64)>,
    /// A fault found (beyond a panic, a time-out or the memory bound).
    pub fault: Option<String>,
}

impl Outcome {
    pub fn fault(fault: Option<String>) -> Self {
        Self {
            memory: None,
            fault,
        }
    }
}

/// Tallies of a target's run.
pub struct Tally {
    pub cases: u64,
    pub failures: Vec<String>,
    /// Largest peak / bound seen, and the case.
    pub worst: (f64, u64),
    start: Instant,
    /// Where failing inputs are kept.
    kept: PathBuf,
}

impl Tally {
    /// Failing inputs are kept in `kept` (made if need be).
    pub fn new(kept: &Path) -> Self {
        let _ = std::fs::create_dir_all(kept);
        Self {
            cases: 0,
            failures: Vec::new(),
            worst: (0.0, 0),
            start: Instant::now(),
            kept: kept.to_path_buf(),
        }
    }

    /// Panics with every failure, after a line of figures.
    pub fn finish(self, target: &str) {
        let secs = self.start.elapsed().as_secs_f64();
        let memory = if self.worst.0 > 0.0 {
            format!(
                "; peak heap at most {:.0}% of its bound (case {})",
                100.0 * self.worst.0,
                self.worst.1
            )
        } else {
            String::new()
        };
        eprintln!(
            "fuzz {target}: {} cases in {secs:.1} s, {} failed{memory}",
            self.cases,
            self.failures.len(),
        );
        assert!(
            self.failures.is_empty(),
            "fuzz {target}: {} of {} cases failed:\n{}",
            self.failures.len(),
            self.cases,
            self.failures.join("\n")
        );
    }
}

/// Runs `case` on a thread of its own: a panic, a time-out, a peak above
/// the bound or a fault it reports is a failure, kept with `input` (written
/// to the tally's folder as `<target>-<index>.<ext>`).
pub fn run_case<F>(
    tally: &mut Tally,
    target: &'static str,
    index: u64,
    what: &str,
    input: (&[u8], &str),
    case: F,
) where
    F: FnOnce() -> Outcome + Send + 'static,
{
    if !wanted(target, index) {
        return;
    }
    tally.cases += 1;
    if std::env::var_os("DURIAN_FUZZ_VERBOSE").is_some() {
        eprintln!("fuzz case {target}:{index}: {what}");
    }
    let (tx, rx) = mpsc::channel();
    let handle = std::thread::Builder::new()
        .name(format!("{target}:{index}"))
        .spawn(move || {
            let _ = tx.send(case());
        })
        .unwrap();
    let fault = match rx.recv_timeout(CASE_TIME_LIMIT) {
        Ok(outcome) => {
            let _ = handle.join();
            match outcome.memory {
                Some((peak, bound)) if peak > bound => {
                    Some(format!("allocated {peak} bytes, over its bound of {bound}"))
                }
                Some((peak, bound)) => {
                    let ratio = peak as f64 / bound.max(1) as f64;
                    if ratio > tally.worst.0 {
                        tally.worst = (ratio, index);
                    }
                    outcome.fault
                }
                None => outcome.fault,
            }
        }
        Err(mpsc::RecvTimeoutError::Disconnected) => {
            let why = match handle.join() {
                Err(p) => p
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default(),
                Ok(()) => String::new(),
            };
            Some(format!("panicked: {why}"))
        }
        Err(mpsc::RecvTimeoutError::Timeout) => Some(format!(
            "still running after {CASE_TIME_LIMIT:?} (the thread is left behind)"
        )),
    };
    if let Some(fault) = fault {
        let (bytes, ext) = input;
        let kept = tally.kept.join(format!("{target}-{index}.{ext}"));
        let _ = std::fs::write(&kept, bytes);
        tally.failures.push(format!(
            "  {target}:{index} ({what}): {fault}\n    input kept in {} (rerun: DURIAN_FUZZ_CASE={target}:{index})",
            kept.display()
        ));
    }
}
