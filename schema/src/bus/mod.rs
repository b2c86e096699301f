//! The live bus: a run's frames and scalars over iceoryx2 shared memory.
//!
//! Services of run `ID` (all under `durian/ID/`):
//!
//! | service       | payload                          | delivery                               |
//! |---------------|----------------------------------|----------------------------------------|
//! | `frames`      | `[Particle]` + `FrameHeader`     | lossless: the simulator waits (bounded) |
//! | `observables` | `ObservablesRecord`              | lossless, as frames                    |
//! | `preview`     | `[Particle]` + `FrameHeader`     | decimated, lossy (oldest dropped)      |
//! | `run`         | `RunInfo` (protobuf bytes)       | history 1: late joiners get it         |
//! | `end`         | `RunEnd` (protobuf bytes)        | history 1: the explicit end of stream  |
//! | `wake`        | event                            | notified after frames and the end      |
//! | `results/NAME`| `Result` (protobuf bytes)        | lossy, history [`RESULTS_HISTORY`]     |
//!
//! A subscriber killed while the simulator waits on it releases the
//! simulator after `wait_limit` (default 1 s) and is cleaned away; a
//! simulator that vanishes is noticed by its subscribers within about a
//! second (dead-node cleanup), see [`crate::source::LiveSource`].
//!
//! - [`services`]: the names and the one definition of each service.
//! - [`publisher`]: the simulator's side ([`BusPublisher`]).
//! - [`results`]: the analyzers' results services, both sides.
//! - [`discovery`]: which runs and services are on the bus now.

mod discovery;
mod error;
mod publisher;
mod results;
mod services;

pub use discovery::{port_counts, result_services, runs};
pub use error::BusError;
pub(crate) use error::ice;
pub use publisher::{
    Awaited, BusPublisher, END_LINGER, END_WAIT_LIMIT, PublishOptions, PublishStats,
};
pub use results::{
    RESULTS_BUFFER, RESULTS_HISTORY, ResultsPublisher, ResultsSubscriber, check as check_result,
    results_service,
};
pub(crate) use services::{
    BytesService, EventService, FrameService, ObsService, bytes_service, frame_service,
    observables_service, wake_service,
};
pub use services::{
    FRAME_BUFFER, Ipc, MAX_SUBSCRIBERS, OBSERVABLE_BUFFER, node, quiet_logs, service_name,
};
