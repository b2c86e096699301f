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
//!
//! A subscriber killed while the simulator waits on it releases the
//! simulator after `wait_limit` (default 1 s) and is cleaned away; a
//! simulator that vanishes is noticed by its subscribers within about a
//! second (dead-node cleanup), see [`crate::source::LiveSource`].

use crate::shm::{FrameHeader, ObservablesRecord, Particle, header_of, particle};
use crate::v1::{Frame, Observables, RunEnd, RunInfo};
use iceoryx2::port::BackpressureAction;
use iceoryx2::port::backpressure_strategy::BackpressureStrategy;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use prost::Message;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

// Thread-safe ports: the publisher lives in the run loop, which may run on a
// worker of the simulation's thread pool.
pub type Ipc = ipc_threadsafe::Service;

/// Frames a lossless subscriber may have queued before the simulator waits.
pub const FRAME_BUFFER: usize = 8;
/// Observables likewise (one per step: a few hundred steps of slack).
pub const OBSERVABLE_BUFFER: usize = 512;
pub const MAX_SUBSCRIBERS: usize = 16;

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

/// The subscribers a publisher waits for before the run starts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Awaited {
    /// Lossless frame readers (analyzers).
    pub frames: usize,
    /// Observables readers (every analyzer; plug-ins that take no frames).
    pub observables: usize,
    /// Preview readers (viewers: so that they follow the analyzers' results
    /// from the start; the preview itself never makes anyone wait).
    pub preview: usize,
}

impl Awaited {
    pub fn any(&self) -> bool {
        self.frames + self.observables + self.preview > 0
    }
}

impl std::fmt::Display for Awaited {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} frame, {} observables and {} preview subscriber(s)",
            self.frames, self.observables, self.preview
        )
    }
}

#[derive(Clone, Debug)]
pub struct PublishOptions {
    /// How long a send may wait for a lossless subscriber with a full buffer
    /// before that subscriber's copy is dropped (and it is reported).
    pub wait_limit: Duration,
    /// Every how many frames one goes to the preview feed.
    pub preview_every: u64,
}

impl Default for PublishOptions {
    fn default() -> Self {
        Self {
            wait_limit: Duration::from_secs(1),
            preview_every: 10,
        }
    }
}

/// What a publisher has seen, for reports and benchmarks.
#[derive(Clone, Copy, Debug, Default)]
pub struct PublishStats {
    pub frames: u64,
    pub previews: u64,
    /// Deliveries given up after `wait_limit` (a stuck or dead subscriber).
    pub gave_up: u64,
}

/// The simulator's side of the bus.
pub struct BusPublisher {
    node: Node<Ipc>,
    run_id: String,
    frames_service: FrameService,
    frames: Publisher<Ipc, [Particle], FrameHeader>,
    preview: Publisher<Ipc, [Particle], FrameHeader>,
    observables: Publisher<Ipc, ObservablesRecord, ()>,
    run: Publisher<Ipc, [u8], ()>,
    end: Publisher<Ipc, [u8], ()>,
    wake: Notifier<Ipc>,
    options: PublishOptions,
    gave_up: Arc<AtomicU64>,
    stats: PublishStats,
    encoded: Vec<u8>,
    last_cleanup: Instant,
    _services: (
        FrameService,
        ObsService,
        BytesService,
        BytesService,
        EventService,
    ),
}

