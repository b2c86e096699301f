//! The log writer: encoding, compression and I/O happen on a thread of their
//! own, so the simulator's loop only moves a message into a queue.

use super::{Compression, LogError, LogMessage, METADATA_RUN, log_time, run_metadata};
use crate::{FILE_DESCRIPTOR_SET, v1::Frame};
use prost::Message;
use std::{
    collections::{BTreeMap, HashMap},
    fs::File,
    io::BufWriter,
    path::{Path, PathBuf},
    sync::mpsc::{self, Receiver, RecvTimeoutError, SyncSender},
    thread::JoinHandle,
    time::{Duration, Instant},
};

/// What the producer asks of the writer thread (`None` on the channel: finish).
enum Command {
    Write(Vec<LogMessage>),
    /// Close the open chunk and hand everything to the OS, then answer.
    Sync(SyncSender<()>),
}

/// Most small messages shipped to the writer thread at once.
pub const BATCH: usize = 64;

#[derive(Clone, Debug)]
pub struct WriterOptions {
    pub compression: Compression,
    /// Target uncompressed chunk size in bytes.
    pub chunk_size: u64,
    /// An open chunk is closed (and so made durable) at least this often, so
    /// a killed process loses at most this much of its log.
    pub flush_interval: Duration,
    /// Messages that may wait in the queue before `send` blocks.
    pub queue: usize,
    /// Compressor level (zstd 1-19, lz4 0-16; 0 is the library default).
    /// Frames are mostly f64 mantissas that barely compress, so the fastest
    /// level loses almost nothing (see the notes of `cargo bench --bench log`).
    pub compression_level: u32,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            compression: Compression::Zstd,
            chunk_size: 4 << 20,
            flush_interval: Duration::from_secs(1),
            queue: 32,
            compression_level: 1,
        }
    }
}

/// What the writer did, returned by [`LogWriter::finish`].
#[derive(Clone, Debug, Default)]
pub struct WriterStats {
    pub messages: u64,
    /// Bytes of encoded protobuf handed to the MCAP writer.
    pub encoded_bytes: u64,
    /// Size of the finished file.
    pub file_bytes: u64,
    /// Time the writer thread spent encoding, compressing and writing.
    pub busy: Duration,
}

/// Writes a durian MCAP log from a background thread.
///
/// Dropping it without [`finish`](Self::finish) still finishes the file (the
/// thread sees the queue close), so an early return cannot leave a log
/// without its summary.
pub struct LogWriter {
    path: PathBuf,
    /// Messages are shipped to the writer thread in batches: one wake-up of
    /// that thread per batch, not per message (observables come every step).
    batch: Vec<LogMessage>,
    tx: Option<SyncSender<Option<Command>>>,
    spare_frames: Receiver<Frame>,
    thread: Option<JoinHandle<Result<WriterStats, LogError>>>,
}

