//! The log readers fuzzed: real small logs (synthetic runs written by
//! `LogWriter`, in every compression, in many chunks or few, unchunked, a
//! results log, a foreign schema under a durian topic), mutated, and each
//! read through `LogReader` (to its end), `inspect`, `ReplaySource` (to its
//! end) and `LogProgress`.

use crate::harness::{self, Tally, below};
use crate::mcap_edit::{self as edit, Chunk, File, Rec};
use durian_schema::mcap_log::{
    self, Compression, LogMessage, LogProgress, LogReader, LogWriter, TOPIC_FRAMES, WriterOptions,
};
use durian_schema::rng::Rng;
use durian_schema::source::{FrameSource, ReplaySource, Streams};
use durian_schema::testing::SyntheticRun;
use durian_schema::v1;
use prost::Message;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// What a reader may allocate for a file of `len` bytes: a few copies of
/// the file (its largest record read whole and copied, a chunk
/// decompressed, the messages decoded from it) and its 1 MiB read buffer,
/// with some slack.
pub fn bound(len: u64) -> u64 {
    4 * len + (2 << 20)
}

pub struct Seed {
    pub name: &'static str,
    pub bytes: Vec<u8>,
}

fn write_log(path: &Path, messages: &[LogMessage], options: WriterOptions) -> Vec<u8> {
    let mut w = LogWriter::create(path, options).unwrap();
    for m in messages {
        w.send(m.clone()).unwrap();
    }
    w.finish().unwrap();
    std::fs::read(path).unwrap()
}

/// A run's messages with a result of every kind before its end.
fn run_messages(run_id: &str, n: usize, frames: usize) -> Vec<LogMessage> {
    let mut m = SyntheticRun::new(run_id, n, 1e-2, 3).messages(frames);
    let end = m.pop().unwrap();
    m.extend(
        results_of_every_kind(run_id)
            .into_iter()
            .map(LogMessage::Result),
    );
    m.push(end);
    m
}

/// A result of every kind (scalar, histogram, curve, field, table), in that order.
pub fn results_of_every_kind(analyzer: &str) -> Vec<v1::Result> {
    use v1::result::Value;
    let r = |path: &str, value: Value| v1::Result {
        analyzer: analyzer.into(),
        path: path.into(),
        step: 10,
        time: 1.0,
        strain: 0.01,
        value: Some(value),
        ..Default::default()
    };
    vec![
        r(
            "a/scalar",
            Value::Scalar(v1::Scalar {
                value: 1.5,
                error: 0.1,
                label: "s".into(),
                unit: "1".into(),
            }),
        ),
        r(
            "a/histogram",
            Value::Histogram(v1::Histogram {
                edges: vec![1.0, 2.0, 4.0],
                counts: vec![0.5, 0.25],
                log_bins: true,
                samples: 9,
                ..Default::default()
            }),
        ),
        r(
            "a/curve",
            Value::Curve(v1::Curve {
                x: vec![1.0, 2.0, 3.0],
                y: vec![3.0, 2.0, 1.0],
                ..Default::default()
            }),
        ),
        r(
            "a/field",
            Value::Field(v1::Field2D {
                nx: 2,
                ny: 3,
                values: vec![0.0, 1.0, 2.0, 3.0, 4.0, f64::NAN],
                basis: "oblique".into(),
                ..Default::default()
            }),
        ),
        r(
            "a/table",
            Value::Table(v1::Table {
                columns: vec![v1::Column {
                    name: "c".into(),
                    values: vec![1.0, 2.0],
                    text: Vec::new(),
                }],
                rows: 2,
            }),
        ),
    ]
}

