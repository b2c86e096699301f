//! The summaries of a sweep's run directories, grouped by drag law and size
//! and averaged over seeds: what the report's fits and tables are made of.

use durian_analyzers::framework::summary;
use durian_analyzers::{diffusion, displacement_field, rheology, velocity_field};
use durian_schema::mcap_log::LogReader;
use serde::de::DeserializeOwned;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One finished run: its parameters (from the log's RunInfo) and the
/// numbers of its analyzers' summaries (NaN where an analyzer was absent).
#[derive(Clone, Debug)]
pub struct RunSummary {
    pub dir: PathBuf,
    pub drag: String,
    pub n: u64,
    pub l: f64,
    pub rate: f64,
    pub seed: u64,
    pub sigma: (f64, f64),
    pub d_e: (f64, f64),
    /// From the velocity correlation C_vy(x) (velocity_field); None without
    /// that analyzer, NaN where C(x) has no minimum inside L/2.
    pub xi: Option<f64>,
    /// From the 1% displacement correlation C_uy(x) (displacement_field),
    /// the thesis's xi for pair drag (Fig 5.3); None and NaN as for xi.
    pub xi_u: Option<f64>,
}

/// The displacement window whose xi the report uses (the thesis's 1%).
pub const XI_U_WINDOW: f64 = 0.01;

/// The summary `<name>.json` of `dir` as analyzer type `T`'s: None where
/// the analyzer did not run; one that does not read is said on stderr and
/// counts as absent.
pub(crate) fn summary_of<T: DeserializeOwned>(dir: &Path, name: &str) -> Option<T> {
    let path = dir.join(format!("{name}.json"));
    if !path.exists() {
        return None;
    }
    match summary::read::<T>(&path) {
        Ok(r) => Some(r.summary),
        Err(e) => {
            eprintln!("durian report: {e}: left out");
            None
        }
    }
}

/// What a run directory holds, for the report.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum State {
    Finished,
    Unfinished,
    /// Finished, but an analyzer missed items of the live stream (its
    /// summary lists them; the sweep marks the run `degraded`).
    Degraded,
}

/// A finished run has the sweep's `done` marker, or (for a run made by
/// `durian launch`) summaries that all say complete.
fn state(d: &Path) -> State {
    /// Of any summary (a plug-in's too) only whether it is complete.
    #[derive(serde::Deserialize)]
    struct Complete {
        #[serde(default)]
        complete: bool,
        #[serde(default)]
        missed: Option<serde::de::IgnoredAny>,
    }
    let summaries: Vec<Complete> = std::fs::read_dir(d)
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .filter_map(|p| serde_json::from_str(&std::fs::read_to_string(p).ok()?).ok())
        .collect();
    if d.join("degraded").exists() || summaries.iter().any(|s| s.missed.is_some()) {
        State::Degraded
    } else if d.join("done").exists()
        || (!summaries.is_empty() && summaries.iter().all(|s| s.complete))
    {
        State::Finished
    } else {
        State::Unfinished
    }
}

/// The run directories of a sweep: those the report uses and those it
/// leaves out (and says so).
pub struct Runs {
    pub finished: Vec<RunSummary>,
    pub unfinished: Vec<PathBuf>,
    pub degraded: Vec<PathBuf>,
}

/// The run directories under `dir` (folders with frames.mcap), sorted: the
/// finished ones read, the unfinished and degraded ones named.
pub fn read(dir: &Path) -> Result<Runs, String> {
    let mut out = Vec::new();
    let entries = std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut all: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("frames.mcap").exists())
        .collect();
    all.sort();
    let (mut dirs, mut unfinished, mut degraded) = (Vec::new(), Vec::new(), Vec::new());
    for d in all {
        match state(&d) {
            State::Finished => dirs.push(d),
            State::Unfinished => unfinished.push(d),
            State::Degraded => degraded.push(d),
        }
    }
    for d in dirs {
        let reader = LogReader::open(d.join("frames.mcap")).map_err(|e| e.to_string())?;
        let info = reader.run_info().map_err(|e| e.to_string())?.clone();
        let rh = summary_of::<rheology::Summary>(&d, "rheology");
        let df = summary_of::<diffusion::Summary>(&d, "diffusion");
        let vf = summary_of::<velocity_field::Summary>(&d, "velocity_field");
        let xi = vf.map(|v| v.xi.unwrap_or(f64::NAN));
        let xi_u =
            summary_of::<displacement_field::Summary>(&d, "displacement_field").and_then(|v| {
                v.windows
                    .iter()
                    .find(|w| w.window == XI_U_WINDOW)
                    .map(|w| w.xi.unwrap_or(f64::NAN))
            });
        let nan = (f64::NAN, f64::NAN);
        out.push(RunSummary {
            drag: info.drag.clone(),
            n: info.n,
            l: info.lx,
            rate: info.shear_rate,
            seed: info.seed,
            sigma: rh.map_or(nan, |r| (r.sigma_xy.mean, r.sigma_xy.error)),
            d_e: df.map_or(nan, |d| (d.d_e, d.d_e_error)),
            xi,
            xi_u,
            dir: d,
        });
    }
    if out.is_empty() {
        let mut left = String::new();
        if !unfinished.is_empty() {
            left += &format!("; {} unfinished", unfinished.len());
        }
        if !degraded.is_empty() {
            left += &format!("; {} degraded", degraded.len());
        }
        return Err(format!(
            "{}: no finished run directories (folders with frames.mcap{left})",
            dir.display(),
        ));
    }
    Ok(Runs {
        finished: out,
        unfinished,
        degraded,
    })
}

