//! A log's table of contents, for `durian inspect`: read the whole file once
//! and report what is in it and whether it is whole.

use super::{LogError, LogMessage, LogReader};
use crate::v1::{RunEnd, RunInfo};
use std::path::Path;

#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct ChannelSummary {
    pub topic: String,
    pub messages: u64,
    /// Strain of the first and last message that has one.
    pub strain_range: Option<(f64, f64)>,
}

#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct Inspection {
    pub path: String,
    pub bytes: u64,
    /// The footer was read: the writer finished the file.
    pub complete: bool,
    /// Why reading stopped early, for a cut-off or damaged file.
    pub truncation: Option<String>,
    #[serde(skip)]
    pub run: Option<RunInfo>,
    pub run_id: Option<String>,
    #[serde(skip)]
    pub end: Option<RunEnd>,
    /// Why the run stopped ([`RunEnd::reason_text`]), when it recorded its end.
    pub end_reason: Option<String>,
    pub channels: Vec<ChannelSummary>,
    /// Strain covered by the frames (or by any message if there are none).
    pub strain_range: Option<(f64, f64)>,
}

impl Inspection {
    /// The file is whole and its run sheared to its target strain.
    pub fn shear_completed(&self) -> bool {
        self.complete
            && self.end_reason.as_deref() == Some(crate::v1::EndReason::Completed.as_str())
    }
}

pub fn inspect(path: impl AsRef<Path>) -> Result<Inspection, LogError> {
    let path = path.as_ref();
    let mut reader = LogReader::open(path)?;
    let mut out = Inspection {
        path: path.display().to_string(),
        bytes: std::fs::metadata(path).map(|m| m.len()).unwrap_or(0),
        ..Default::default()
    };
    while let Some(entry) = reader.next_entry() {
        let entry = entry?;
        let channel = match out.channels.iter_mut().position(|c| c.topic == entry.topic) {
            Some(i) => &mut out.channels[i],
            None => {
                out.channels.push(ChannelSummary {
                    topic: entry.topic.clone(),
                    ..Default::default()
                });
                out.channels.last_mut().expect("just pushed")
            }
        };
        channel.messages += 1;
        if let Some(s) = entry.message.strain() {
            let r = channel.strain_range.get_or_insert((s, s));
            r.0 = r.0.min(s);
            r.1 = r.1.max(s);
        }
        match entry.message {
            LogMessage::Run(run) => out.run = Some(run),
            LogMessage::End(end) => out.end = Some(end),
            _ => {}
        }
    }
    out.complete = reader.is_complete();
    out.truncation = reader.truncation().map(str::to_owned);
    out.run_id = out.run.as_ref().map(|r| r.run_id.clone());
    out.end_reason = out.end.as_ref().map(|e| e.reason_text().to_owned());
    let frames = out
        .channels
        .iter()
        .find(|c| c.topic == super::TOPIC_FRAMES)
        .and_then(|c| c.strain_range);
    out.strain_range = frames.or_else(|| {
        out.channels
            .iter()
            .filter_map(|c| c.strain_range)
            .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)))
    });
    Ok(out)
}