impl LogWriter {
    pub fn create(path: impl AsRef<Path>, options: WriterOptions) -> Result<Self, LogError> {
        let path = path.as_ref().to_path_buf();
        let file = File::create(&path).map_err(|error| LogError::Io {
            path: path.clone(),
            error,
        })?;
        let (tx, rx) = mpsc::sync_channel(options.queue.max(1));
        let (spare_tx, spare_frames) = mpsc::sync_channel(options.queue.max(1) + 2);
        let thread_path = path.clone();
        let thread = std::thread::Builder::new()
            .name("durian-log".into())
            .spawn(move || write_loop(&thread_path, file, options, rx, spare_tx))
            .map_err(|error| LogError::Io {
                path: path.clone(),
                error,
            })?;
        Ok(Self {
            path,
            batch: Vec::with_capacity(BATCH),
            tx: Some(tx),
            spare_frames,
            thread: Some(thread),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Queues a message. Blocks only when the queue is full, i.e. when the
    /// disk or the compressor cannot keep up. Small messages wait for a batch
    /// (at most [`BATCH`] of them); frames and run records go at once.
    pub fn send(&mut self, message: LogMessage) -> Result<(), LogError> {
        let urgent = !matches!(message, LogMessage::Observables(_) | LogMessage::Result(_));
        self.batch.push(message);
        if urgent || self.batch.len() >= BATCH {
            self.ship()?;
        }
        Ok(())
    }

    fn ship(&mut self) -> Result<(), LogError> {
        if self.batch.is_empty() {
            return Ok(());
        }
        let batch = std::mem::replace(&mut self.batch, Vec::with_capacity(BATCH));
        let tx = self.tx.as_ref().expect("send after finish");
        if tx.send(Some(Command::Write(batch))).is_err() {
            return Err(self.stopped());
        }
        Ok(())
    }

    /// The writer thread stopped early: its result says why.
    fn stopped(&mut self) -> LogError {
        self.join()
            .err()
            .unwrap_or_else(|| LogError::WriterStopped {
                path: self.path.clone(),
                why: "the writer thread exited".into(),
            })
    }

    /// Returns once everything sent so far is in the file as whole chunks
    /// (handed to the OS, so it survives a kill of this process): called
    /// before a checkpoint, so that a resumed run finds all it needs.
    pub fn sync(&mut self) -> Result<(), LogError> {
        self.ship()?;
        let (ack_tx, ack_rx) = mpsc::sync_channel(1);
        let tx = self.tx.as_ref().expect("sync after finish");
        if tx.send(Some(Command::Sync(ack_tx))).is_err() || ack_rx.recv().is_err() {
            return Err(self.stopped());
        }
        Ok(())
    }

    /// A frame whose column buffers can be reused (one the writer has
    /// finished with), so a steady producer does not allocate per frame.
    pub fn spare_frame(&self) -> Frame {
        self.spare_frames.try_recv().unwrap_or_default()
    }

    /// Writes the remaining messages, the summary and the footer.
    pub fn finish(mut self) -> Result<WriterStats, LogError> {
        self.ship()?;
        if let Some(tx) = self.tx.take() {
            let _ = tx.send(None);
        }
        self.join()
    }

    fn join(&mut self) -> Result<WriterStats, LogError> {
        self.tx = None;
        match self.thread.take() {
            Some(handle) => handle.join().unwrap_or_else(|_| {
                Err(LogError::WriterStopped {
                    path: self.path.clone(),
                    why: "the writer thread panicked".into(),
                })
            }),
            None => Err(LogError::WriterStopped {
                path: self.path.clone(),
                why: "already finished".into(),
            }),
        }
    }
}

impl Drop for LogWriter {
    fn drop(&mut self) {
        if self.tx.is_some() {
            let _ = self.ship();
        }
        if self.thread.is_some()
            && let Err(e) = self.join()
        {
            eprintln!("durian: {e}");
        }
    }
}

struct Channels {
    schemas: HashMap<&'static str, u16>,
    by_topic: HashMap<String, u16>,
    sequence: u32,
}

impl Channels {
    fn id<W: std::io::Write + std::io::Seek>(
        &mut self,
        writer: &mut mcap::Writer<W>,
        message: &LogMessage,
    ) -> mcap::McapResult<u16> {
        let topic = message.topic();
        if let Some(&id) = self.by_topic.get(&topic) {
            return Ok(id);
        }
        let schema_name = message.schema_name();
        let schema = match self.schemas.get(schema_name) {
            Some(&id) => id,
            None => {
                let id = writer.add_schema(schema_name, "protobuf", FILE_DESCRIPTOR_SET)?;
                self.schemas.insert(schema_name, id);
                id
            }
        };
        let id = writer.add_channel(schema, &topic, "protobuf", &BTreeMap::new())?;
        self.by_topic.insert(topic, id);
        Ok(id)
    }
}

fn write_loop(
    path: &Path,
    file: File,
    options: WriterOptions,
    rx: Receiver<Option<Command>>,
    spare_tx: SyncSender<Frame>,
) -> Result<WriterStats, LogError> {
    let mcap_err = |error| LogError::Mcap {
        path: path.to_path_buf(),
        error,
    };
    let compression = match options.compression {
        Compression::Zstd => Some(mcap::Compression::Zstd),
        Compression::Lz4 => Some(mcap::Compression::Lz4),
        Compression::None => None,
    };
    let mut writer = mcap::WriteOptions::new()
        .compression(compression)
        .chunk_size(Some(options.chunk_size))
        .compression_level(options.compression_level)
        // One compressor thread: the simulator needs the other cores.
        .compression_threads(0)
        .library(format!("durian {}", crate::software_version()))
        .create(BufWriter::with_capacity(1 << 20, file))
        .map_err(mcap_err)?;
    let mut channels = Channels {
        schemas: HashMap::new(),
        by_topic: HashMap::new(),
        sequence: 0,
    };
    let mut stats = WriterStats::default();
    let mut buf = Vec::new();
    let mut last_flush = Instant::now();
    let mut dirty = false;
    loop {
        // `None` (or a dropped LogWriter) asks to finish the file.
        let command = match rx.recv_timeout(options.flush_interval) {
            Ok(c) => c,
            Err(RecvTimeoutError::Timeout) => {
                if dirty {
                    writer.flush().map_err(mcap_err)?;
                    dirty = false;
                    last_flush = Instant::now();
                }
                continue;
            }
            Err(RecvTimeoutError::Disconnected) => None,
        };
        let batch = match command {
            None => break,
            Some(Command::Write(batch)) => batch,
            Some(Command::Sync(ack)) => {
                writer.flush().map_err(mcap_err)?;
                dirty = false;
                last_flush = Instant::now();
                let _ = ack.send(());
                continue;
            }
        };
        for message in batch {
            let start = Instant::now();
            let channel_id = channels.id(&mut writer, &message).map_err(mcap_err)?;
            buf.clear();
            match &message {
                LogMessage::Run(m) => {
                    writer
                        .write_metadata(&mcap::records::Metadata {
                            name: METADATA_RUN.into(),
                            metadata: run_metadata(m),
                        })
                        .map_err(mcap_err)?;
                    m.encode(&mut buf)
                }
                LogMessage::Observables(m) => m.encode(&mut buf),
                LogMessage::Frame(m) => m.encode(&mut buf),
                LogMessage::Result(m) => m.encode(&mut buf),
                LogMessage::End(m) => m.encode(&mut buf),
            }
            .expect("a Vec grows as needed");
            let time = log_time(message.time());
            channels.sequence = channels.sequence.wrapping_add(1);
            writer
                .write_to_known_channel(
                    &mcap::records::MessageHeader {
                        channel_id,
                        sequence: channels.sequence,
                        log_time: time,
                        publish_time: time,
                    },
                    &buf,
                )
                .map_err(mcap_err)?;
            stats.messages += 1;
            stats.encoded_bytes += buf.len() as u64;
            // The run info closes a chunk of its own: any prefix of the log
            // past it (a run killed in its first second, a file cut at 1 MB)
            // still says which run it is.
            let run_info = matches!(message, LogMessage::Run(_));
            if let LogMessage::Frame(frame) = message {
                // Hand the buffers back; if the producer has enough spares, drop them.
                let _ = spare_tx.try_send(frame);
            }
            dirty = true;
            if run_info || last_flush.elapsed() >= options.flush_interval {
                writer.flush().map_err(mcap_err)?;
                dirty = false;
                last_flush = Instant::now();
            }
            stats.busy += start.elapsed();
        }
    }
    let start = Instant::now();
    writer.finish().map_err(mcap_err)?;
    let file = writer.into_inner();
    let file = file.into_inner().map_err(|e| LogError::Io {
        path: path.to_path_buf(),
        error: e.into_error(),
    })?;
    file.sync_all().map_err(|error| LogError::Io {
        path: path.to_path_buf(),
        error,
    })?;
    stats.file_bytes = file.metadata().map(|m| m.len()).unwrap_or(0);
    stats.busy += start.elapsed();
    Ok(stats)
}