/// A log written by the mcap crate itself: durian's schemas and messages
/// with records outside chunks, or a durian topic with a foreign schema.
fn hand_written(path: &Path, chunked: bool, foreign: bool) -> Vec<u8> {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::WriteOptions::new()
        .use_chunks(chunked)
        .chunk_size(Some(2048))
        .create(file)
        .unwrap();
    let fds = durian_schema::FILE_DESCRIPTOR_SET;
    let mut run = SyntheticRun::new("hand", 12, 1e-2, 5);
    let mut msgs = vec![("/durian/run", "durian.v1.RunInfo", run.info.encode_to_vec())];
    for _ in 0..4 {
        let f = run.next_frame().clone();
        msgs.push((
            "/durian/observables",
            "durian.v1.Observables",
            run.observables().encode_to_vec(),
        ));
        msgs.push(("/durian/frames", "durian.v1.Frame", f.encode_to_vec()));
    }
    let mut ids = std::collections::HashMap::new();
    for (i, (topic, schema, data)) in msgs.iter().enumerate() {
        let id = *ids.entry(*topic).or_insert_with(|| {
            let (encoding, schema_data): (&str, &[u8]) = if foreign && *topic == TOPIC_FRAMES {
                ("jsonschema", b"{}")
            } else {
                ("protobuf", fds)
            };
            let s = w.add_schema(schema, encoding, schema_data).unwrap();
            w.add_channel(s, topic, "protobuf", &Default::default())
                .unwrap()
        });
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: id,
                sequence: i as u32,
                log_time: i as u64 * 1000,
                publish_time: i as u64 * 1000,
            },
            data,
        )
        .unwrap();
    }
    w.finish().unwrap();
    drop(w);
    std::fs::read(path).unwrap()
}

pub fn seeds() -> &'static [Seed] {
    static SEEDS: OnceLock<Vec<Seed>> = OnceLock::new();
    SEEDS.get_or_init(|| {
        let dir = harness::scratch("seeds");
        let small = |compression| WriterOptions {
            compression,
            chunk_size: 4096,
            ..Default::default()
        };
        let p = |name: &str| dir.join(format!("{name}.mcap"));
        vec![
            Seed {
                name: "zstd-chunks",
                bytes: write_log(
                    &p("zstd"),
                    &run_messages("z", 32, 16),
                    small(Compression::Zstd),
                ),
            },
            Seed {
                name: "lz4-chunks",
                bytes: write_log(
                    &p("lz4"),
                    &run_messages("l", 16, 10),
                    small(Compression::Lz4),
                ),
            },
            Seed {
                name: "uncompressed-chunks",
                bytes: write_log(
                    &p("none"),
                    &run_messages("n", 8, 6),
                    small(Compression::None),
                ),
            },
            Seed {
                name: "zstd-default",
                bytes: write_log(
                    &p("default"),
                    &run_messages("d", 48, 8),
                    WriterOptions::default(),
                ),
            },
            Seed {
                name: "unchunked",
                bytes: hand_written(&p("unchunked"), false, false),
            },
            Seed {
                name: "foreign-frames",
                bytes: hand_written(&p("foreign"), true, true),
            },
        ]
    })
}

const HUGE: [u64; 9] = [
    u64::MAX,
    u64::MAX - 8,
    u64::MAX - 3,
    1 << 63,
    8_400_000_000_000_000_000,
    (1 << 63) - 9,
    1 << 40,
    1 << 32,
    (1 << 32) - 1,
];

fn huge(rng: &mut Rng, file_len: usize) -> u64 {
    match below(rng, 12) {
        i @ 0..9 => HUGE[i],
        9 => file_len as u64,
        10 => file_len as u64 + 1 + below(rng, 64) as u64,
        _ => rng.next_u64(),
    }
}

fn huge32(rng: &mut Rng) -> u32 {
    [
        u32::MAX,
        u32::MAX - 3,
        1 << 31,
        1 << 24,
        rng.next_u64() as u32,
    ][below(rng, 5)]
}

