//! The readers of untrusted bytes fuzzed on stable Rust (`cargo fuzz` needs
//! nightly): deterministic, seeded cases, so CI runs the same ones every
//! time and a failure replays by its name. Each case runs on a thread of
//! its own under a time limit and a counting allocator; a reader that
//! panics, does not end, allocates beyond a bound tied to the file's size,
//! or reports an error without the file and byte is a failure, and its
//! input is kept in `target/tmp/fuzz-failures/`. The case counts make
//! about 45 s on an idle 2-core machine (with the CLI's launch and sweep
//! files, about a minute); `DURIAN_FUZZ_SCALE` runs more (see
//! `durian_schema::testing::fuzz` for it and the other variables).

mod alloc;
mod bus;
mod harness;
mod logs;
mod mcap_edit;

#[global_allocator]
static ALLOCATOR: alloc::Counting = alloc::Counting;

#[test]
fn fuzz_mutated_logs() {
    logs::fuzz_mutated("mutated-logs", 60_000, logs::seeds());
}

#[test]
fn fuzz_logs_cut_at_every_record_boundary() {
    logs::cut_at_every_boundary("cut-logs");
}

#[test]
fn the_inputs_that_crashed_the_readers_are_read_safely() {
    logs::run_regressions("regressions");
}

#[test]
fn fuzz_bus_payloads() {
    bus::fuzz_payloads("bus-payloads", 300_000);
}

#[test]
fn fuzz_result_counts() {
    bus::fuzz_result_counts("result-counts", 20_000);
}

#[test]
fn fuzz_frame_records() {
    bus::fuzz_frame_records("frame-records", 60_000);
}

#[test]
fn fuzz_observables_records() {
    bus::fuzz_observables_records("observables-records", 60_000);
}
