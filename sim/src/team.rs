//! A team of threads for the step's block loops.
//!
//! A step runs two short parallel loops over the blocks (a few tens of
//! microseconds each at N = 19840 on two threads), thousands of times a
//! second. A general work-stealing pool wakes its sleeping workers for each
//! loop and a late worker leaves its share to the others; here the helpers
//! spin for a moment after each loop, so the next one finds them awake, and
//! then sleep, so that a run that waits (on its log, on a subscriber) does
//! not burn a core.
//!
//! Each member runs a fixed, contiguous share of the blocks (so that its
//! data stays in its own cache from step to step) and then takes over the
//! blocks a slower member has not reached; each block's result is kept at
//! its index, so which thread ran a block changes nothing in the result.

use std::cell::UnsafeCell;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long a helper spins for the next loop before it sleeps.
const SPIN: Duration = Duration::from_micros(300);

/// The leader (the thread that calls [`Team::run_blocks`]) and its helpers.
pub struct Team {
    shared: Arc<Shared>,
    helpers: Vec<JoinHandle<()>>,
    /// Held by the leader of the current loop: a second caller (another
    /// thread, or a block that starts a loop itself) runs its loop alone.
    leader: Mutex<()>,
}

/// A loop of the team: called once on every member with the member's index.
type Job = *const (dyn Fn(usize) + Sync);

struct Shared {
    /// The current loop; written by the leader only while no helper runs.
    job: UnsafeCell<Option<Job>>,
    /// Bumped by the leader for every loop.
    epoch: AtomicU64,
    /// Helpers that have not finished the current loop.
    running: AtomicUsize,
    /// Helpers asleep, and their wake-up call.
    sleeping: Mutex<usize>,
    wake: Condvar,
    stop: AtomicBool,
    /// A helper's loop panicked.
    panicked: AtomicBool,
}

// SAFETY: `job` is written by the leader before it publishes the epoch
// (release) and read by the helpers after they see it (acquire); the leader
// does not touch it again before every helper has finished (`running`).
unsafe impl Sync for Shared {}
unsafe impl Send for Shared {}

impl std::fmt::Debug for Team {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Team({})", self.size())
    }
}

impl Team {
    /// A team of `threads` members: the caller and `threads - 1` helpers.
    pub fn new(threads: usize) -> Team {
        let shared = Arc::new(Shared {
            job: UnsafeCell::new(None),
            epoch: AtomicU64::new(0),
            running: AtomicUsize::new(0),
            sleeping: Mutex::new(0),
            wake: Condvar::new(),
            stop: AtomicBool::new(false),
            panicked: AtomicBool::new(false),
        });
        let helpers = (1..threads.max(1))
            .map(|k| {
                let shared = shared.clone();
                std::thread::Builder::new()
                    .name(format!("durian-team-{k}"))
                    .spawn(move || helper(&shared, k))
                    .expect("team thread")
            })
            .collect();
        Team {
            shared,
            helpers,
            leader: Mutex::new(()),
        }
    }

    /// Members, the caller included.
    pub fn size(&self) -> usize {
        self.helpers.len() + 1
    }

    /// Runs `work` on every block and returns the results in block order.
    pub fn run_blocks<T: Send, R: Send>(
        &self,
        items: Vec<T>,
        work: impl Fn(usize, T) -> R + Sync,
    ) -> Vec<R> {
        let blocks = items.len();
        let items: Vec<Mutex<Option<T>>> = items.into_iter().map(|t| Mutex::new(Some(t))).collect();
        let results: Vec<Mutex<Option<R>>> = (0..blocks).map(|_| Mutex::new(None)).collect();
        let _leader = match self.leader.try_lock() {
            Ok(guard) => guard,
            // A loop that panicked earlier left the team as it was.
            Err(std::sync::TryLockError::Poisoned(p)) => p.into_inner(),
            Err(std::sync::TryLockError::WouldBlock) => {
                return items
                    .into_iter()
                    .enumerate()
                    .map(|(b, t)| work(b, t.into_inner().unwrap().expect("a fresh block")))
                    .collect();
            }
        };
        let members = self.size();
        let share = |m: usize| m * blocks / members..(m + 1) * blocks / members;
        let claim = |b: usize| items[b].lock().unwrap().take();
        self.run(&|member| {
            // First the member's own share, forwards and contiguous (its data
            // stays in its cache from loop to loop); then the other shares
            // from their ends, backwards, for the blocks a late member has
            // not reached. A block is taken once: by whoever claims it first.
            let run = |b: usize, item: T| *results[b].lock().unwrap() = Some(work(b, item));
            for b in share(member) {
                let Some(item) = claim(b) else { break };
                run(b, item);
            }
            for other in (1..members).map(|k| (member + k) % members) {
                for b in share(other).rev() {
                    let Some(item) = claim(b) else { break };
                    run(b, item);
                }
            }
        });
        results
            .into_iter()
            .map(|r| r.into_inner().unwrap().expect("a block left undone"))
            .collect()
    }

