//! What a run cost: the simulator's work, from the log's end record, and
//! the wall time of its whole pipeline (packing, shear and analyses), which
//! the sweep's pool records in the run directory as it goes, one line per
//! sitting, so that a run resumed over several sittings (or killed in one)
//! still adds up.

use durian_schema::choices::Integrator;
use durian_schema::mcap_log::{LogMessage, LogReader, TOPIC_END};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The pool's record of a run's sittings in its directory: one line
/// `START_UNIX_SECONDS WALL_SECONDS` per sitting.
pub const SITTINGS: &str = "sittings.txt";

/// A run's cost, kept in its digest.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Cost {
    /// The integrator and simulator threads of the run (its RunInfo).
    pub integrator: String,
    pub threads: u32,
    /// Strain sheared, steps, and (adaptive integrators) force evaluations
    /// and pair drag's velocity solves, from the log's RunEnd.
    pub strain: f64,
    pub steps: u64,
    pub force_evaluations: u64,
    pub velocity_solves: u64,
    /// Wall seconds of the run's pipeline over all its sittings; None for
    /// a run not made by a sweep (no sittings record).
    pub wall_seconds: Option<f64>,
    pub sittings: usize,
    /// The sittings themselves, `(start unix seconds, wall seconds)`: the
    /// study's wall time is their union over its runs.
    pub sitting_spans: Vec<(u64, f64)>,
    /// Bytes of the run's directory when its digest was written (after a
    /// sweep with `keep_frames = false` dropped its frames).
    pub disk_bytes: u64,
}

impl Cost {
    /// Force evaluations: the adaptive integrators count theirs; a fixed
    /// step makes one (Euler) or two (Heun) a step.
    pub fn evaluations(&self) -> u64 {
        if self.force_evaluations > 0 {
            return self.force_evaluations;
        }
        let per_step = self
            .integrator
            .parse::<Integrator>()
            .map_or(1, Integrator::evaluations_per_step);
        per_step * self.steps
    }
}

/// The cost of the run in `dir` whose log `reader` has opened.
pub fn read(dir: &Path, mut reader: LogReader) -> Result<Cost, String> {
    let info = reader.run_info().map_err(|e| e.to_string())?.clone();
    reader.only_topics(&[TOPIC_END]);
    let mut end = None;
    while let Some(entry) = reader.next_entry() {
        if let LogMessage::End(e) = entry.map_err(|e| e.to_string())?.message {
            end = Some(e);
        }
    }
    let end = end.unwrap_or_default();
    let sittings = read_sittings(dir);
    Ok(Cost {
        integrator: info.integrator,
        threads: info.threads,
        strain: end.strain,
        steps: end.step,
        force_evaluations: end.force_evaluations,
        velocity_solves: end.velocity_solves,
        wall_seconds: (!sittings.is_empty()).then(|| sittings.iter().map(|s| s.1).sum()),
        sittings: sittings.len(),
        sitting_spans: sittings,
        disk_bytes: std::fs::read_dir(dir)
            .into_iter()
            .flatten()
            .filter_map(|e| e.ok()?.metadata().ok())
            .filter(|m| m.is_file())
            .map(|m| m.len())
            .sum(),
    })
}

/// The wall time covered by the union of spans `(start, seconds)`: the
/// time a sweep was running, whatever ran at once.
pub fn union_seconds(spans: &[(u64, f64)]) -> f64 {
    let mut spans: Vec<(f64, f64)> = spans
        .iter()
        .map(|&(s, t)| (s as f64, s as f64 + t))
        .collect();
    spans.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (mut total, mut end) = (0.0, f64::NEG_INFINITY);
    for (a, b) in spans {
        if b > end {
            total += b - a.max(end);
            end = b;
        }
    }
    total
}

/// The sittings `(start, seconds)` recorded in `dir` (none without a record;
/// a line that does not read is left out).
pub fn read_sittings(dir: &Path) -> Vec<(u64, f64)> {
    let text = std::fs::read_to_string(dir.join(SITTINGS)).unwrap_or_default();
    text.lines()
        .filter_map(|line| {
            let (start, seconds) = line.split_once(' ')?;
            Some((start.parse().ok()?, seconds.trim().parse().ok()?))
        })
        .collect()
}

/// The sweep directory's record of sittings made outside its pool: one
/// line `RUN_NAME START_UNIX_SECONDS WALL_SECONDS` per sitting, `#` starts
/// a comment. A run made by `durian sweep --only` before that command kept
/// a record in the run's directory has its wall time only here.
pub const SWEEP_SITTINGS: &str = "only-runs-wall.txt";