/// Seed-averaged values at one rate of one (drag, N) family.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RatePoint {
    pub rate: f64,
    pub seeds: usize,
    pub sigma: f64,
    pub sigma_error: f64,
    pub d_e: f64,
    pub d_e_error: f64,
    /// (value, error) of the correlation lengths; None and NaN as in RunSummary.
    pub xi: Option<(f64, f64)>,
    pub xi_u: Option<(f64, f64)>,
}

/// The mean over seeds and its error: the spread of the seeds over sqrt(k)
/// with two or more, the run's own error with one.
fn combine(values: &[(f64, f64)]) -> (f64, f64) {
    let v: Vec<(f64, f64)> = values.iter().copied().filter(|p| p.0.is_finite()).collect();
    match v.len() {
        0 => (f64::NAN, f64::NAN),
        1 => v[0],
        k => {
            let mean = v.iter().map(|p| p.0).sum::<f64>() / k as f64;
            let var = v.iter().map(|p| (p.0 - mean).powi(2)).sum::<f64>() / (k - 1) as f64;
            // Never below the runs' own errors combined.
            let own = (v.iter().map(|p| p.1 * p.1).sum::<f64>()).sqrt() / k as f64;
            (mean, (var / k as f64).sqrt().max(own))
        }
    }
}

/// A correlation length over seeds: a run's xi has no error of its own, so
/// the seeds' spread; a seed without a minimum (NaN: none inside half the
/// box) makes the rate's xi unmeasured rather than the other seeds' mean;
/// None where no seed ran the analyzer.
fn combine_lengths(values: &[Option<f64>]) -> Option<(f64, f64)> {
    let v: Vec<f64> = values.iter().flatten().copied().collect();
    if v.is_empty() {
        return None;
    }
    if v.iter().any(|x| x.is_nan()) {
        return Some((f64::NAN, f64::NAN));
    }
    Some(combine(&v.iter().map(|&x| (x, 0.0)).collect::<Vec<_>>()))
}

/// (drag, N) -> rate points, rates ascending.
pub fn families(runs: &[RunSummary]) -> BTreeMap<(String, u64), Vec<RatePoint>> {
    let mut groups: BTreeMap<(String, u64), BTreeMap<u64, Vec<&RunSummary>>> = BTreeMap::new();
    for r in runs {
        groups
            .entry((r.drag.clone(), r.n))
            .or_default()
            .entry(r.rate.to_bits())
            .or_default()
            .push(r);
    }
    groups
        .into_iter()
        .map(|(key, rates)| {
            let mut points: Vec<RatePoint> = rates
                .into_values()
                .map(|rs| {
                    let (sigma, sigma_error) =
                        combine(&rs.iter().map(|r| r.sigma).collect::<Vec<_>>());
                    let (d_e, d_e_error) = combine(&rs.iter().map(|r| r.d_e).collect::<Vec<_>>());
                    let xi = combine_lengths(&rs.iter().map(|r| r.xi).collect::<Vec<_>>());
                    let xi_u = combine_lengths(&rs.iter().map(|r| r.xi_u).collect::<Vec<_>>());
                    RatePoint {
                        rate: rs[0].rate,
                        seeds: rs.len(),
                        sigma,
                        sigma_error,
                        d_e,
                        d_e_error,
                        xi,
                        xi_u,
                    }
                })
                .collect();
            points.sort_by(|a, b| a.rate.total_cmp(&b.rate));
            (key, points)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn seeds_combine_by_their_spread_but_not_below_their_own_errors() {
        let (m, e) = super::combine(&[(1.0, 0.01), (3.0, 0.01)]);
        assert_eq!(m, 2.0);
        assert!((e - 1.0).abs() < 1e-12, "{e}");
        let (_, e) = super::combine(&[(1.0, 1.0), (1.0, 1.0)]);
        assert!((e - 2f64.sqrt() / 2.0).abs() < 1e-12);
        assert_eq!(super::combine(&[(5.0, 0.5)]), (5.0, 0.5));
    }

    #[test]
    fn a_seed_without_a_correlation_minimum_leaves_the_rate_unmeasured() {
        assert!(
            super::combine_lengths(&[Some(4.0), Some(f64::NAN)])
                .unwrap()
                .0
                .is_nan()
        );
        let (m, e) = super::combine_lengths(&[Some(4.0), Some(6.0)]).unwrap();
        assert_eq!(m, 5.0);
        assert!((e - 1.0).abs() < 1e-12, "{e}");
        assert_eq!(super::combine_lengths(&[None, None]), None);
    }
}
