//! What the Python package shares with the Rust side, written once here and
//! checked in beside the package as `python/src/durian/contract.json`: the
//! bus's buffer sizes and name capacity (iceoryx2 connects two ports only
//! if their settings agree), the log's topics, the keys the framework adds
//! to every summary and the units of the shared ones, and the analyzers'
//! exit statuses. `durian schema --contract FILE` writes it; a test holds
//! the checked-in copy equal to what this build writes, so a change on the
//! Rust side that the Python side does not follow fails CI.

use durian_analyzers::framework::{EXIT_DEGRADED, EXIT_NO_DATA, SHARED_UNITS, summary};
use durian_schema::{bus, mcap_log, shm};
use serde_json::json;

/// The contract as the checked-in file holds it.
pub fn contract() -> String {
    let units: serde_json::Map<String, serde_json::Value> = SHARED_UNITS
        .iter()
        .map(|(k, v)| ((*k).to_owned(), (*v).into()))
        .collect();
    let value = json!({
        "about": "Written by `durian schema --contract`; do not edit (a test compares it with the Rust side).",
        "bus": {
            "frame_buffer": bus::FRAME_BUFFER,
            "observable_buffer": bus::OBSERVABLE_BUFFER,
            "max_subscribers": bus::MAX_SUBSCRIBERS,
            "results_buffer": bus::RESULTS_BUFFER,
            "results_history": bus::RESULTS_HISTORY,
            "max_name": shm::MAX_NAME,
        },
        "log": {
            "topic_run": mcap_log::TOPIC_RUN,
            "topic_observables": mcap_log::TOPIC_OBSERVABLES,
            "topic_frames": mcap_log::TOPIC_FRAMES,
            "topic_end": mcap_log::TOPIC_END,
            "topic_results": mcap_log::TOPIC_RESULTS_PREFIX,
            "metadata_run": mcap_log::METADATA_RUN,
        },
        "summary": {
            "envelope": summary::ENVELOPE,
            "shared_units": units,
        },
        "exit": {
            "failed": 1,
            "degraded": EXIT_DEGRADED,
            "no_data": EXIT_NO_DATA,
        },
    });
    serde_json::to_string_pretty(&value).expect("the contract serialises") + "\n"
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_python_package_holds_this_build_s_contract() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../python/src/durian/contract.json"
        );
        let checked_in = std::fs::read_to_string(path).unwrap_or_default();
        assert!(
            checked_in == super::contract(),
            "{path} differs from the Rust side: run `durian schema --contract {path}` and commit it"
        );
    }
}
