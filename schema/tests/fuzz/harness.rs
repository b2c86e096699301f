//! The fuzz tests' side of `durian_schema::testing::fuzz`: their scratch
//! folders, and cases measured by the counting allocator.

pub use durian_schema::testing::fuzz::{Outcome, Tally, below, cases, rng};
use std::path::PathBuf;

/// A folder of this test binary's own under the cargo target's tmp.
pub fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("fuzz-{}", std::process::id()))
        .join(name);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A tally whose failing inputs go to `target/tmp/fuzz-failures/`.
pub fn tally() -> Tally {
    Tally::new(&PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("fuzz-failures"))
}

/// Runs `case` as case `index` of `target`, its heap measured against `bound`.
pub fn run_case<F>(
    tally: &mut Tally,
    target: &'static str,
    index: u64,
    what: &str,
    input: (&[u8], &str),
    bound: u64,
    case: F,
) where
    F: FnOnce() -> Option<String> + Send + 'static,
{
    durian_schema::testing::fuzz::run_case(tally, target, index, what, input, move || {
        let base = crate::alloc::start(target, index);
        let fault = case();
        Outcome {
            memory: Some((crate::alloc::peak_above(base), bound)),
            fault,
        }
    });
}
