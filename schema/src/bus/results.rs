//! The analyzers' results on the bus: one lossy service per analyzer and
//! run, its publisher (the analyzer) and its subscribers (the viewer).

use super::{BusError, BytesService, Ipc, MAX_SUBSCRIBERS, ice, node, service_name};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use prost::Message;
use std::time::{Duration, Instant};

/// The results a subscriber that joins late still gets (the last ones: an
/// analyzer that finishes just as a viewer finds it is not missed).
pub const RESULTS_HISTORY: usize = 32;
/// Results a subscriber holds before the oldest are dropped.
pub const RESULTS_BUFFER: usize = 256;

/// The service an analyzer's results go to: `durian/<run_id>/results/<analyzer>`.
/// Lossy (a viewer that falls behind loses the oldest), so an analyzer never
/// waits for its readers; each sample is one protobuf `Result`.
pub fn results_service(
    node: &Node<Ipc>,
    run_id: &str,
    analyzer: &str,
) -> Result<BytesService, BusError> {
    let which = format!("results/{analyzer}");
    node.service_builder(&service_name(run_id, &which)?)
        .publish_subscribe::<[u8]>()
        .enable_safe_overflow(true)
        .history_size(RESULTS_HISTORY)
        .subscriber_max_buffer_size(RESULTS_BUFFER)
        .max_publishers(1)
        .max_subscribers(MAX_SUBSCRIBERS)
        .open_or_create()
        .map_err(ice(format!("service {which}")))
}

/// An analyzer's side of its results service.
pub struct ResultsPublisher {
    _node: Node<Ipc>,
    _service: BytesService,
    publisher: Publisher<Ipc, [u8], ()>,
    encoded: Vec<u8>,
}

impl ResultsPublisher {
    pub fn new(run_id: &str, analyzer: &str) -> Result<Self, BusError> {
        let node = node(&format!("durian-{analyzer}"))?;
        let service = results_service(&node, run_id, analyzer)?;
        let publisher = service
            .publisher_builder()
            .initial_max_slice_len(4096)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(ice("results publisher"))?;
        Ok(Self {
            _node: node,
            _service: service,
            publisher,
            encoded: Vec::new(),
        })
    }

    /// Stays for `time` so that readers take the last results: a reader that
    /// joins now gets the history only when the publisher updates its
    /// connections, so it does that meanwhile.
    pub fn linger(&self, time: std::time::Duration) {
        let until = Instant::now() + time;
        while Instant::now() < until {
            let _ = self.publisher.update_connections();
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    pub fn send(&mut self, result: &crate::v1::Result) -> Result<(), BusError> {
        self.encoded.clear();
        result.encode(&mut self.encoded).expect("Vec grows");
        let sample = self
            .publisher
            .loan_slice_uninit(self.encoded.len())
            .map_err(ice("loan result"))?;
        sample
            .write_from_slice(&self.encoded)
            .send()
            .map_err(ice("send result"))?;
        Ok(())
    }
}

/// A reader of one analyzer's results (the viewer's side).
pub struct ResultsSubscriber {
    _node: Node<Ipc>,
    _service: BytesService,
    subscriber: iceoryx2::port::subscriber::Subscriber<Ipc, [u8], ()>,
}

impl ResultsSubscriber {
    pub fn new(run_id: &str, analyzer: &str) -> Result<Self, BusError> {
        let node = node("durian-results-reader")?;
        let service = results_service(&node, run_id, analyzer)?;
        let subscriber = service
            .subscriber_builder()
            .create()
            .map_err(ice("results subscriber"))?;
        Ok(Self {
            _node: node,
            _service: service,
            subscriber,
        })
    }

    /// How many publishers (the analyzer: 0 once it has gone).
    pub fn publishers(&self) -> usize {
        self._service.dynamic_config().number_of_publishers()
    }

    /// The results received since the last call.
    pub fn drain(&self) -> Result<Vec<crate::v1::Result>, BusError> {
        let mut out = Vec::new();
        while let Some(s) = self.subscriber.receive().map_err(ice("receive result"))? {
            let malformed = |error: String| BusError::Malformed {
                what: "Result",
                error,
            };
            let result =
                crate::v1::Result::decode(s.payload()).map_err(|e| malformed(e.to_string()))?;
            check(&result).map_err(malformed)?;
            out.push(result);
        }
        Ok(out)
    }
}

/// `Ok` if the counts a reader sizes its work by agree with the data: a
/// field's `nx * ny` values, a table's `rows` entries in every column (a
/// viewer loops over them). A result off the bus is checked before it is
/// drawn, so garbage is refused rather than trusted.
pub fn check(result: &crate::v1::Result) -> Result<(), String> {
    use crate::v1::result::Value;
    match &result.value {
        Some(Value::Field(f)) => {
            let cells = u64::from(f.nx) * u64::from(f.ny);
            if cells != f.values.len() as u64 {
                return Err(format!(
                    "{}: a {} x {} field with {} values",
                    result.path,
                    f.nx,
                    f.ny,
                    f.values.len()
                ));
            }
        }
        Some(Value::Table(t)) => {
            if t.columns.is_empty() && t.rows > 0 {
                return Err(format!(
                    "{}: a table of {} rows without columns",
                    result.path, t.rows
                ));
            }
            for c in &t.columns {
                let rows = u64::from(t.rows);
                if c.values.len() as u64 != rows && c.text.len() as u64 != rows {
                    return Err(format!(
                        "{}: column {:?} of a table of {rows} rows has {} values and {} texts",
                        result.path,
                        c.name,
                        c.values.len(),
                        c.text.len()
                    ));
                }
            }
        }
        _ => {}
    }
    Ok(())
}