impl BusPublisher {
    pub fn new(run_id: &str, particles: usize, options: PublishOptions) -> Result<Self, BusError> {
        let node = node("durian-sim")?;
        let gave_up = Arc::new(AtomicU64::new(0));
        let frames_service = frame_service(&node, run_id, false)?;
        let preview_service = frame_service(&node, run_id, true)?;
        let obs_service = observables_service(&node, run_id)?;
        let run_service = bytes_service(&node, run_id, "run")?;
        let end_service = bytes_service(&node, run_id, "end")?;
        let wake_service = wake_service(&node, run_id)?;
        let bounded = |limit: Duration, counter: Arc<AtomicU64>| {
            // A receiver that once made us wait the whole limit is stuck or
            // dead (killed with -9, it holds its full buffer until the next
            // dead-node cleanup): later sends to it are given up at once
            // instead of waiting the limit again, step after step.
            let stuck = std::sync::Mutex::new(std::collections::HashSet::<u128>::new());
            move |info: &iceoryx2::port::BackpressureInfo| {
                let mut stuck = stuck.lock().expect("not poisoned");
                if stuck.contains(&info.receiver_port_id) || info.elapsed_time >= limit {
                    stuck.insert(info.receiver_port_id);
                    counter.fetch_add(1, Ordering::Relaxed);
                    BackpressureAction::DiscardData
                } else {
                    // Wait without burning the core the subscriber needs.
                    if info.retries > 64 {
                        std::thread::sleep(Duration::from_micros(50));
                    }
                    BackpressureAction::Retry
                }
            }
        };
        let frames = frames_service
            .publisher_builder()
            .initial_max_slice_len(particles)
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .set_backpressure_handler(bounded(options.wait_limit, gave_up.clone()))
            .create()
            .map_err(ice("frames publisher"))?;
        let preview = preview_service
            .publisher_builder()
            .initial_max_slice_len(particles)
            .create()
            .map_err(ice("preview publisher"))?;
        let observables = obs_service
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .set_backpressure_handler(bounded(options.wait_limit, gave_up.clone()))
            .create()
            .map_err(ice("observables publisher"))?;
        let bytes_publisher = |s: &BytesService, what: &str| {
            s.publisher_builder()
                .initial_max_slice_len(4096)
                .allocation_strategy(AllocationStrategy::PowerOfTwo)
                .create()
                .map_err(ice(format!("{what} publisher")))
        };
        let run = bytes_publisher(&run_service, "run")?;
        let end = bytes_publisher(&end_service, "end")?;
        let wake = wake_service
            .notifier_builder()
            .create()
            .map_err(ice("wake notifier"))?;
        Ok(Self {
            node,
            run_id: run_id.to_owned(),
            frames,
            preview,
            observables,
            run,
            end,
            wake,
            options,
            gave_up,
            stats: PublishStats::default(),
            encoded: Vec::new(),
            last_cleanup: Instant::now(),
            frames_service,
            _services: (
                preview_service,
                obs_service,
                run_service,
                end_service,
                wake_service,
            ),
        })
    }

    pub fn run_id(&self) -> &str {
        &self.run_id
    }

    pub fn stats(&self) -> PublishStats {
        PublishStats {
            gave_up: self.gave_up.load(Ordering::Relaxed),
            ..self.stats
        }
    }

    fn send_bytes(&mut self, which: &'static str, message: &impl Message) -> Result<(), BusError> {
        self.encoded.clear();
        message.encode(&mut self.encoded).expect("Vec grows");
        let publisher = if which == "run" { &self.run } else { &self.end };
        let sample = publisher
            .loan_slice_uninit(self.encoded.len())
            .map_err(ice(format!("loan {which}")))?;
        let sample = sample.write_from_slice(&self.encoded);
        sample.send().map_err(ice(format!("send {which}")))?;
        Ok(())
    }

    pub fn run_info(&mut self, info: &RunInfo) -> Result<(), BusError> {
        self.send_bytes("run", info)
    }

