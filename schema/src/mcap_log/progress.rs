//! How far a log that is still being written has come, read from record
//! headers alone: each poll reads only the records appended since the last
//! one, and of a chunk only its header, which holds the log times it spans.
//! Log time is simulation time, so the end of the last whole chunk, with
//! the run's shear rate from the `durian.run` metadata record (written
//! before any message), is the strain reached. Following a GB log thus
//! costs a few small reads per poll, never a decompression.
//!
//! The writer lets at most its flush interval (1 s) pass before it closes
//! a chunk, so the progress lags the simulator by about that much. A chunk
//! being written has a placeholder header that the writer patches when the
//! chunk is whole; until a header is consistent the poll stops before it.

use super::METADATA_RUN;
use super::records::{self, op};
use std::fs::File;
use std::os::unix::fs::{FileExt, MetadataExt};
use std::path::{Path, PathBuf};

/// The strain a run has reached, and its span.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Progress {
    pub strain: f64,
    /// Where the run started (a continued run does not start at 0).
    pub initial_strain: f64,
    pub target_strain: f64,
}

impl Progress {
    /// The fraction of its own strain the run has done (none without shear).
    pub fn fraction(&self) -> Option<f64> {
        let span = self.target_strain - self.initial_strain;
        (span > 0.0).then(|| ((self.strain - self.initial_strain) / span).clamp(0.0, 1.0))
    }
}

/// The run parameters that turn a log time into a strain.
#[derive(Clone, Copy, Debug)]
struct Span {
    initial_strain: f64,
    shear_rate: f64,
    target_strain: f64,
}

/// Follows one log file; see the module documentation.
pub struct LogProgress {
    path: PathBuf,
    /// The file followed and its inode: a log made anew under the same
    /// name (a run started again) is followed from its start.
    file: Option<(File, u64)>,
    /// Offset of the first record not yet read whole.
    next: u64,
    span: Option<Span>,
    /// The latest log time of a whole chunk.
    reached: Option<u64>,
}

/// Longest metadata record read (the `durian.run` one is a few hundred bytes).
const METADATA_LIMIT: u64 = 1 << 20;

impl LogProgress {
    pub fn new(path: impl Into<PathBuf>) -> Self {
        Self {
            path: path.into(),
            file: None,
            next: 0,
            span: None,
            reached: None,
        }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Reads what was appended since the last call. `None` while the log
    /// does not exist, holds no run parameters or no whole chunk yet, or
    /// is not an MCAP file: the progress is then unknown, not an error.
    pub fn poll(&mut self) -> Option<Progress> {
        // A read that fails (the file vanished or shrank) is retried next poll.
        let _ = self.read_appended();
        let span = self.span?;
        let time = self.reached? as f64 * 1e-9;
        Some(Progress {
            strain: span.initial_strain + span.shear_rate * time,
            initial_strain: span.initial_strain,
            target_strain: span.target_strain,
        })
    }

    fn read_appended(&mut self) -> std::io::Result<()> {
        let meta = std::fs::metadata(&self.path)?;
        let same = self
            .file
            .as_ref()
            .is_some_and(|(_, ino)| *ino == meta.ino());
        if !same || meta.len() < self.next {
            *self = Self::new(std::mem::take(&mut self.path));
            let file = File::open(&self.path)?;
            let mut magic = [0u8; 8];
            if meta.len() < magic.len() as u64 {
                return Ok(());
            }
            file.read_exact_at(&mut magic, 0)?;
            if magic != mcap::MAGIC {
                return Ok(());
            }
            self.file = Some((file, meta.ino()));
            self.next = magic.len() as u64;
        }
        let Some((file, _)) = &self.file else {
            return Ok(());
        };
        let len = meta.len();
        while self.next + 9 <= len {
            let mut head = [0u8; 9];
            file.read_exact_at(&mut head, self.next)?;
            let body_len = u64::from_le_bytes(head[1..].try_into().expect("8 bytes"));
            // A chunk's placeholder length (all ones) overflows: not written yet.
            let Some(end) = (self.next + 9).checked_add(body_len) else {
                break;
            };
            if end > len {
                break;
            }
            let body = self.next + 9;
            match head[0] {
                op::CHUNK => match chunk_end_time(file, body, body_len)? {
                    Some(t) => self.reached = Some(self.reached.map_or(t, |r| r.max(t))),
                    None => break,
                },
                op::METADATA if self.span.is_none() && body_len <= METADATA_LIMIT => {
                    let mut data = vec![0u8; body_len as usize];
                    file.read_exact_at(&mut data, body)?;
                    if let Ok(m) = records::metadata(&data)
                        && m.name == METADATA_RUN
                    {
                        let get = |k: &str| m.metadata.get(k).and_then(|v| v.parse::<f64>().ok());
                        if let (Some(initial_strain), Some(shear_rate), Some(target_strain)) = (
                            get("initial_strain"),
                            get("shear_rate"),
                            get("target_strain"),
                        ) {
                            self.span = Some(Span {
                                initial_strain,
                                shear_rate,
                                target_strain,
                            });
                        }
                    }
                }
                _ => {}
            }
            self.next = end;
        }
        Ok(())
    }
}

/// The end time of the chunk whose body starts at `body`, or `None` while
/// its header is not yet the final one. The body begins: start and end
/// time, uncompressed size (u64 each), CRC (u32), compression (u32 length
/// and name), compressed size (u64), then the compressed records.
fn chunk_end_time(file: &File, body: u64, body_len: u64) -> std::io::Result<Option<u64>> {
    const FIXED: u64 = 8 + 8 + 8 + 4 + 4;
    if body_len < FIXED + 8 {
        return Ok(None);
    }
    let mut fixed = [0u8; FIXED as usize];
    file.read_exact_at(&mut fixed, body)?;
    let u64_at = |b: &[u8], i: usize| u64::from_le_bytes(b[i..i + 8].try_into().expect("8 bytes"));
    let (start, end, uncompressed) = (u64_at(&fixed, 0), u64_at(&fixed, 8), u64_at(&fixed, 16));
    let name_len = u32::from_le_bytes(fixed[28..32].try_into().expect("4 bytes")) as u64;
    if name_len > 64 || body_len < FIXED + name_len + 8 {
        return Ok(None);
    }
    let mut size = [0u8; 8];
    file.read_exact_at(&mut size, body + FIXED + name_len)?;
    let compressed = u64::from_le_bytes(size);
    let whole = uncompressed != u64::MAX
        && end >= start
        && FIXED
            .checked_add(name_len + 8)
            .and_then(|h| h.checked_add(compressed))
            == Some(body_len);
    Ok(whole.then_some(end))
}

#[cfg(test)]
mod tests {
    use super::LogProgress;
    use crate::mcap_log::{LogMessage, LogWriter, WriterOptions};
    use crate::testing::SyntheticRun;

