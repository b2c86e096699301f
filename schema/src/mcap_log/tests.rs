use super::*;
use crate::v1::{self, result::Value};
use std::path::Path;

fn run_info() -> RunInfo {
    RunInfo {
        run_id: "test-run".into(),
        n: 6,
        lx: 4.0,
        ly: 4.0,
        phi: 0.9,
        drag: "mean".into(),
        contact: "harmonic".into(),
        k: 1.0,
        b: 1.0,
        dt: 0.1,
        integrator: "heun".into(),
        shear_rate: 1e-2,
        target_strain: 0.5,
        seed: 7,
        frame_strain: 1e-2,
        radii: vec![0.5, 0.7, 0.5, 0.7, 0.5, 0.7],
        ..Default::default()
    }
}

/// A frame at `step` whose values depend on the step, so that any mix-up shows.
fn frame(step: u64, n: usize) -> Frame {
    let time = step as f64 * 0.1;
    let col = |k: f64| {
        (0..n)
            .map(|i| k * ((i as f64 + 1.0) * (step as f64 + 0.5)).sin())
            .collect::<Vec<_>>()
    };
    Frame {
        run_id: "test-run".into(),
        step,
        time,
        strain: 1e-2 * time,
        tilt: 4.0 * 1e-2 * time,
        lx: 4.0,
        ly: 4.0,
        shear_rate: 1e-2,
        drag: "mean".into(),
        sigma_xy: 1e-3 * (step as f64).cos(),
        x: col(2.0),
        y: col(-2.0),
        vx: col(1e-4),
        vy: col(1e-5),
        ux: col(0.1),
        uy: col(0.2),
        radius: (0..n).map(|i| 0.5 + 0.2 * (i % 2) as f64).collect(),
        ..Default::default()
    }
}

fn observables(step: u64) -> Observables {
    let time = step as f64 * 0.1;
    Observables {
        step,
        time,
        strain: 1e-2 * time,
        sigma_xy: 1e-3 * (step as f64).sin(),
        energy: 1e-4 * step as f64,
        contacts: step,
        ..Default::default()
    }
}

/// A run's worth of messages: run info, then observables every step and a
/// frame every 5 steps, one result, and the end record.
fn messages(steps: u64, n: usize) -> Vec<LogMessage> {
    let mut out = vec![LogMessage::Run(run_info())];
    for step in 0..steps {
        out.push(LogMessage::Observables(observables(step)));
        if step % 5 == 0 {
            out.push(LogMessage::Frame(frame(step, n)));
        }
        if step == steps / 2 {
            out.push(LogMessage::Result(v1::Result {
                analyzer: "rheology".into(),
                path: "rheology/sigma_xy".into(),
                step,
                time: step as f64 * 0.1,
                strain: 1e-3 * step as f64,
                value: Some(Value::Scalar(v1::Scalar {
                    value: 1.5e-3,
                    error: 1e-5,
                    ..Default::default()
                })),
                ..Default::default()
            }));
        }
    }
    out.push(LogMessage::End(RunEnd {
        step: steps,
        time: steps as f64 * 0.1,
        strain: steps as f64 * 1e-3,
        reason: "completed".into(),
        message: String::new(),
        ..Default::default()
    }));
    out
}

fn write_log(path: &Path, messages: &[LogMessage], options: WriterOptions) -> WriterStats {
    let mut writer = LogWriter::create(path, options).unwrap();
    for m in messages {
        writer.send(m.clone()).unwrap();
    }
    writer.finish().unwrap()
}

