//! The log reader: streams a durian MCAP log in file (= log time) order,
//! one whole chunk at a time, so a file cut off mid-write yields exactly the
//! messages of its complete chunks and then says that it was truncated.

use super::records::{self, op};
use super::{
    LogError, LogMessage, SCHEMA_END, SCHEMA_FRAME, SCHEMA_OBSERVABLES, SCHEMA_RESULT, SCHEMA_RUN,
    log_time,
};
use crate::v1::{Frame, Observables, Result as AnalysisResult, RunEnd, RunInfo};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use prost::Message;
use std::{
    collections::{HashMap, VecDeque},
    fs::File,
    io::{BufReader, Read},
    path::{Path, PathBuf},
};

/// One message with where it came from.
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    pub topic: String,
    pub log_time: u64,
    pub message: LogMessage,
}

#[derive(Clone, Copy, Debug)]
enum Kind {
    Run,
    Observables,
    Frame,
    Result,
    End,
}

impl Kind {
    fn of_schema(name: &str) -> Option<(Kind, &'static str)> {
        Some(match name {
            SCHEMA_RUN => (Kind::Run, SCHEMA_RUN),
            SCHEMA_OBSERVABLES => (Kind::Observables, SCHEMA_OBSERVABLES),
            SCHEMA_FRAME => (Kind::Frame, SCHEMA_FRAME),
            SCHEMA_RESULT => (Kind::Result, SCHEMA_RESULT),
            SCHEMA_END => (Kind::End, SCHEMA_END),
            _ => return None,
        })
    }
}

struct ChannelInfo {
    topic: String,
    kind: Kind,
    schema: &'static str,
}

/// Reads a durian log. See the module documentation of [`super`] for the layout.
pub struct LogReader {
    path: PathBuf,
    file: BufReader<File>,
    file_len: u64,
    /// End of the last record read whole (the magic counts as read).
    good_bytes: u64,
    reader: LinearReader,
    /// Schema id to (name, encoding).
    schemas: HashMap<u16, (String, String)>,
    channels: HashMap<u16, ChannelInfo>,
    pending: VecDeque<Entry>,
    run_info: Option<RunInfo>,
    metadata_run: Option<std::collections::BTreeMap<String, String>>,
    /// Messages earlier than this strain are skipped (chunks wholly before it
    /// are not even decompressed).
    seek: Option<(f64, u64)>,
    topics: Option<Vec<String>>,
    footer_seen: bool,
    complete: bool,
    truncation: Option<String>,
    finished: bool,
}

impl LogReader {
    /// Opens a log and reads up to its first message, so that a file that is
    /// empty, not MCAP or not durian's is refused here with a clear error.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, LogError> {
        let path = path.as_ref().to_path_buf();
        let io_err = |error| LogError::Io {
            path: path.clone(),
            error,
        };
        let mut file = File::open(&path).map_err(io_err)?;
        let file_len = file.metadata().map_err(io_err)?.len();
        if file_len == 0 {
            return Err(LogError::Empty { path });
        }
        let mut magic = [0u8; 8];
        let got = read_up_to(&mut file, &mut magic).map_err(io_err)?;
        if got < magic.len() || magic != *mcap::MAGIC {
            return Err(LogError::NotMcap { path });
        }
        let file = BufReader::with_capacity(1 << 20, File::open(&path).map_err(io_err)?);
        let limit = usize::try_from(file_len).unwrap_or(usize::MAX);
        let reader = LinearReader::new_with_options(
            LinearReaderOptions::default()
                .with_emit_chunks(true)
                // A damaged length field must not make us allocate more than the file.
                .with_record_length_limit(limit),
        );
        let mut log = Self {
            path,
            file,
            file_len,
            good_bytes: mcap::MAGIC.len() as u64,
            reader,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            pending: VecDeque::new(),
            run_info: None,
            metadata_run: None,
            seek: None,
            topics: None,
            footer_seen: false,
            complete: false,
            truncation: None,
            finished: false,
        };
        log.fill()?;
        if let Some(Entry {
            message: LogMessage::Run(run),
            ..
        }) = log.pending.front()
        {
            log.run_info = Some(run.clone());
        }
        Ok(log)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The run's parameters: the first message of every durian log.
    pub fn run_info(&self) -> Result<&RunInfo, LogError> {
        self.run_info.as_ref().ok_or_else(|| LogError::NoRunInfo {
            path: self.path.clone(),
            read: self.good_bytes,
            why: self
                .truncation
                .as_ref()
                .map(|_| " (the rest is cut off or damaged)")
                .unwrap_or_default(),
        })
    }

