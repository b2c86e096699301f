//! A finished run's log without its frames: what a study keeps of a run
//! once its analyses are done (a frame of 19840 disks is 1.1 MB; the run
//! info, every observables record and the end record are a few MB).

use super::{LogError, LogMessage, LogReader, LogWriter, WriterOptions};
use std::path::Path;

/// Rewrites the complete log at `path` without its frames, in place (a new
/// file renamed over the old, so a crash leaves one or the other whole).
/// Returns the number of frames dropped. A log that is cut or damaged is
/// refused and left as it is.
pub fn drop_frames(path: &Path) -> Result<u64, LogError> {
    let mut reader = LogReader::open(path)?;
    let thin = path.with_extension("mcap.thin");
    let mut writer = LogWriter::create(&thin, WriterOptions::default())?;
    let mut dropped = 0;
    for entry in reader.by_ref() {
        match entry?.message {
            LogMessage::Frame(_) => dropped += 1,
            message => writer.send(message)?,
        }
    }
    if !reader.is_complete() {
        drop(writer);
        let _ = std::fs::remove_file(&thin);
        return Err(LogError::Incomplete {
            path: path.to_path_buf(),
            why: reader
                .truncation()
                .map(str::to_owned)
                .unwrap_or_else(|| "no summary".into())
                + "; its frames are kept",
        });
    }
    writer.finish()?;
    std::fs::rename(&thin, path).map_err(|error| LogError::Io {
        path: path.to_path_buf(),
        error,
    })?;
    Ok(dropped)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::SyntheticRun;

    fn messages(path: &Path) -> Vec<LogMessage> {
        LogReader::open(path)
            .unwrap()
            .map(|e| e.unwrap().message)
            .collect()
    }

    #[test]
    fn a_thinned_log_holds_every_message_but_the_frames() {
        let dir = std::env::temp_dir().join(format!("durian-thin-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("frames.mcap");
        let written = SyntheticRun::new("thin", 50, 1e-2, 3).messages(40);
        let mut writer = LogWriter::create(&path, WriterOptions::default()).unwrap();
        for m in &written {
            writer.send(m.clone()).unwrap();
        }
        writer.finish().unwrap();
        let frames = written
            .iter()
            .filter(|m| matches!(m, LogMessage::Frame(_)))
            .count() as u64;
        assert!(frames > 0);
        assert_eq!(drop_frames(&path).unwrap(), frames);
        let kept: Vec<LogMessage> = written
            .into_iter()
            .filter(|m| !matches!(m, LogMessage::Frame(_)))
            .collect();
        assert_eq!(messages(&path), kept);
        let seen = super::super::inspect(&path).unwrap();
        assert!(seen.complete && seen.run_id.as_deref() == Some("thin"));

        // A cut log keeps its frames and is left as it was.
        let bytes = std::fs::read(dir.join("frames.mcap")).unwrap();
        let cut = dir.join("cut.mcap");
        std::fs::write(&cut, &bytes[..bytes.len() - 100]).unwrap();
        assert!(drop_frames(&cut).is_err());
        assert_eq!(std::fs::read(&cut).unwrap(), &bytes[..bytes.len() - 100]);
        assert!(!dir.join("cut.mcap.thin").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
