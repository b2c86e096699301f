//! Frame size, protobuf encode/decode throughput, and MCAP write/read
//! throughput and compressed size per compression, on synthetic frames with
//! the statistics of a real run (`durian_schema::testing`).
//!
//!     cargo bench --profile release -p durian-schema --bench log

use durian_schema::mcap_log::{Compression, LogMessage, LogReader, LogWriter, WriterOptions};
use durian_schema::testing::SyntheticRun;
use durian_schema::v1::Frame;
use prost::Message;
use std::time::Instant;

fn main() {
    let dir = std::env::temp_dir().join(format!("durian-log-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    println!(
        "{:>6} {:>6} {:>11} {:>10} {:>10} {:>11} {:>10} {:>12} {:>7}",
        "N",
        "codec",
        "frame B",
        "enc MB/s",
        "dec MB/s",
        "write MB/s",
        "read MB/s",
        "file B/frame",
        "ratio"
    );
    for (n, frames) in [(1240usize, 400usize), (19840, 60)] {
        let mut run = SyntheticRun::new("bench", n, 1e-3, 5);
        // Skip the first frames: their displacements are still zero.
        for _ in 0..20 {
            run.next_frame();
        }
        let batch: Vec<Frame> = (0..frames).map(|_| run.next_frame().clone()).collect();
        let frame_bytes = batch[0].encoded_len();
        let total_mb = (frame_bytes * frames) as f64 / 1e6;

        let t = Instant::now();
        let encoded: Vec<Vec<u8>> = batch.iter().map(|f| f.encode_to_vec()).collect();
        let enc = total_mb / t.elapsed().as_secs_f64();
        let t = Instant::now();
        for e in &encoded {
            std::hint::black_box(Frame::decode(e.as_slice()).unwrap());
        }
        let dec = total_mb / t.elapsed().as_secs_f64();

        for compression in [Compression::Zstd, Compression::Lz4, Compression::None] {
            let path = dir.join(format!("{n}-{compression}.mcap"));
            let t = Instant::now();
            let mut w = LogWriter::create(
                &path,
                WriterOptions {
                    compression,
                    ..Default::default()
                },
            )
            .unwrap();
            w.send(LogMessage::Run(run.info.clone())).unwrap();
            for f in &batch {
                w.send(LogMessage::Frame(f.clone())).unwrap();
            }
            let stats = w.finish().unwrap();
            let write = total_mb / t.elapsed().as_secs_f64();

            let t = Instant::now();
            let read_frames = LogReader::open(&path)
                .unwrap()
                .filter(|e| matches!(e.as_ref().unwrap().message, LogMessage::Frame(_)))
                .count();
            assert_eq!(read_frames, frames);
            let read = total_mb / t.elapsed().as_secs_f64();
            let per_frame = stats.file_bytes as f64 / frames as f64;
            println!(
                "{n:>6} {compression:>6} {frame_bytes:>11} {enc:>10.0} {dec:>10.0} {write:>11.0} {read:>10.0} {per_frame:>12.0} {:>7.3}",
                per_frame / frame_bytes as f64
            );
            std::fs::remove_file(&path).unwrap();
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