    /// Runs `job` on every member and returns when all have finished.
    fn run(&self, job: &(dyn Fn(usize) + Sync)) {
        let s = &*self.shared;
        // SAFETY: no helper runs a loop now (the last `run` waited for all),
        // and this one waits for all before `job` goes out of scope, also
        // when the leader's share panics (`Finish`). The lifetime is erased
        // only for the time of this call.
        unsafe {
            let job: Job = std::mem::transmute::<&(dyn Fn(usize) + Sync), Job>(job);
            *s.job.get() = Some(job);
        }
        s.running.store(self.helpers.len(), Ordering::Relaxed);
        // A flag left by a loop whose leader's share panicked too.
        s.panicked.store(false, Ordering::Relaxed);
        s.epoch.fetch_add(1, Ordering::Release);
        if *s.sleeping.lock().unwrap() > 0 {
            s.wake.notify_all();
        }
        let finish = Finish(s);
        job(0);
        drop(finish);
        if s.panicked.swap(false, Ordering::Relaxed) {
            panic!("a team thread panicked in a block loop");
        }
    }
}

/// Waits for the helpers to finish the current loop, on every way out of
/// [`Team::run`].
struct Finish<'a>(&'a Shared);

impl Drop for Finish<'_> {
    fn drop(&mut self) {
        let start = Instant::now();
        while self.0.running.load(Ordering::Acquire) > 0 {
            if start.elapsed() < SPIN {
                std::hint::spin_loop();
            } else {
                // A helper was descheduled: let it have the core.
                std::thread::yield_now();
            }
        }
        // SAFETY: every helper has finished with the job.
        unsafe { *self.0.job.get() = None };
    }
}

impl Drop for Team {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Release);
        {
            let _guard = self.shared.sleeping.lock().unwrap();
            self.shared.wake.notify_all();
        }
        for h in self.helpers.drain(..) {
            let _ = h.join();
        }
    }
}

fn helper(s: &Shared, member: usize) {
    let mut seen = 0;
    loop {
        // Wait for the next loop: spin, then sleep.
        let start = Instant::now();
        let mut spins = 0u32;
        loop {
            if s.stop.load(Ordering::Acquire) {
                return;
            }
            let epoch = s.epoch.load(Ordering::Acquire);
            if epoch != seen {
                seen = epoch;
                break;
            }
            spins = spins.wrapping_add(1);
            if !spins.is_multiple_of(64) || start.elapsed() < SPIN {
                std::hint::spin_loop();
                continue;
            }
            let mut sleeping = s.sleeping.lock().unwrap();
            *sleeping += 1;
            while s.epoch.load(Ordering::Acquire) == seen && !s.stop.load(Ordering::Acquire) {
                sleeping = s.wake.wait(sleeping).unwrap();
            }
            *sleeping -= 1;
        }
        // SAFETY: the leader wrote the job before the epoch this thread saw
        // and keeps it alive until `running` reaches zero.
        let job = unsafe { (*s.job.get()).expect("a loop without a job") };
        let job = unsafe { &*job };
        if std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| job(member))).is_err() {
            s.panicked.store(true, Ordering::Relaxed);
        }
        s.running.fetch_sub(1, Ordering::Release);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_block_runs_once_and_results_keep_block_order() {
        let team = Team::new(2);
        for round in 0..200 {
            let items: Vec<usize> = (0..37).collect();
            let out = team.run_blocks(items, |b, t| {
                assert_eq!(b, t);
                b * 1000 + round
            });
            assert_eq!(out, (0..37).map(|b| b * 1000 + round).collect::<Vec<_>>());
        }
    }

    #[test]
    fn helpers_that_slept_wake_for_the_next_loop() {
        let team = Team::new(3);
        let out = team.run_blocks(vec![1, 2, 3], |_, t| t * 2);
        std::thread::sleep(SPIN * 4);
        let seen = Mutex::new(std::collections::BTreeSet::new());
        let out2 = team.run_blocks((0..64).collect(), |b, t: usize| {
            seen.lock()
                .unwrap()
                .insert(std::thread::current().name().map(String::from));
            std::thread::sleep(Duration::from_micros(200));
            b + t
        });
        assert_eq!(out, vec![2, 4, 6]);
        assert_eq!(out2, (0..64).map(|b| 2 * b).collect::<Vec<_>>());
        assert!(
            seen.lock().unwrap().len() > 1,
            "only one member ran the loop"
        );
    }

    #[test]
    fn a_panic_in_a_block_reaches_the_caller() {
        let team = Team::new(2);
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            team.run_blocks((0..16).collect(), |b, _: usize| {
                assert!(b != 9, "block 9");
            })
        }));
        assert!(r.is_err());
        // The team still works.
        assert_eq!(team.run_blocks(vec![5], |_, t| t), vec![5]);
    }
}