fn read_all(path: &Path) -> (Vec<LogMessage>, LogReader) {
    let mut reader = LogReader::open(path).unwrap();
    let mut out = Vec::new();
    while let Some(entry) = reader.next_entry() {
        out.push(entry.unwrap().message);
    }
    (out, reader)
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("durian-schema-tests-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn small_chunks() -> WriterOptions {
    WriterOptions {
        chunk_size: 2048,
        ..Default::default()
    }
}

#[test]
fn round_trip_every_compression() {
    let written = messages(200, 40);
    for compression in [Compression::Zstd, Compression::Lz4, Compression::None] {
        let path = tmp(&format!("round-trip-{compression}.mcap"));
        let stats = write_log(
            &path,
            &written,
            WriterOptions {
                compression,
                ..small_chunks()
            },
        );
        assert_eq!(stats.messages, written.len() as u64);
        let (read, reader) = read_all(&path);
        assert_eq!(read, written, "{compression}");
        assert!(reader.is_complete());
        assert_eq!(reader.truncation(), None);
        assert_eq!(reader.run_info().unwrap(), &run_info());
        let meta = reader.run_metadata().expect("durian.run metadata");
        assert_eq!(meta["shear_rate"], "0.01");
        assert_eq!(meta["drag"], "mean");
    }
}

#[test]
fn entries_carry_topics_and_log_time() {
    let path = tmp("topics.mcap");
    write_log(&path, &messages(20, 3), small_chunks());
    let entries: Vec<Entry> = LogReader::open(&path)
        .unwrap()
        .map(|e| e.unwrap())
        .collect();
    assert_eq!(entries[0].topic, TOPIC_RUN);
    assert_eq!(entries[1].topic, TOPIC_OBSERVABLES);
    assert_eq!(entries[2].topic, TOPIC_FRAMES);
    assert!(
        entries
            .iter()
            .any(|e| e.topic == "/durian/results/rheology")
    );
    assert_eq!(entries.last().unwrap().topic, TOPIC_END);
    for e in &entries {
        assert_eq!(e.log_time, log_time(e.message.time()));
    }
    assert!(entries.windows(2).all(|w| w[0].log_time <= w[1].log_time));
}

#[test]
fn truncated_logs_read_up_to_the_last_complete_chunk() {
    let written = messages(300, 30);
    let path = tmp("full.mcap");
    write_log(&path, &written, small_chunks());
    let bytes = std::fs::read(&path).unwrap();
    let cut_path = tmp("cut.mcap");
    let mut previous = 0;
    // Every offset in the first kilobyte, then a spread over the whole file.
    let offsets: Vec<usize> = (8..1024)
        .chain((1024..bytes.len()).step_by(97))
        .chain([bytes.len() - 1])
        .collect();
    for cut in offsets {
        std::fs::write(&cut_path, &bytes[..cut]).unwrap();
        let (read, reader) = read_all(&cut_path);
        assert!(!reader.is_complete());
        let why = reader.truncation().expect("a truncated file says so");
        assert!(
            why.contains("cut.mcap") && why.contains("truncated"),
            "{why}"
        );
        // What is read is a prefix of what was written, and it only grows
        // with the cut offset: whole chunks, never partial ones out of order.
        assert_eq!(read[..], written[..read.len()], "cut at {cut}");
        assert!(read.len() >= previous, "cut at {cut}");
        previous = read.len();
    }
    // A cut inside the summary section loses no message at all.
    assert_eq!(previous, written.len());
}

#[test]
fn a_killed_writer_leaves_a_readable_log() {
    // The flush interval closes chunks while the producer is idle, so what
    // was sent before a pause is on disk even if the file is never finished.
    let path = tmp("killed.mcap");
    let mut writer = LogWriter::create(
        &path,
        WriterOptions {
            flush_interval: std::time::Duration::from_millis(50),
            ..Default::default()
        },
    )
    .unwrap();
    let written = messages(50, 10);
    for m in &written[..written.len() - 1] {
        writer.send(m.clone()).unwrap();
    }
    std::thread::sleep(std::time::Duration::from_millis(400));
    // Simulate kill -9: copy the file as it is now, before the writer finishes.
    let snapshot = tmp("killed-snapshot.mcap");
    std::fs::copy(&path, &snapshot).unwrap();
    drop(writer);
    let (read, reader) = read_all(&snapshot);
    assert!(reader.truncation().is_some());
    // Small messages travel in batches that ship with every frame: all up to
    // the last frame sent is on disk.
    let last_frame = written[..written.len() - 1]
        .iter()
        .rposition(|m| matches!(m, LogMessage::Frame(_)))
        .unwrap();
    assert!(
        read[..] == written[..=last_frame],
        "{} of {} messages on disk",
        read.len(),
        last_frame + 1
    );
}

#[test]
fn empty_random_and_foreign_files_get_clear_errors() {
    let empty = tmp("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let e = LogReader::open(&empty).err().unwrap();
    assert!(matches!(e, LogError::Empty { .. }));
    assert!(e.to_string().contains("empty.mcap"), "{e}");

    let mut state = 0x2545_f491_4f6c_dd1du64;
    let random: Vec<u8> = (0..10_000)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state as u8
        })
        .collect();
    let noise = tmp("noise.mcap");
    std::fs::write(&noise, &random).unwrap();
    let e = LogReader::open(&noise).err().unwrap();
    assert!(matches!(e, LogError::NotMcap { .. }), "{e}");
    assert!(e.to_string().contains("noise.mcap") && e.to_string().contains("not an MCAP"));

    // MCAP magic followed by noise: no panic, nothing read, a truncation note.
    let mut fake = mcap::MAGIC.to_vec();
    fake.extend_from_slice(&random);
    let garbled = tmp("garbled.mcap");
    std::fs::write(&garbled, &fake).unwrap();
    match LogReader::open(&garbled) {
        Ok(mut r) => {
            assert!(r.next_entry().is_none_or(|e| e.is_err()));
            assert!(r.truncation().is_some());
            assert!(r.run_info().is_err());
        }
        Err(e) => assert!(e.to_string().contains("garbled.mcap"), "{e}"),
    }

    let foreign = tmp("foreign.mcap");
    {
        let mut w = mcap::Writer::new(std::io::BufWriter::new(
            std::fs::File::create(&foreign).unwrap(),
        ))
        .unwrap();
        let schema = w.add_schema("geometry.Pose", "jsonschema", b"{}").unwrap();
        let ch = w
            .add_channel(schema, "/pose", "json", &Default::default())
            .unwrap();
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: 1,
                log_time: 1,
                publish_time: 1,
            },
            b"{}",
        )
        .unwrap();
        w.finish().unwrap();
    }
    let e = LogReader::open(&foreign).err().unwrap();
    let text = e.to_string();
    assert!(matches!(e, LogError::Foreign { .. }));
    assert!(
        text.contains("foreign.mcap") && text.contains("geometry.Pose") && text.contains("/pose"),
        "{text}"
    );
}

