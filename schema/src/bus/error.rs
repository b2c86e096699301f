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
