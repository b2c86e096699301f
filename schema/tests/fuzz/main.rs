//! The readers of untrusted bytes fuzzed on stable Rust (`cargo fuzz` needs
//! nightly): deterministic, seeded cases, so CI runs the same ones every
//! time and a failure replays by its name. Each case runs on a thread of
//! its own under a time limit and a counting allocator; a reader that
//! panics, does not end, allocates beyond a bound tied to the file's size,
//! or reports an error without the file and byte is a failure, and its
//! input is kept in `target/tmp/fuzz-failures/`. See `harness` for the
//! environment variables (`DURIAN_FUZZ_SCALE` for a longer run).

mod alloc;
mod bus;
mod harness;
mod logs;
mod mcap_edit;

#[global_allocator]
static ALLOCATOR: alloc::Counting = alloc::Counting;

#[test]
fn fuzz_mutated_logs() {
    logs::fuzz_mutated("mutated-logs", 1500, logs::seeds());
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
    bus::fuzz_payloads("bus-payloads", 20_000);
}

#[test]
fn fuzz_result_counts() {
    bus::fuzz_result_counts("result-counts", 2_000);
}

#[test]
fn fuzz_frame_records() {
    bus::fuzz_frame_records("frame-records", 5_000);
}

#[test]
fn fuzz_observables_records() {
    bus::fuzz_observables_records("observables-records", 5_000);
}