    fn tmp(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("durian-progress-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn a_log_being_written_shows_the_strain_of_its_last_whole_chunk() {
        let path = tmp("growing.mcap");
        let messages = SyntheticRun::new("progress", 50, 1e-2, 1).messages(60);
        let mut progress = LogProgress::new(&path);
        assert_eq!(progress.poll(), None, "no file yet");
        let options = WriterOptions {
            chunk_size: 4096,
            ..Default::default()
        };
        let mut writer = LogWriter::create(&path, options).unwrap();
        let mut seen = Vec::new();
        // Three stretches of the run, each made durable as a paused simulator's would be.
        for part in messages.chunks(messages.len() / 3 + 1) {
            for m in part {
                writer.send(m.clone()).unwrap();
            }
            writer.sync().unwrap();
            let p = progress.poll().expect("the progress of a growing log");
            let last = part.iter().rev().find_map(LogMessage::strain).unwrap();
            assert!(close(p.strain, last), "{} vs {last}", p.strain);
            assert_eq!((p.initial_strain, p.target_strain), (0.0, 1.0));
            seen.push(p.strain);
        }
        assert!(seen.windows(2).all(|w| w[0] < w[1]), "{seen:?}");
        writer.finish().unwrap();
        let end = progress.poll().unwrap();
        let last = messages.iter().rev().find_map(LogMessage::strain).unwrap();
        assert!(close(end.strain, last), "{} vs {last}", end.strain);
        // The synthetic run goes from strain 0 to 1.
        assert!(close(end.fraction().unwrap(), end.strain));
    }

    #[test]
    fn a_cut_log_reads_up_to_its_last_whole_chunk_and_a_new_one_from_its_start() {
        let path = tmp("whole.mcap");
        let messages = SyntheticRun::new("progress", 50, 1e-2, 2).messages(40);
        let options = WriterOptions {
            chunk_size: 4096,
            ..Default::default()
        };
        let mut writer = LogWriter::create(&path, options).unwrap();
        for m in &messages {
            writer.send(m.clone()).unwrap();
        }
        writer.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let full = LogProgress::new(&path).poll().unwrap().strain;
        let cut = tmp("cut.mcap");
        let mut progress = LogProgress::new(&cut);
        let mut previous = 0.0;
        for at in (0..bytes.len()).step_by(211).chain([bytes.len()]) {
            // Appended to as a writer would: the same file, growing.
            std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(&cut)
                .and_then(|mut f| {
                    use std::io::Write;
                    let have = f.metadata()?.len() as usize;
                    f.write_all(&bytes[have..at])
                })
                .unwrap();
            let strain = progress.poll().map_or(0.0, |p| p.strain);
            assert!(strain >= previous && strain <= full, "at {at}");
            previous = strain;
        }
        assert!(close(previous, full));
        // A new log under the same name (a run started again) from its start.
        std::fs::remove_file(&cut).unwrap();
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        let again = progress.poll().map_or(0.0, |p| p.strain);
        assert!(again < full, "{again} of {full}");
        // Not a log at all: unknown, no error.
        let other = tmp("other.txt");
        std::fs::write(&other, b"not an mcap file").unwrap();
        assert_eq!(LogProgress::new(&other).poll(), None);
    }
}
