//! What goes wrong on the bus.

use std::time::Duration;

#[derive(Debug, thiserror::Error)]
pub enum BusError {
    #[error("iceoryx2: {what}: {error}")]
    Iceoryx { what: String, error: String },
    #[error(
        "no run {run_id:?} appeared on the bus within {waited:?} (is `durian sim --publish` running?)"
    )]
    NoSuchRun { run_id: String, waited: Duration },
    #[error(
        "the publisher of run {run_id:?} vanished (killed?) without an end of stream; {received} frames were received"
    )]
    PublisherGone { run_id: String, received: u64 },
    #[error(
        "run id {run_id:?} is already live on the bus{}: give this run another one with --run-id ID, or stop that run first (`durian bus ls` lists the live runs)",
        holders_text(holders)
    )]
    RunIdInUse { run_id: String, holders: Vec<u32> },
    #[error("malformed {what} on the bus: {error}")]
    Malformed { what: &'static str, error: String },
    #[error("interrupted by a signal")]
    Interrupted,
}

pub(crate) fn ice<E: std::fmt::Debug>(what: impl Into<String>) -> impl FnOnce(E) -> BusError {
    let what = what.into();
    move |e| BusError::Iceoryx {
        what,
        error: format!("{e:?}"),
    }
}

fn holders_text(pids: &[u32]) -> String {
    match pids {
        [] => String::new(),
        [pid] => format!(" (published by process {pid})"),
        _ => format!(
            " (published by processes {})",
            pids.iter()
                .map(u32::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}