/// A record list mutated in one of the ways records go wrong (the file's
/// own, or a chunk's inside).
fn mutate_records(rng: &mut Rng, records: &mut Vec<Rec>, file_len: usize, what: &mut Vec<String>) {
    if records.is_empty() {
        return;
    }
    let i = below(rng, records.len());
    match below(rng, 8) {
        0 => {
            let h = huge(rng, file_len);
            records[i].len = Some(h);
            what.push(format!("record {i} (op {:#x}) length {h}", records[i].op));
        }
        1 => {
            let r = records[i].clone();
            let j = below(rng, records.len() + 1);
            records.insert(j, r);
            what.push(format!("record {i} duplicated at {j}"));
        }
        2 => {
            let j = below(rng, records.len());
            records.swap(i, j);
            what.push(format!("records {i} and {j} swapped"));
        }
        3 => {
            records.remove(i);
            what.push(format!("record {i} dropped"));
        }
        4 => {
            // A foreign schema or encoding under a durian topic.
            let Some(k) = records
                .iter()
                .position(|r| r.op == edit::OP_SCHEMA || r.op == edit::OP_CHANNEL)
            else {
                return;
            };
            let b = &records[k].body;
            let id = u16::from_le_bytes([b[0], b[1]]);
            let choice = below(rng, 4);
            records[k] = if records[k].op == edit::OP_SCHEMA {
                let (name, enc) = [
                    ("durian.v1.Frame", "jsonschema"),
                    ("geometry.Pose", "protobuf"),
                    ("durian.v1.Frame", ""),
                    ("durian.v1.RunInfo", "flatbuffer"),
                ][choice];
                edit::schema(id, name, enc, b"{}")
            } else {
                let schema_id = u16::from_le_bytes([b[2], b[3]]);
                let (topic, enc) = [
                    ("/durian/frames", "json"),
                    ("/durian/run", "cbor"),
                    ("/durian/observables", ""),
                    ("/elsewhere", "protobuf"),
                ][choice];
                edit::channel(id, schema_id.wrapping_add((choice == 3) as u16), topic, enc)
            };
            what.push(format!("record {k} made foreign ({choice})"));
        }
        5 => {
            // A huge length inside a body: the first string of a schema,
            // channel, metadata or header record, or a chunk's sizes.
            let r = &mut records[i];
            let at = match r.op {
                edit::OP_SCHEMA => 2,
                edit::OP_CHANNEL => 4 + 4 * below(rng, 2),
                edit::OP_METADATA | edit::OP_HEADER => 0,
                edit::OP_CHUNK => [16, 28, 32][below(rng, 3)],
                edit::OP_MESSAGE => return,
                _ => 0,
            };
            if r.op == edit::OP_CHUNK && at != 28 {
                // Uncompressed size at 16; the compressed size after the name.
                let at = if at == 16 {
                    16
                } else {
                    let clen = edit::u32_at(&r.body, 28).unwrap_or(0) as usize;
                    32 + clen
                };
                let h = huge(rng, file_len);
                if let Some(s) = r.body.get_mut(at..at + 8) {
                    s.copy_from_slice(&h.to_le_bytes());
                }
                what.push(format!("chunk {i} size at {at} = {h}"));
            } else {
                let h = huge32(rng);
                if let Some(s) = r.body.get_mut(at..at + 4) {
                    s.copy_from_slice(&h.to_le_bytes());
                }
                what.push(format!(
                    "record {i} (op {:#x}) string length at {at} = {h}",
                    r.op
                ));
            }
        }
        6 => {
            let r = &mut records[i];
            if !r.body.is_empty() {
                let cut = below(rng, r.body.len());
                r.body.truncate(cut);
                what.push(format!("record {i} body cut at {cut}"));
            }
        }
        _ => {
            let r = &mut records[i];
            let flips = 1 + below(rng, 4);
            for _ in 0..flips {
                if !r.body.is_empty() {
                    let at = below(rng, r.body.len());
                    r.body[at] ^= 1 << below(rng, 8);
                }
            }
            what.push(format!("record {i} body: {flips} bits flipped"));
        }
    }
}