    /// The `durian.run` metadata record, once it has been read.
    pub fn run_metadata(&self) -> Option<&std::collections::BTreeMap<String, String>> {
        self.metadata_run.as_ref()
    }

    /// True once the footer has been read: the file was finished properly.
    pub fn is_complete(&self) -> bool {
        self.complete
    }

    /// Why reading stopped early, if it did: the file was cut off or damaged
    /// after its last complete chunk.
    pub fn truncation(&self) -> Option<&str> {
        self.truncation.as_deref()
    }

    /// Skips forward to the first message at or after `strain` (the run info
    /// and the end record are still delivered). Whole chunks before it are
    /// skipped without being decompressed.
    pub fn seek_strain(&mut self, strain: f64) -> Result<(), LogError> {
        let run = self.run_info()?;
        if run.shear_rate <= 0.0 {
            return Err(LogError::Seek {
                path: self.path.clone(),
                strain,
                why: "the run has no shear, so strain does not advance".into(),
            });
        }
        let time = (strain - run.initial_strain) / run.shear_rate;
        // A little slack for rounding: messages are filtered by their strain below.
        let ns = log_time(time).saturating_sub(1_000);
        self.seek = Some((strain, ns));
        let skip = |e: &Entry| skipped_by(Some((strain, ns)), e);
        self.pending.retain(|e| !skip(e));
        Ok(())
    }

    /// Delivers only the messages of these topics (e.g. `[TOPIC_FRAMES]`);
    /// the others are not decoded. The run info is still read for
    /// [`run_info`](Self::run_info).
    pub fn only_topics(&mut self, topics: &[&str]) {
        self.topics = Some(topics.iter().map(|t| t.to_string()).collect());
        let keep = self.topics.clone();
        self.pending
            .retain(|e| keep.as_ref().is_none_or(|t| t.contains(&e.topic)));
    }

    fn wanted(&self, channel_id: u16) -> bool {
        match (&self.topics, self.channels.get(&channel_id)) {
            (Some(topics), Some(c)) => {
                topics.contains(&c.topic)
                    || (self.run_info.is_none() && matches!(c.kind, Kind::Run))
            }
            _ => true,
        }
    }

    /// The next message, `None` at the end of the data (check
    /// [`truncation`](Self::truncation) to learn whether the end was clean).
    pub fn next_entry(&mut self) -> Option<Result<Entry, LogError>> {
        loop {
            if let Some(entry) = self.pending.pop_front() {
                return Some(Ok(entry));
            }
            if self.finished {
                return None;
            }
            if let Err(e) = self.fill() {
                self.finished = true;
                return Some(Err(e));
            }
        }
    }