#[test]
fn seek_to_a_strain_starts_at_the_first_later_message() {
    let written = messages(400, 5);
    let path = tmp("seek.mcap");
    write_log(&path, &written, small_chunks());
    let target = 0.2;
    let mut reader = LogReader::open(&path).unwrap();
    reader.seek_strain(target).unwrap();
    let read: Vec<LogMessage> = reader.map(|e| e.unwrap().message).collect();
    let expected: Vec<LogMessage> = written
        .iter()
        .filter(|m| {
            m.strain().is_none_or(|s| s >= target - 1e-12) || matches!(m, LogMessage::End(_))
        })
        .cloned()
        .collect();
    assert!(matches!(read[0], LogMessage::Run(_)));
    assert_eq!(read, expected);
    let first_frame = read.iter().find_map(|m| match m {
        LogMessage::Frame(f) => Some(f.strain),
        _ => None,
    });
    assert!(first_frame.unwrap() >= target);
}

#[test]
fn frames_are_recycled_by_the_writer() {
    let path = tmp("recycle.mcap");
    let mut writer = LogWriter::create(&path, WriterOptions::default()).unwrap();
    writer.send(LogMessage::Frame(frame(0, 100))).unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
    let spare = loop {
        let f = writer.spare_frame();
        if f.x.capacity() >= 100 || std::time::Instant::now() > deadline {
            break f;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    };
    assert!(
        spare.x.capacity() >= 100,
        "the writer handed the buffers back"
    );
    writer.finish().unwrap();
}

#[test]
fn topic_filter_delivers_only_those_topics() {
    let written = messages(100, 4);
    let path = tmp("filter.mcap");
    write_log(&path, &written, small_chunks());
    let mut reader = LogReader::open(&path).unwrap();
    reader.only_topics(&[TOPIC_FRAMES]);
    let read: Vec<LogMessage> = reader.by_ref().map(|e| e.unwrap().message).collect();
    let expected: Vec<LogMessage> = written
        .iter()
        .filter(|m| matches!(m, LogMessage::Frame(_)))
        .cloned()
        .collect();
    assert_eq!(read, expected);
    assert_eq!(reader.run_info().unwrap(), &run_info());
}

/// Ends of the file's own records (the MCAP magic first, then opcode,
/// length, body).
fn record_ends(bytes: &[u8]) -> Vec<usize> {
    let mut ends = Vec::new();
    let mut at = mcap::MAGIC.len();
    while at + 9 <= bytes.len() {
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        at += 9 + len;
        if at > bytes.len() {
            break;
        }
        ends.push(at);
    }
    ends
}

#[test]
fn a_log_cut_anywhere_past_its_run_info_chunk_names_its_run() {
    // Frames of a real size: the chunk after the run info fills to the 4 MB
    // target, so a 1 MB prefix holds no whole chunk of data.
    let written = crate::testing::SyntheticRun::new("cut-run", 1240, 1e-3, 3).messages(80);
    let path = tmp("first-chunk.mcap");
    write_log(&path, &written, WriterOptions::default());
    let bytes = std::fs::read(&path).unwrap();
    assert!(bytes.len() > 3 << 20, "{} bytes", bytes.len());
    let cut = tmp("first-chunk-cut.mcap");
    let reads = |at: usize| {
        std::fs::write(&cut, &bytes[..at]).unwrap();
        read_all(&cut)
    };
    // The first record boundary where the run is known: the end of the
    // run info's own chunk, within the first few kilobytes.
    let run_chunk_end = record_ends(&bytes)
        .into_iter()
        .find(|&end| reads(end).1.run_info().is_ok())
        .unwrap();
    assert!(
        run_chunk_end < 32 << 10,
        "the run is known from byte {run_chunk_end}"
    );
    for at in [run_chunk_end, run_chunk_end + 1, 1 << 20] {
        let (read, reader) = reads(at);
        assert_eq!(read, written[..1], "cut at {at}: the run info alone");
        assert_eq!(reader.run_info().unwrap().run_id, "cut-run");
        let why = reader.truncation().expect("a cut log says so");
        assert!(why.contains("first-chunk-cut.mcap"), "{why}");
        let seen = inspect(&cut).unwrap();
        assert_eq!(seen.run_id.as_deref(), Some("cut-run"), "cut at {at}");
        assert!(!seen.complete && seen.truncation.is_some());
    }
    // Before it, the run is unknown, and the error says how far it read.
    let (read, reader) = reads(run_chunk_end - 1);
    assert!(read.is_empty());
    let e = reader.run_info().unwrap_err().to_string();
    assert!(
        e.contains("first-chunk-cut.mcap") && e.contains("bytes"),
        "{e}"
    );
}