/// The sittings of `SWEEP_SITTINGS` in the sweep directory `dir`, by run
/// name (empty without the file); a line that does not read is an error
/// that names it, since a study's cost statement rests on it.
pub fn read_sweep_sittings(dir: &Path) -> Result<BTreeMap<String, Vec<(u64, f64)>>, String> {
    let path = dir.join(SWEEP_SITTINGS);
    let mut out: BTreeMap<String, Vec<(u64, f64)>> = BTreeMap::new();
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Ok(out);
    };
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or_default().trim();
        if line.is_empty() {
            continue;
        }
        let bad = || {
            format!(
                "{}:{}: expected `RUN_NAME START_UNIX_SECONDS WALL_SECONDS`, found {line:?}",
                path.display(),
                i + 1
            )
        };
        let mut words = line.split_whitespace();
        let (Some(name), Some(start), Some(seconds), None) =
            (words.next(), words.next(), words.next(), words.next())
        else {
            return Err(bad());
        };
        let start: u64 = start.parse().map_err(|_| bad())?;
        let seconds: f64 = seconds.parse().map_err(|_| bad())?;
        if seconds.is_nan() || seconds < 0.0 {
            return Err(bad());
        }
        out.entry(name.into()).or_default().push((start, seconds));
    }
    Ok(out)
}

impl Cost {
    /// Takes `sittings` recorded outside the run's directory as its wall
    /// time, unless the run recorded its own (which is then the record).
    pub fn add_outside_sittings(&mut self, sittings: &[(u64, f64)]) {
        if self.wall_seconds.is_some() || sittings.is_empty() {
            return;
        }
        self.wall_seconds = Some(sittings.iter().map(|s| s.1).sum());
        self.sittings = sittings.len();
        self.sitting_spans = sittings.to_vec();
    }
}

/// Records that the sitting that began at `start` (unix seconds) has lasted
/// `seconds` so far: its line is added when it is `new`, else the last line
/// is rewritten (two sittings may begin within one second: a sweep killed
/// at once and started again).
pub fn record_sitting(dir: &Path, start: u64, seconds: f64, new: bool) -> std::io::Result<()> {
    let mut sittings = read_sittings(dir);
    match sittings.last_mut() {
        Some(last) if !new => *last = (start, seconds),
        _ => sittings.push((start, seconds)),
    }
    let text: String = sittings
        .iter()
        .map(|(s, t)| format!("{s} {t:.1}\n"))
        .collect();
    // Written whole: a kill between write and rename keeps the old record.
    let part = dir.join(format!("{SITTINGS}.part"));
    std::fs::write(&part, text)?;
    std::fs::rename(part, dir.join(SITTINGS))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sittings_add_up_and_a_sitting_grows_in_place() {
        let dir = std::env::temp_dir().join(format!("durian-cost-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let _ = std::fs::remove_file(dir.join(SITTINGS));
        assert!(read_sittings(&dir).is_empty());
        record_sitting(&dir, 100, 5.0, true).unwrap();
        record_sitting(&dir, 100, 12.0, false).unwrap();
        record_sitting(&dir, 500, 3.0, true).unwrap();
        // A sitting begun in the same second as the one before is its own.
        record_sitting(&dir, 500, 0.0, true).unwrap();
        record_sitting(&dir, 500, 1.5, false).unwrap();
        assert_eq!(
            read_sittings(&dir),
            vec![(100, 12.0), (500, 3.0), (500, 1.5)]
        );
        let heun = Cost {
            integrator: "heun".into(),
            steps: 10,
            ..Cost::default()
        };
        assert_eq!(heun.evaluations(), 20);
        let rkc = Cost {
            integrator: "rkc".into(),
            steps: 10,
            force_evaluations: 57,
            ..Cost::default()
        };
        assert_eq!(rkc.evaluations(), 57);
        // Two runs at once for 10 s, then one alone for 5 s, a gap, 2 s.
        let spans = [(0, 10.0), (0, 15.0), (20, 2.0), (21, 0.5)];
        assert_eq!(union_seconds(&spans), 17.0);
        assert_eq!(union_seconds(&[]), 0.0);
    }

    #[test]
    fn sittings_kept_in_the_sweep_directory_count_only_for_runs_without_their_own() {
        let dir =
            std::env::temp_dir().join(format!("durian-sweep-sittings-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join(SWEEP_SITTINGS);
        std::fs::write(
            &file,
            "# made with --only\nmean-n300-g1e-2-s1 100 30\n\nmean-n300-g1e-2-s1 200 12.5 # resumed\npair-n300-g1e-2-s1 150 7\n",
        )
        .unwrap();
        let all = read_sweep_sittings(&dir).unwrap();
        let mut only = Cost::default();
        only.add_outside_sittings(&all["mean-n300-g1e-2-s1"]);
        assert_eq!(
            (only.wall_seconds, only.sittings, only.sitting_spans.clone()),
            (Some(42.5), 2, vec![(100, 30.0), (200, 12.5)])
        );
        let mut pooled = Cost {
            wall_seconds: Some(9.0),
            sittings: 1,
            sitting_spans: vec![(150, 9.0)],
            ..Cost::default()
        };
        let before = pooled.clone();
        pooled.add_outside_sittings(&all["pair-n300-g1e-2-s1"]);
        assert_eq!(pooled, before);
        std::fs::write(&file, "mean-n300-g1e-2-s1 100\n").unwrap();
        let err = read_sweep_sittings(&dir).unwrap_err();
        assert!(
            err.contains(":1: expected") && err.contains("mean-n300-g1e-2-s1 100"),
            "{err}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(read_sweep_sittings(&dir).unwrap().is_empty());
    }
}
