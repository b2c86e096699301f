//! A run's services: their names, the node that opens them and the one
//! definition of each (its payload type and delivery), which every side
//! opens with `open_or_create`, so either side may come first.

use super::{BusError, ice};
use crate::shm::{FrameHeader, ObservablesRecord, Particle};
use iceoryx2::prelude::*;

// Thread-safe ports: the publisher lives in the run loop, which may run on a
// worker of the simulation's thread pool.
pub type Ipc = ipc_threadsafe::Service;

/// Frames a lossless subscriber may have queued before the simulator waits.
pub const FRAME_BUFFER: usize = 8;
/// Observables likewise (one per step: a few hundred steps of slack).
pub const OBSERVABLE_BUFFER: usize = 512;
pub const MAX_SUBSCRIBERS: usize = 16;

/// The name of one of a run's services.
pub fn service_name(run_id: &str, service: &str) -> Result<ServiceName, BusError> {
    let name = format!("durian/{run_id}/{service}");
    ServiceName::new(&name).map_err(ice(format!("service name {name:?}")))
}

/// iceoryx2's own logging is quiet unless `IOX2_LOG_LEVEL` says otherwise.
pub fn quiet_logs() {
    set_log_level_from_env_or(LogLevel::Error);
}

/// A node of this process; stale resources of killed processes are removed
/// first, so a restart under the same names just works.
pub fn node(name: &str) -> Result<Node<Ipc>, BusError> {
    quiet_logs();
    let node = NodeBuilder::new()
        .name(&NodeName::new(name).map_err(ice("node name"))?)
        // durian polls the termination signal itself (see the run loop).
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(ice("create node"))?;
    let _ = node.try_cleanup_dead_nodes();
    Ok(node)
}

pub(crate) type FrameService =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, [Particle], FrameHeader>;
pub(crate) type ObsService =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, ObservablesRecord, ()>;
pub(crate) type BytesService =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, [u8], ()>;
pub(crate) type EventService = iceoryx2::service::port_factory::event::PortFactory<Ipc>;

pub(crate) fn frame_service(
    node: &Node<Ipc>,
    run_id: &str,
    lossy: bool,
) -> Result<FrameService, BusError> {
    let which = if lossy { "preview" } else { "frames" };
    node.service_builder(&service_name(run_id, which)?)
        .publish_subscribe::<[Particle]>()
        .user_header::<FrameHeader>()
        .enable_safe_overflow(lossy)
        .subscriber_max_buffer_size(if lossy { 2 } else { FRAME_BUFFER })
        .subscriber_max_borrowed_samples(2)
        .history_size(0)
        .max_publishers(1)
        .max_subscribers(MAX_SUBSCRIBERS)
        .open_or_create()
        .map_err(ice(format!("service {which}")))
}

pub(crate) fn observables_service(node: &Node<Ipc>, run_id: &str) -> Result<ObsService, BusError> {
    node.service_builder(&service_name(run_id, "observables")?)
        .publish_subscribe::<ObservablesRecord>()
        .enable_safe_overflow(false)
        .subscriber_max_buffer_size(OBSERVABLE_BUFFER)
        .history_size(0)
        .max_publishers(1)
        .max_subscribers(MAX_SUBSCRIBERS)
        .open_or_create()
        .map_err(ice("service observables"))
}

pub(crate) fn bytes_service(
    node: &Node<Ipc>,
    run_id: &str,
    which: &str,
) -> Result<BytesService, BusError> {
    node.service_builder(&service_name(run_id, which)?)
        .publish_subscribe::<[u8]>()
        .enable_safe_overflow(true)
        .history_size(1)
        .subscriber_max_buffer_size(1)
        .max_publishers(1)
        .max_subscribers(MAX_SUBSCRIBERS)
        .open_or_create()
        .map_err(ice(format!("service {which}")))
}

pub(crate) fn wake_service(node: &Node<Ipc>, run_id: &str) -> Result<EventService, BusError> {
    node.service_builder(&service_name(run_id, "wake")?)
        .event()
        .max_listeners(MAX_SUBSCRIBERS * 2)
        .max_notifiers(4)
        .open_or_create()
        .map_err(ice("service wake"))
}