    /// Waits until the `awaited` subscribers are there (so that they see
    /// the run from its start), or `timeout` passes.
    pub fn wait_for_subscribers(
        &mut self,
        awaited: &Awaited,
        timeout: Duration,
    ) -> Result<bool, BusError> {
        let deadline = Instant::now() + timeout;
        let (preview, obs) = (
            self._services.0.dynamic_config(),
            self._services.1.dynamic_config(),
        );
        loop {
            let _ = self.run.update_connections();
            if self.frames_service.dynamic_config().number_of_subscribers() >= awaited.frames
                && obs.number_of_subscribers() >= awaited.observables
                && preview.number_of_subscribers() >= awaited.preview
            {
                return Ok(true);
            }
            if Instant::now() >= deadline {
                return Ok(false);
            }
            if iceoryx2_bb_posix::signal::SignalHandler::termination_requested() {
                return Err(BusError::Interrupted);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    pub fn observables(&mut self, o: &Observables) -> Result<(), BusError> {
        self.observables
            .send_copy(ObservablesRecord::from(o))
            .map_err(ice("send observables"))?;
        Ok(())
    }

    pub fn frame(&mut self, frame: &Frame) -> Result<(), BusError> {
        let n = frame.x.len();
        let mut header = header_of(frame).map_err(|e| BusError::Malformed {
            what: "frame",
            error: e.to_string(),
        })?;
        // Straight into the loaned shared memory: no initialisation, no copy.
        let send = |publisher: &Publisher<Ipc, [Particle], FrameHeader>, header: FrameHeader| {
            let mut sample = publisher.loan_slice_uninit(n).map_err(ice("loan frame"))?;
            *sample.user_header_mut() = header;
            let sample = sample.write_from_fn(|i| particle(frame, i));
            sample.send().map_err(ice("send frame"))
        };
        header.sequence = self.stats.frames;
        send(&self.frames, header)?;
        if self
            .stats
            .frames
            .is_multiple_of(self.options.preview_every.max(1))
        {
            header.sequence = self.stats.previews;
            send(&self.preview, header)?;
            self.stats.previews += 1;
        }
        self.stats.frames += 1;
        let _ = self.wake.notify();
        // Late joiners get the run info from history only when the publisher
        // updates its connections; dead subscribers are cleaned away.
        if self.last_cleanup.elapsed() >= Duration::from_millis(500) {
            self.last_cleanup = Instant::now();
            let _ = self.run.update_connections();
            let _ = self.end.update_connections();
            let _ = self.node.try_cleanup_dead_nodes();
        }
        Ok(())
    }

    /// The explicit end of stream; lingers briefly so that subscribers that
    /// are just connecting still get it from history.
    pub fn end(&mut self, end: &RunEnd) -> Result<(), BusError> {
        self.send_bytes("end", end)?;
        let _ = self.wake.notify();
        let until = Instant::now() + Duration::from_millis(200);
        while Instant::now() < until {
            let _ = self.run.update_connections();
            let _ = self.end.update_connections();
            std::thread::sleep(Duration::from_millis(20));
        }
        Ok(())
    }
}

/// Publishers and subscribers of one of a run's publish-subscribe services
/// (`None` for the event service or one that is gone).
pub fn port_counts(node: &Node<Ipc>, run_id: &str, service: &str) -> Option<(usize, usize)> {
    let name = service_name(run_id, service).ok()?;
    let counts = |c: &iceoryx2::service::dynamic_config::publish_subscribe::DynamicConfig<_>| {
        (c.number_of_publishers(), c.number_of_subscribers())
    };
    match service {
        "frames" | "preview" => node
            .service_builder(&name)
            .publish_subscribe::<[Particle]>()
            .user_header::<FrameHeader>()
            .open()
            .ok()
            .map(|s| counts(s.dynamic_config())),
        "observables" => node
            .service_builder(&name)
            .publish_subscribe::<ObservablesRecord>()
            .open()
            .ok()
            .map(|s| counts(s.dynamic_config())),
        s if s == "run" || s == "end" || s.starts_with("results/") => node
            .service_builder(&name)
            .publish_subscribe::<[u8]>()
            .open()
            .ok()
            .map(|s| counts(s.dynamic_config())),
        _ => None,
    }
}

/// Every durian run on the bus with its services (`frames`, `results/NAME`, ...).
pub fn runs() -> Result<std::collections::BTreeMap<String, Vec<String>>, BusError> {
    quiet_logs();
    let mut runs: std::collections::BTreeMap<String, Vec<String>> = Default::default();
    Ipc::list(iceoryx2::config::Config::global_config(), |service| {
        let name = service.static_details.name().to_string();
        if let Some(rest) = name.strip_prefix("durian/") {
            // Run ids have no '/', service names may (results/NAME).
            if let Some((run, svc)) = rest.split_once('/') {
                runs.entry(run.to_owned()).or_default().push(svc.to_owned());
            }
        }
        CallbackProgression::Continue
    })
    .map_err(ice("list services"))?;
    for services in runs.values_mut() {
        services.sort();
    }
    Ok(runs)
}

/// The analyzers publishing results for run `run_id` now.
pub fn result_services(run_id: &str) -> Result<Vec<String>, BusError> {
    Ok(runs()?
        .remove(run_id)
        .unwrap_or_default()
        .into_iter()
        .filter_map(|s| s.strip_prefix("results/").map(str::to_owned))
        .collect())
}

/// The results a subscriber that joins late still gets (the last ones: an
/// analyzer that finishes just as a viewer finds it is not missed).
pub const RESULTS_HISTORY: usize = 32;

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
        .subscriber_max_buffer_size(256)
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
            out.push(
                crate::v1::Result::decode(s.payload()).map_err(|e| BusError::Malformed {
                    what: "Result",
                    error: e.to_string(),
                })?,
            );
        }
        Ok(out)
    }
}
