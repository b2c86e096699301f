//! One interface over a run's stream, live or recorded: analyzers and the
//! viewer read [`Item`]s from a [`FrameSource`] and cannot tell a live run
//! ([`LiveSource`], the iceoryx2 bus) from a replayed one ([`ReplaySource`],
//! the MCAP log). Both deliver the run info, then observables and frames in
//! step order (at equal steps the observables first, as the log has them),
//! then the end record.

use crate::bus::{self, BusError, Ipc};
use crate::mcap_log::{LogError, LogMessage, LogReader};
use crate::shm::{FrameHeader, ObservablesRecord, Particle, read_shm};
use crate::v1::{Frame, Observables, RunEnd, RunInfo};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use prost::Message;
use std::collections::VecDeque;
use std::path::Path;
use std::time::{Duration, Instant};

#[derive(Clone, Debug, PartialEq)]
pub enum Item {
    Observables(Observables),
    Frame(Frame),
    End(RunEnd),
}

#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    #[error(transparent)]
    Log(#[from] LogError),
    #[error(transparent)]
    Bus(#[from] BusError),
}

pub trait FrameSource {
    /// The run being read (known before the first item).
    fn run_info(&self) -> &RunInfo;
    /// The next item; `None` after the end record (or at the end of a log
    /// that has none: see [`FrameSource::note`]).
    fn next_item(&mut self) -> Result<Option<Item>, SourceError>;
    /// Anything the consumer should be told at the end (e.g. a truncated log).
    fn note(&self) -> Option<String> {
        None
    }
    /// The run id on the bus this source reads (a replayed run is published
    /// under a new id; its RunInfo keeps the original): results for viewers go there.
    fn bus_run_id(&self) -> String {
        self.run_info().run_id.clone()
    }
}

/// Which streams a consumer wants.
#[derive(Clone, Copy, Debug)]
pub struct Streams {
    pub frames: bool,
    pub observables: bool,
    /// The decimated, lossy preview instead of the lossless frames.
    pub preview: bool,
}

impl Default for Streams {
    fn default() -> Self {
        Self {
            frames: true,
            observables: true,
            preview: false,
        }
    }
}

/// A recorded run.
pub struct ReplaySource {
    reader: LogReader,
    info: RunInfo,
    streams: Streams,
    done: bool,
}

impl ReplaySource {
    pub fn open(path: impl AsRef<Path>, streams: Streams) -> Result<Self, SourceError> {
        let mut reader = LogReader::open(path)?;
        let info = reader.run_info()?.clone();
        let mut topics = vec![crate::mcap_log::TOPIC_END];
        if streams.frames || streams.preview {
            topics.push(crate::mcap_log::TOPIC_FRAMES);
        }
        if streams.observables {
            topics.push(crate::mcap_log::TOPIC_OBSERVABLES);
        }
        reader.only_topics(&topics);
        Ok(Self {
            reader,
            info,
            streams,
            done: false,
        })
    }

    pub fn seek_strain(&mut self, strain: f64) -> Result<(), SourceError> {
        Ok(self.reader.seek_strain(strain)?)
    }
}

impl FrameSource for ReplaySource {
    fn run_info(&self) -> &RunInfo {
        &self.info
    }

    fn next_item(&mut self) -> Result<Option<Item>, SourceError> {
        while !self.done {
            let Some(entry) = self.reader.next_entry() else {
                self.done = true;
                break;
            };
            match entry?.message {
                LogMessage::Observables(o) if self.streams.observables => {
                    return Ok(Some(Item::Observables(o)));
                }
                LogMessage::Frame(f) if self.streams.frames || self.streams.preview => {
                    return Ok(Some(Item::Frame(f)));
                }
                LogMessage::End(e) => {
                    self.done = true;
                    return Ok(Some(Item::End(e)));
                }
                _ => {}
            }
        }
        Ok(None)
    }

    fn note(&self) -> Option<String> {
        self.reader.truncation().map(str::to_owned)
    }
}

/// A running simulation on the bus.
pub struct LiveSource {
    run_id: String,
    node: Node<Ipc>,
    info: RunInfo,
    frames: Option<Subscriber<Ipc, [Particle], FrameHeader>>,
    frames_service: Option<bus::FrameService>,
    observables: Option<Subscriber<Ipc, ObservablesRecord, ()>>,
    end_sub: Subscriber<Ipc, [u8], ()>,
    listener: Listener<Ipc>,
    queue_obs: VecDeque<Observables>,
    queue_frames: VecDeque<Frame>,
    end: Option<RunEnd>,
    finished: bool,
    received: u64,
    /// Frames missing from the sequence (the lossy preview drops them).
    pub dropped: u64,
    next_sequence: u64,
    last_data: Instant,
    /// How long without data before the publisher's liveness is checked.
    pub silence: Duration,
    _keep: Vec<Box<dyn std::any::Any>>,
}

impl LiveSource {
    /// Connects to run `run_id`, waiting up to `wait` for it to appear.
    pub fn connect(run_id: &str, streams: Streams, wait: Duration) -> Result<Self, SourceError> {
        let node = bus::node("durian-reader")?;
        let deadline = Instant::now() + wait;
        // The run service exists once the simulator has started publishing.
        let run_service = loop {
            match node
                .service_builder(&bus::service_name(run_id, "run")?)
                .publish_subscribe::<[u8]>()
                .open()
            {
                Ok(s) => break s,
                Err(_) if Instant::now() < deadline => {
                    if iceoryx2_bb_posix::signal::SignalHandler::termination_requested() {
                        return Err(BusError::Interrupted.into());
                    }
                    std::thread::sleep(Duration::from_millis(20));
                }
                Err(_) => {
                    return Err(BusError::NoSuchRun {
                        run_id: run_id.into(),
                        waited: wait,
                    }
                    .into());
                }
            }
        };
        // The run info first (from history), then the streams, frames last:
        // a simulator that waits for subscribers counts frame subscribers,
        // so once it starts, every stream of this reader is connected.
        let end_service = bus::bytes_service(&node, run_id, "end")?;
        let end_sub = end_service
            .subscriber_builder()
            .create()
            .map_err(bus::ice("end subscriber"))?;
        let wake = bus::wake_service(&node, run_id)?;
        let listener = wake
            .listener_builder()
            .create()
            .map_err(bus::ice("wake listener"))?;
        let run_sub = run_service
            .subscriber_builder()
            .create()
            .map_err(bus::ice("run subscriber"))?;
        // The run info comes from history once the publisher updates its
        // connections (at its next frame, or within half a second).
        let info = loop {
            if let Some(sample) = run_sub.receive().map_err(bus::ice("receive run info"))? {
                break RunInfo::decode(sample.payload()).map_err(|e| BusError::Malformed {
                    what: "RunInfo",
                    error: e.to_string(),
                })?;
            }
            if Instant::now() >= deadline + Duration::from_secs(2) {
                return Err(BusError::NoSuchRun {
                    run_id: run_id.into(),
                    waited: wait,
                }
                .into());
            }
            let _ = listener.timed_wait(|_| {}, Duration::from_millis(20));
        };
        let (observables, obs_service) = if streams.observables {
            let s = bus::observables_service(&node, run_id)?;
            let sub = s
                .subscriber_builder()
                .create()
                .map_err(bus::ice("observables subscriber"))?;
            (Some(sub), Some(s))
        } else {
            (None, None)
        };
        let (frames, frames_service) = if streams.frames || streams.preview {
            let s = bus::frame_service(&node, run_id, streams.preview && !streams.frames)?;
            let sub = s
                .subscriber_builder()
                .create()
                .map_err(bus::ice("frames subscriber"))?;
            (Some(sub), Some(s))
        } else {
            (None, None)
        };
        let mut keep: Vec<Box<dyn std::any::Any>> = vec![
            Box::new(run_service),
            Box::new(end_service),
            Box::new(wake),
            Box::new(run_sub),
        ];
        if let Some(s) = obs_service {
            keep.push(Box::new(s));
        }
        Ok(Self {
            run_id: run_id.into(),
            node,
            info,
            frames,
            frames_service,
            observables,
            end_sub,
            listener,
            queue_obs: VecDeque::new(),
            queue_frames: VecDeque::new(),
            end: None,
            finished: false,
            received: 0,
            dropped: 0,
            next_sequence: 0,
            last_data: Instant::now(),
            silence: Duration::from_millis(500),
            _keep: keep,
        })
    }

    fn drain(&mut self) -> Result<bool, BusError> {
        let mut got = false;
        if let Some(sub) = &self.observables {
            while let Some(s) = sub.receive().map_err(bus::ice("receive observables"))? {
                let o = s.payload().checked().map_err(|e| BusError::Malformed {
                    what: "observables",
                    error: e.to_string(),
                })?;
                self.queue_obs.push_back(o);
                got = true;
            }
        }
        if let Some(sub) = &self.frames {
            while let Some(s) = sub.receive().map_err(bus::ice("receive frame"))? {
                let header = *s.user_header();
                let mut frame = Frame::default();
                read_shm(&header, s.payload(), &mut frame).map_err(|e| BusError::Malformed {
                    what: "frame",
                    error: e.to_string(),
                })?;
                if header.sequence > self.next_sequence {
                    self.dropped += header.sequence - self.next_sequence;
                }
                self.next_sequence = header.sequence + 1;
                self.received += 1;
                self.queue_frames.push_back(frame);
                got = true;
            }
        }
        if self.end.is_none()
            && let Some(s) = self.end_sub.receive().map_err(bus::ice("receive end"))?
        {
            self.end = Some(
                RunEnd::decode(s.payload()).map_err(|e| BusError::Malformed {
                    what: "RunEnd",
                    error: e.to_string(),
                })?,
            );
            got = true;
        }
        Ok(got)
    }

    fn pop(&mut self) -> Option<Item> {
        let take_obs = match (self.queue_obs.front(), self.queue_frames.front()) {
            (Some(o), Some(f)) => o.step <= f.step,
            (Some(_), None) => true,
            (None, Some(_)) => false,
            (None, None) => return None,
        };
        if take_obs {
            self.queue_obs.pop_front().map(Item::Observables)
        } else {
            self.queue_frames.pop_front().map(Item::Frame)
        }
    }

    fn publisher_alive(&self) -> bool {
        let _ = self.node.try_cleanup_dead_nodes();
        match &self.frames_service {
            Some(s) => s.dynamic_config().number_of_publishers() > 0,
            None => true,
        }
    }
}

impl FrameSource for LiveSource {
    fn bus_run_id(&self) -> String {
        self.run_id.clone()
    }

    fn run_info(&self) -> &RunInfo {
        &self.info
    }

    fn next_item(&mut self) -> Result<Option<Item>, SourceError> {
        if self.finished {
            return Ok(None);
        }
        loop {
            if self.drain()? {
                self.last_data = Instant::now();
            }
            if let Some(item) = self.pop() {
                return Ok(Some(item));
            }
            if let Some(end) = self.end.take() {
                // Anything published before the end is visible by now.
                self.drain()?;
                if let Some(item) = self.pop() {
                    self.end = Some(end);
                    return Ok(Some(item));
                }
                self.finished = true;
                return Ok(Some(Item::End(end)));
            }
            if iceoryx2_bb_posix::signal::SignalHandler::termination_requested() {
                return Err(BusError::Interrupted.into());
            }
            if self.last_data.elapsed() >= self.silence {
                if !self.publisher_alive() {
                    self.drain()?;
                    if let Some(item) = self.pop() {
                        return Ok(Some(item));
                    }
                    return Err(BusError::PublisherGone {
                        run_id: self.run_id.clone(),
                        received: self.received,
                    }
                    .into());
                }
                self.last_data = Instant::now();
            }
            let _ = self.listener.timed_wait(|_| {}, Duration::from_millis(50));
        }
    }
}