/// One mutation of `bytes`, described in `what`.
fn mutate(rng: &mut Rng, bytes: &mut Vec<u8>, what: &mut Vec<String>) {
    let len = bytes.len();
    match below(rng, 12) {
        0 | 1 => {
            let flips = 1 + below(rng, 16);
            for _ in 0..flips {
                let at = below(rng, len.max(1));
                if let Some(b) = bytes.get_mut(at) {
                    *b ^= 1 << below(rng, 8);
                }
            }
            what.push(format!("{flips} bits flipped"));
        }
        2 => {
            // At a record (chunk) boundary, or a byte either side of one.
            if let Some(f) = File::parse(bytes) {
                let ends = f.record_ends();
                if !ends.is_empty() {
                    let at = (ends[below(rng, ends.len())] + below(rng, 3)).saturating_sub(1);
                    bytes.truncate(at);
                    what.push(format!("cut at {at} (a record boundary)"));
                }
            }
        }
        4 if len >= 2 => {
            let n = 1 + below(rng, 1 + len / 8);
            let (a, b) = (
                below(rng, len.saturating_sub(n) + 1),
                below(rng, len.saturating_sub(n) + 1),
            );
            if a + n <= b || b + n <= a {
                let x = bytes[a..a + n].to_vec();
                let y = bytes[b..b + n].to_vec();
                bytes[a..a + n].copy_from_slice(&y);
                bytes[b..b + n].copy_from_slice(&x);
                what.push(format!("{n} bytes at {a} and {b} swapped"));
            }
        }
        3 | 4 => {
            let at = below(rng, len + 1);
            bytes.truncate(at);
            what.push(format!("cut at {at}"));
        }
        5 => {
            let n = 1 + below(rng, 1 + len / 8);
            let a = below(rng, len.saturating_sub(n) + 1);
            let at = below(rng, len + 1);
            let copy = bytes[a..(a + n).min(len)].to_vec();
            bytes.splice(at..at, copy);
            what.push(format!("{n} bytes at {a} copied to {at}"));
        }
        6 => {
            // Garbage after the magic (or after a record boundary).
            let keep = match File::parse(bytes) {
                Some(f) if below(rng, 2) == 0 && !f.records.is_empty() => {
                    let ends = f.record_ends();
                    ends[below(rng, ends.len())]
                }
                _ => 8.min(len),
            };
            bytes.truncate(keep);
            let n = below(rng, 4096);
            bytes.extend((0..n).map(|_| rng.next_u64() as u8));
            what.push(format!("{n} random bytes after byte {keep}"));
        }
        7..=9 => {
            // The file's own records.
            if let Some(mut f) = File::parse(bytes) {
                mutate_records(rng, &mut f.records, len, what);
                *bytes = f.bytes();
            }
        }
        _ => {
            // A chunk's records, recompressed; its CRC and size made to match
            // (so only the walk of its records can catch the damage) or not.
            let Some(mut f) = File::parse(bytes) else {
                return;
            };
            let chunks: Vec<usize> = (0..f.records.len())
                .filter(|&i| f.records[i].op == edit::OP_CHUNK)
                .collect();
            if chunks.is_empty() {
                return;
            }
            let i = chunks[below(rng, chunks.len())];
            let Some(chunk) = Chunk::parse(&f.records[i].body) else {
                return;
            };
            let Some(content) = chunk.content() else {
                return;
            };
            let (mut inner, tail) = edit::parse_records(&content);
            let mut sub = Vec::new();
            mutate_records(rng, &mut inner, len, &mut sub);
            let mut content = Vec::new();
            edit::write_records(&inner, &mut content);
            content.extend_from_slice(&tail);
            let crc = below(rng, 4) != 0;
            f.records[i].body = chunk.with_content(&content, crc).body();
            what.push(format!(
                "chunk {i} ({}): {}{}",
                chunk.compression,
                sub.join(", "),
                if crc { "" } else { ", stale CRC and size" }
            ));
            *bytes = f.bytes();
        }
    }
}