    /// Reads records until at least one message is pending or the file ends.
    fn fill(&mut self) -> Result<(), LogError> {
        while self.pending.is_empty() && !self.finished {
            let event = match self.reader.next_event() {
                None => {
                    self.finished = true;
                    // The sans-io reader ends cleanly only after the end magic.
                    if self.footer_seen {
                        self.complete = true;
                    } else {
                        self.truncated("the file ends before its footer");
                    }
                    break;
                }
                Some(Err(e)) => {
                    self.finished = true;
                    self.truncated(&e.to_string());
                    break;
                }
                Some(Ok(event)) => event,
            };
            match event {
                LinearReadEvent::ReadRequest(need) => {
                    let buf = self.reader.insert(need);
                    let read = read_up_to(&mut self.file, buf).map_err(|error| LogError::Io {
                        path: self.path.clone(),
                        error,
                    })?;
                    self.reader.notify_read(read);
                }
                LinearReadEvent::Record { data, opcode } => {
                    // Opcode, length, body.
                    let record_len = 1 + 8 + data.len() as u64;
                    let body = data.to_vec();
                    self.record(opcode, &body)?;
                    if !self.finished {
                        self.good_bytes += record_len;
                    }
                }
            }
        }
        Ok(())
    }

    fn truncated(&mut self, why: &str) {
        if self.truncation.is_none() && !self.complete {
            self.truncation = Some(format!(
                "{}: truncated or damaged after byte {} of {} ({why}); read up to its last complete chunk",
                self.path.display(),
                self.good_bytes,
                self.file_len
            ));
        }
    }

    /// Stops at a record that does not parse: the file is damaged from
    /// there (the record at `good_bytes`) on.
    fn damaged(&mut self, what: &str, why: &str) {
        self.finished = true;
        let at = self.good_bytes;
        self.truncated(&format!("{what} at byte {at}: {why}"));
    }

    /// One of the file's own records (see [`records`] for which are read).
    fn record(&mut self, opcode: u8, body: &[u8]) -> Result<(), LogError> {
        let at = self.good_bytes;
        match opcode {
            op::SCHEMA => match records::schema(body) {
                Ok(s) => self.schema(s),
                Err(why) => self.damaged("unreadable schema record", &why),
            },
            op::CHANNEL => match records::channel(body) {
                Ok(c) => self.channel(c, at)?,
                Err(why) => self.damaged("unreadable channel record", &why),
            },
            op::MESSAGE => match records::message(body) {
                Ok(m) if self.wanted(m.channel_id) => {
                    let entry = self.decode(m.channel_id, m.log_time, m.data, at)?;
                    if !skipped_by(self.seek, &entry) {
                        self.pending.push_back(entry);
                    }
                }
                Ok(_) => {}
                Err(why) => self.damaged("unreadable message record", &why),
            },
            op::CHUNK => match records::chunk(body) {
                Ok(chunk) => self.chunk(chunk, at)?,
                Err(why) => self.damaged("unreadable chunk", &why),
            },
            op::METADATA => match records::metadata(body) {
                Ok(m) if m.name == super::METADATA_RUN => self.metadata_run = Some(m.metadata),
                Ok(_) => {}
                Err(why) => self.damaged("unreadable metadata record", &why),
            },
            op::FOOTER => self.footer_seen = true,
            _ => {}
        }
        Ok(())
    }

    fn schema(&mut self, schema: records::Schema) {
        self.schemas.insert(
            schema.id,
            (schema.name.to_owned(), schema.encoding.to_owned()),
        );
    }

    /// A channel of a durian message (else the log is foreign); `at` is
    /// where its record (or the chunk that holds it) starts.
    fn channel(&mut self, channel: records::Channel, at: u64) -> Result<(), LogError> {
        let (schema, encoding) = self
            .schemas
            .get(&channel.schema_id)
            .cloned()
            .unwrap_or_default();
        let known = (encoding == "protobuf" && channel.message_encoding == "protobuf")
            .then(|| Kind::of_schema(&schema))
            .flatten();
        let Some((kind, schema_name)) = known else {
            return Err(LogError::Foreign {
                path: self.path.clone(),
                offset: at,
                topic: channel.topic.to_owned(),
                schema,
                encoding,
            });
        };
        self.channels.insert(
            channel.id,
            ChannelInfo {
                topic: channel.topic.to_owned(),
                kind,
                schema: schema_name,
            },
        );
        Ok(())
    }

