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
    /// Items of a lossless stream that this reader did not get (it fell
    /// behind past the simulator's wait limit); delivered before the item
    /// that revealed the gap, or before the end record.
    Gap(Gap),
    End(RunEnd),
}

/// A lossless stream of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Stream {
    Observables,
    Frames,
}

/// `count` consecutive items of `stream` missed between the strain of the
/// last item received before them (`after`) and of the first after them
/// (`before`, or the end record's).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Gap {
    pub stream: Stream,
    pub count: u64,
    pub after: f64,
    pub before: f64,
}

/// The next sequence number a lossless stream should bring, and the strain
/// of the last item it did.
#[derive(Clone, Copy, Debug, Default)]
struct Expect {
    next: u64,
    strain: f64,
}

impl Expect {
    /// Takes item `sequence` at `strain`; the gap before it, if any.
    fn take(&mut self, stream: Stream, sequence: u64, strain: f64) -> Option<Gap> {
        let gap = (sequence > self.next).then(|| Gap {
            stream,
            count: sequence - self.next,
            after: self.strain,
            before: strain,
        });
        self.next = self.next.max(sequence + 1);
        self.strain = strain;
        gap
    }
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

/// Observables a [`LiveSource`] holds beyond those up to its queued frame
/// (the subscriber's own buffer, [`bus::OBSERVABLE_BUFFER`], holds more).
pub const OBSERVABLES_QUEUED: usize = 64;

/// A running simulation on the bus.
pub struct LiveSource {
    run_id: String,
    node: Node<Ipc>,
    info: RunInfo,
    frames: Option<Subscriber<Ipc, [Particle], FrameHeader>>,
    frames_service: Option<bus::FrameService>,
    observables: Option<Subscriber<Ipc, ObservablesRecord, ()>>,
    /// The subscriptions are dropped once the end has been returned: the
    /// publisher waits for that.
    end_sub: Option<Subscriber<Ipc, [u8], ()>>,
    listener: Listener<Ipc>,
    queue_obs: VecDeque<Observables>,
    queue_frames: VecDeque<Frame>,
    gaps: VecDeque<Gap>,
    /// Of the lossless streams (not of the lossy preview).
    expect_obs: Expect,
    expect_frames: Option<Expect>,
    /// Whether the end record's counts have been checked.
    tail_counted: bool,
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
        let start = Expect {
            next: 0,
            strain: info.initial_strain,
        };
        Ok(Self {
            run_id: run_id.into(),
            node,
            info,
            frames,
            frames_service,
            observables,
            end_sub: Some(end_sub),
            listener,
            queue_obs: VecDeque::new(),
            queue_frames: VecDeque::new(),
            gaps: VecDeque::new(),
            expect_obs: start,
            expect_frames: streams.frames.then_some(start),
            tail_counted: false,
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

    /// Moves what the subscribers hold into this reader's queues, but only
    /// as much as the next items need: one frame at a time, the rest left
    /// in the subscriber's shared-memory buffer, so that a reader that
    /// falls behind fills that buffer and the simulator waits for it (the
    /// lossless frames) or overwrites its oldest (the lossy preview), and
    /// this process's memory stays bounded however long the run. Receiving
    /// everything at once would free the buffer at every call: the
    /// simulator would never wait, and the queues would hold the whole
    /// lead it takes over a slow reader (a GB at N = 19840, see
    /// bench/memory). The observables of the queued frame's step and before
    /// were published before it, so they are all received after it; beyond
    /// those, at most [`OBSERVABLES_QUEUED`] wait here. `everything`
    /// (a vanished publisher) takes all that is left at once.
    fn drain(&mut self, everything: bool) -> Result<bool, BusError> {
        let mut got = false;
        if let Some(sub) = &self.frames {
            while self.queue_frames.is_empty() || everything {
                let Some(s) = sub.receive().map_err(bus::ice("receive frame"))? else {
                    break;
                };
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
                if let Some(expect) = &mut self.expect_frames {
                    self.gaps
                        .extend(expect.take(Stream::Frames, header.sequence, frame.strain));
                }
                self.received += 1;
                self.queue_frames.push_back(frame);
                got = true;
            }
        }
        if let Some(sub) = &self.observables {
            let newest_frame = self.queue_frames.back().map(|f| f.step);
            loop {
                let caught_up = newest_frame
                    .is_none_or(|step| self.queue_obs.back().is_some_and(|o| o.step >= step));
                if caught_up && self.queue_obs.len() >= OBSERVABLES_QUEUED && !everything {
                    break;
                }
                let Some(s) = sub.receive().map_err(bus::ice("receive observables"))? else {
                    break;
                };
                let record = s.payload();
                let o = record.checked().map_err(|e| BusError::Malformed {
                    what: "observables",
                    error: e.to_string(),
                })?;
                let gap = self
                    .expect_obs
                    .take(Stream::Observables, record.sequence, o.strain);
                self.gaps.extend(gap);
                self.queue_obs.push_back(o);
                got = true;
            }
        }
        if self.end.is_none()
            && let Some(sub) = &self.end_sub
            && let Some(s) = sub.receive().map_err(bus::ice("receive end"))?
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
        if let Some(gap) = self.gaps.pop_front() {
            return Some(Item::Gap(gap));
        }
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
            if self.drain(false)? {
                self.last_data = Instant::now();
            }
            if let Some(item) = self.pop() {
                return Ok(Some(item));
            }
            if let Some(end) = self.end.take() {
                // Anything published before the end is visible by now.
                self.drain(false)?;
                if let Some(item) = self.pop() {
                    self.end = Some(end);
                    return Ok(Some(item));
                }
                // What the publisher sent beyond what came: missed at the end.
                let mut end = end;
                if !self.tail_counted {
                    self.tail_counted = true;
                    if self.observables.is_some() {
                        let published = end.observables_published;
                        let gap = self
                            .expect_obs
                            .take(Stream::Observables, published, end.strain);
                        self.gaps.extend(gap);
                    }
                    if let Some(expect) = &mut self.expect_frames {
                        self.gaps.extend(expect.take(
                            Stream::Frames,
                            end.frames_published,
                            end.strain,
                        ));
                    }
                    // Transport counts: the end record then reads as the log's.
                    (end.frames_published, end.observables_published) = (0, 0);
                    if let Some(gap) = self.gaps.pop_front() {
                        self.end = Some(end);
                        return Ok(Some(Item::Gap(gap)));
                    }
                }
                self.finished = true;
                // Every item before the end has been taken: the publisher,
                // which waits for its lossless readers, may go.
                (self.frames, self.observables, self.end_sub) = (None, None, None);
                return Ok(Some(Item::End(end)));
            }
            if iceoryx2_bb_posix::signal::SignalHandler::termination_requested() {
                return Err(BusError::Interrupted.into());
            }
            if self.last_data.elapsed() >= self.silence {
                if !self.publisher_alive() {
                    self.drain(true)?;
                    if let Some(item) = self.pop() {
                        return Ok(Some(item));
                    }
                    if self.end.is_some() {
                        continue;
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

#[cfg(test)]
mod tests {
    use super::{Expect, Gap, Stream};

    #[test]
    fn a_jump_in_the_sequence_is_a_gap_of_the_items_between() {
        let mut e = Expect {
            next: 0,
            strain: 0.5,
        };
        assert_eq!(e.take(Stream::Frames, 0, 0.501), None);
        assert_eq!(e.take(Stream::Frames, 1, 0.502), None);
        // Items 2..=6 never came.
        assert_eq!(
            e.take(Stream::Frames, 7, 0.508),
            Some(Gap {
                stream: Stream::Frames,
                count: 5,
                after: 0.502,
                before: 0.508
            })
        );
        assert_eq!(e.take(Stream::Frames, 8, 0.509), None);
        // The end record says 12 were sent: 9, 10, 11 are missing at the end.
        let tail = e.take(Stream::Frames, 12, 0.6).unwrap();
        assert_eq!((tail.count, tail.after, tail.before), (3, 0.509, 0.6));
        // A reader that joined late missed the start.
        let mut late = Expect {
            next: 0,
            strain: 0.0,
        };
        assert_eq!(late.take(Stream::Observables, 40, 0.04).unwrap().count, 40);
    }
}