/// Checks that an error or a truncation note names the file and where in it.
fn named(what: &str, text: &str, file: &str) -> Result<(), String> {
    let whole_file = text.contains("empty") || text.contains("not an MCAP");
    if !text.contains(file) || !(whole_file || text.contains("byte")) {
        return Err(format!(
            "{what}: the message does not name the file and the byte: {text}"
        ));
    }
    Ok(())
}

/// Reads `path` every way there is; the first fault found.
pub fn read_everything(path: &Path, variant: u64) -> Result<(), String> {
    let file = path.file_name().unwrap().to_str().unwrap();
    let len = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    let limit = 64 * len + 64;
    match LogReader::open(path) {
        Err(e) => named("LogReader::open", &e.to_string(), file)?,
        Ok(mut r) => {
            match variant % 3 {
                1 => r.only_topics(&[TOPIC_FRAMES]),
                2 => {
                    let _ = r.seek_strain(0.05);
                }
                _ => {}
            }
            let mut n = 0;
            while let Some(entry) = r.next_entry() {
                n += 1;
                if n > limit {
                    return Err(format!(
                        "LogReader: more than {limit} messages: it does not end"
                    ));
                }
                if let Err(e) = entry {
                    named("LogReader::next_entry", &e.to_string(), file)?;
                }
            }
            if let Some(t) = r.truncation() {
                named("LogReader::truncation", t, file)?;
            }
        }
    }
    match mcap_log::inspect(path) {
        Err(e) => named("inspect", &e.to_string(), file)?,
        Ok(i) => {
            if let Some(t) = &i.truncation {
                named("inspect: truncation", t, file)?;
            }
        }
    }
    match ReplaySource::open(path, Streams::default()) {
        Err(e) => named("ReplaySource::open", &e.to_string(), file)?,
        Ok(mut s) => {
            let mut n = 0;
            loop {
                match s.next_item() {
                    Ok(Some(_)) => {
                        n += 1;
                        if n > limit {
                            return Err(format!(
                                "ReplaySource: more than {limit} items: it does not end"
                            ));
                        }
                    }
                    Ok(None) => break,
                    Err(e) => {
                        named("ReplaySource::next_item", &e.to_string(), file)?;
                        break;
                    }
                }
            }
            if let Some(t) = s.note() {
                named("ReplaySource::note", &t, file)?;
            }
        }
    }
    let _ = LogProgress::new(path).poll();
    Ok(())
}

/// Runs one log case: `bytes` written to `dir`, read every way.
pub fn log_case(
    tally: &mut Tally,
    target: &'static str,
    index: u64,
    what: &str,
    dir: &Path,
    bytes: Vec<u8>,
) {
    let path: PathBuf = dir.join(format!("{target}-{}.mcap", index % 8));
    std::fs::write(&path, &bytes).unwrap();
    let bound = bound(bytes.len() as u64);
    let p = path.clone();
    harness::run_case(
        tally,
        target,
        index,
        what,
        (&bytes, "mcap"),
        bound,
        move || read_everything(&p, index).err(),
    );
}

/// Mutated seeds: `ci` cases (times the scale), each one to three mutations.
pub fn fuzz_mutated(target: &'static str, ci: u64, seeds: &[Seed]) {
    let dir = harness::scratch(target);
    let mut tally = harness::tally();
    for index in harness::cases(target, ci) {
        let mut rng = harness::rng(target, index);
        let seed = &seeds[below(&mut rng, seeds.len())];
        let mut bytes = seed.bytes.clone();
        let mut what = vec![seed.name.to_string()];
        for _ in 0..1 + below(&mut rng, 3) {
            mutate(&mut rng, &mut bytes, &mut what);
        }
        log_case(&mut tally, target, index, &what.join("; "), &dir, bytes);
    }
    let _ = std::fs::remove_dir_all(&dir);
    tally.finish(target);
}