    /// Decodes a whole chunk before yielding any of it: a chunk that fails
    /// (bad CRC, corrupt compression, a record that does not fit) counts as
    /// the point of truncation. A chunk wholly before the seek point is
    /// still read for the schemas and channels it declares, but its
    /// messages are not decoded. The first chunk (time 0) holds the run info.
    fn chunk(&mut self, chunk: records::Chunk, at: u64) -> Result<(), LogError> {
        let skip_messages = self
            .seek
            .is_some_and(|(_, ns)| chunk.message_end_time < ns && chunk.message_start_time > 0);
        let content = match records::decompress(&chunk) {
            Ok(c) => c,
            Err(why) => {
                self.damaged("unreadable chunk", &why);
                return Ok(());
            }
        };
        let mut entries = Vec::new();
        for record in records::Records::new(&content) {
            match record.and_then(|(opcode, body)| records::Inner::parse(opcode, body)) {
                Err(why) => {
                    self.damaged("damaged chunk", &why);
                    return Ok(());
                }
                Ok(records::Inner::Schema(schema)) => self.schema(schema),
                Ok(records::Inner::Channel(channel)) => self.channel(channel, at)?,
                Ok(records::Inner::Message(m)) if !skip_messages && self.wanted(m.channel_id) => {
                    let entry = self.decode(m.channel_id, m.log_time, m.data, at)?;
                    if !skipped_by(self.seek, &entry) {
                        entries.push(entry);
                    }
                }
                Ok(_) => {}
            }
        }
        for entry in &entries {
            if let (None, LogMessage::Run(run)) = (&self.run_info, &entry.message) {
                self.run_info = Some(run.clone());
            }
        }
        let topics = &self.topics;
        self.pending.extend(
            entries
                .into_iter()
                .filter(|e| topics.as_ref().is_none_or(|t| t.contains(&e.topic))),
        );
        Ok(())
    }

    /// A message of `channel_id`, from the record (or chunk) at `at`.
    fn decode(
        &self,
        channel_id: u16,
        log_time: u64,
        data: &[u8],
        at: u64,
    ) -> Result<Entry, LogError> {
        let Some(channel) = self.channels.get(&channel_id) else {
            return Err(LogError::Foreign {
                path: self.path.clone(),
                offset: at,
                topic: format!("<channel {channel_id}>"),
                schema: "<undeclared>".into(),
                encoding: String::new(),
            });
        };
        let err = |error| LogError::Decode {
            path: self.path.clone(),
            offset: at,
            topic: channel.topic.clone(),
            schema: channel.schema,
            error,
        };
        let message = match channel.kind {
            Kind::Run => LogMessage::Run(RunInfo::decode(data).map_err(err)?),
            Kind::Observables => LogMessage::Observables(Observables::decode(data).map_err(err)?),
            Kind::Frame => LogMessage::Frame(Frame::decode(data).map_err(err)?),
            Kind::Result => LogMessage::Result(AnalysisResult::decode(data).map_err(err)?),
            Kind::End => LogMessage::End(RunEnd::decode(data).map_err(err)?),
        };
        Ok(Entry {
            topic: channel.topic.clone(),
            log_time,
            message,
        })
    }
}

impl Iterator for LogReader {
    type Item = Result<Entry, LogError>;
    fn next(&mut self) -> Option<Self::Item> {
        self.next_entry()
    }
}

fn skipped_by(seek: Option<(f64, u64)>, entry: &Entry) -> bool {
    let Some((strain, ns)) = seek else {
        return false;
    };
    match &entry.message {
        LogMessage::Run(_) | LogMessage::End(_) => false,
        m => {
            entry.log_time < ns
                || m.strain()
                    .is_some_and(|s| s < strain - 1e-12 * strain.abs().max(1.0))
        }
    }
}

/// `read` until `buf` is full or the file ends (short reads are not EOF).
fn read_up_to(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut filled = 0;
    while filled < buf.len() {
        match r.read(&mut buf[filled..]) {
            Ok(0) => break,
            Ok(n) => filled += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(filled)
}
