//! The simulator's side of the bus: one publisher per service of the run,
//! the lossless ones bounded by a wait limit.

use super::{
    BusError, BytesService, EventService, FrameService, Ipc, ObsService, bytes_service,
    frame_service, ice, node, observables_service, wake_service,
};
use crate::shm::{FrameHeader, ObservablesRecord, Particle, header_of, particle};
use crate::v1::{Frame, Observables, RunEnd, RunInfo};
use iceoryx2::node::{NodeState, NodeView};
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
    pub observables: u64,
    pub previews: u64,
    /// Deliveries given up after `wait_limit` (a stuck or dead subscriber).
    pub gave_up: u64,
    /// Readers that had not taken the end of stream after [`END_WAIT_LIMIT`].
    pub end_not_taken: u64,
}

/// How long the end of stream stays at least, for readers still connecting.
pub const END_LINGER: Duration = Duration::from_millis(200);
/// How long the publisher waits at most for its readers to take the end.
pub const END_WAIT_LIMIT: Duration = Duration::from_secs(60);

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

/// The name of a publishing node (`durian sim --publish`, `durian bus play`).
const SIMULATOR_NODE: &str = "durian-sim";

/// The processes of the other simulator nodes on `service`: those that
/// publish a run under the same id.
fn publishing_processes(service: &FrameService, ours: &Node<Ipc>) -> Vec<u32> {
    let mut pids = Vec::new();
    let _ = service.nodes(|state| {
        if let NodeState::Alive(view) = state {
            let simulator = view
                .details()
                .as_ref()
                .is_some_and(|d| d.name().as_str() == SIMULATOR_NODE);
            if simulator
                && view.id() != ours.id()
                && let Ok(pid) = view.id().pid::<Ipc>()
            {
                pids.push(pid.value() as u32);
            }
        }
        CallbackProgression::Continue
    });
    pids
}

impl BusPublisher {
    pub fn new(run_id: &str, particles: usize, options: PublishOptions) -> Result<Self, BusError> {
        let node = node(SIMULATOR_NODE)?;
        let gave_up = Arc::new(AtomicU64::new(0));
        let frames_service = frame_service(&node, run_id, false)?;
        let preview_service = frame_service(&node, run_id, true)?;
        let obs_service = observables_service(&node, run_id)?;
        let run_service = bytes_service(&node, run_id, "run")?;
        let end_service = bytes_service(&node, run_id, "end")?;
        let wake_service = wake_service(&node, run_id)?;
        let bounded = |limit: Duration, counter: Arc<AtomicU64>| {
            // A receiver that made us wait the whole limit is stuck or dead
            // (killed with -9, it holds its full buffer until the next
            // dead-node cleanup): for as long again, sends to it are given
            // up at once instead of waiting the limit step after step. The
            // mark expires: a live reader that was only slow (a stopped
            // process resumed, a loaded machine) is waited for again once
            // it has had time to catch up, and loses nothing more.
            let stuck = std::sync::Mutex::new(std::collections::HashMap::<u128, Instant>::new());
            move |info: &iceoryx2::port::BackpressureInfo| {
                let mut stuck = stuck.lock().expect("not poisoned");
                let id = info.receiver_port_id;
                let marked = stuck.get(&id).is_some_and(|at| at.elapsed() < limit);
                if !marked && info.elapsed_time >= limit {
                    stuck.insert(id, Instant::now());
                }
                if marked || info.elapsed_time >= limit {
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
            .map_err(|e| match e {
                // A frames service takes one publisher: another live run
                // holds this id.
                iceoryx2::port::publisher::PublisherCreateError::ExceedsMaxSupportedPublishers => {
                    BusError::RunIdInUse {
                        run_id: run_id.to_owned(),
                        holders: publishing_processes(&frames_service, &node),
                    }
                }
                other => ice("frames publisher")(other),
            })?;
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
        let record = ObservablesRecord {
            sequence: self.stats.observables,
            ..ObservablesRecord::from(o)
        };
        self.observables
            .send_copy(record)
            .map_err(ice("send observables"))?;
        self.stats.observables += 1;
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

    /// The explicit end of stream. The publisher then stays until every
    /// lossless reader has taken it (a reader lets go of its subscriptions
    /// once it has returned the end, after every item before it), for at
    /// least [`END_LINGER`] so that a subscriber still connecting gets it
    /// from history, and at most [`END_WAIT_LIMIT`]. A reader a full
    /// buffer behind (seconds of analysis at N = 19840) would otherwise
    /// find the publisher gone and the end with it (iceoryx2 loses a
    /// sample whose publisher left before it was received; seen at every
    /// size in `bus play`). Preview readers are not waited for: they are
    /// lossy by design. Readers left waiting at the limit are counted in
    /// [`PublishStats::end_not_taken`].
    pub fn end(&mut self, end: &RunEnd) -> Result<(), BusError> {
        // What was sent, so that a subscriber can count what it missed.
        let end = RunEnd {
            frames_published: self.stats.frames,
            observables_published: self.stats.observables,
            ..end.clone()
        };
        self.send_bytes("end", &end)?;
        let _ = self.wake.notify();
        let (frames, observables) = (
            self.frames_service.dynamic_config(),
            self._services.1.dynamic_config(),
        );
        let sent = Instant::now();
        loop {
            let _ = self.run.update_connections();
            let _ = self.end.update_connections();
            if sent.elapsed() >= END_LINGER {
                // A killed reader never lets go: its node is cleaned away.
                let _ = self.node.try_cleanup_dead_nodes();
                let waiting = frames.number_of_subscribers() + observables.number_of_subscribers();
                if waiting == 0 {
                    break;
                }
                if sent.elapsed() >= END_WAIT_LIMIT
                    || iceoryx2_bb_posix::signal::SignalHandler::termination_requested()
                {
                    self.stats.end_not_taken = waiting as u64;
                    break;
                }
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        Ok(())
    }
}