/// Every seed cut at every record boundary (and the byte either side).
pub fn cut_at_every_boundary(target: &'static str) {
    let dir = harness::scratch(target);
    let mut tally = harness::tally();
    let mut index = 0;
    for seed in seeds() {
        let f = File::parse(&seed.bytes).unwrap();
        for end in f.record_ends() {
            for at in [end - 1, end, end + 1] {
                if at <= seed.bytes.len() {
                    let what = format!("{} cut at {at}", seed.name);
                    log_case(
                        &mut tally,
                        target,
                        index,
                        &what,
                        &dir,
                        seed.bytes[..at].to_vec(),
                    );
                    index += 1;
                }
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    tally.finish(target);
}

/// The smallest logs that crashed the readers before they checked every
/// length themselves (mcap 0.26 did not): a record inside a chunk whose
/// length is huge (the chunk's CRC and sizes all correct), in each
/// compression, and a schema whose name claims 4 GB. Each is a few hundred
/// bytes: a header, the run info's schema and channel, the chunk, and the
/// summary-less end of a file.
pub fn regressions() -> Vec<(String, Vec<u8>)> {
    let run = SyntheticRun::new("tiny", 2, 1e-2, 1).info.encode_to_vec();
    let schema = || edit::schema(1, "durian.v1.RunInfo", "protobuf", b"");
    let channel = || edit::channel(1, 1, "/durian/run", "protobuf");
    let message = |len: Option<u64>| {
        let mut m = edit::message(1, 0, &run);
        m.len = len;
        m
    };
    let mut out = Vec::new();
    // mcap's chunk reader reserved 9 + len for a record inside a chunk: an
    // abort on a failed allocation (8.4e18 bytes), `capacity overflow`
    // (len near 2^64), or, where 9 + len wrapped, "attempted to read past
    // end of buffer" and a slice index out of range (uncompressed chunks).
    for compression in ["zstd", "lz4", ""] {
        for len in [
            8_400_000_000_000_000_000,
            u64::MAX - 8,
            u64::MAX - 3,
            16_266_724_260_515_678_453,
        ] {
            let chunk = edit::chunk(compression, &[schema(), channel(), message(Some(len))]);
            out.push((
                format!("a record of {len} bytes in a {compression:?} chunk"),
                edit::file(vec![chunk]),
            ));
        }
    }
    // mcap's record parser reserved a string's declared length (4 GB).
    let mut huge_name = schema();
    huge_name.body[2..6].copy_from_slice(&(u32::MAX - 3).to_le_bytes());
    out.push((
        "a schema whose name claims 4 GB".into(),
        edit::file(vec![huge_name.clone(), channel(), message(None)]),
    ));
    out.push((
        "a schema whose name claims 4 GB, in a chunk".into(),
        edit::file(vec![edit::chunk(
            "zstd",
            &[huge_name, channel(), message(None)],
        )]),
    ));
    // The same logs whole read as a run (so the cases above test the lengths).
    out.push((
        "the tiny log itself".into(),
        edit::file(vec![edit::chunk(
            "zstd",
            &[schema(), channel(), message(None)],
        )]),
    ));
    out
}

pub fn run_regressions(target: &'static str) {
    let dir = harness::scratch(target);
    let mut tally = harness::tally();
    for (index, (what, bytes)) in regressions().into_iter().enumerate() {
        assert!(bytes.len() < 1024, "{what}: {} bytes", bytes.len());
        log_case(&mut tally, target, index as u64, &what, &dir, bytes);
    }
    // The tiny log itself is whole and names its run.
    let path = dir.join("tiny.mcap");
    std::fs::write(&path, &regressions().last().unwrap().1).unwrap();
    let i = mcap_log::inspect(&path).unwrap();
    assert_eq!(i.run_id.as_deref(), Some("tiny"));
    assert!(i.complete, "{:?}", i.truncation);
    let _ = std::fs::remove_dir_all(&dir);
    tally.finish(target);
}
