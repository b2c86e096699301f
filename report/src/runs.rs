//! The summaries of a sweep's run directories, grouped by drag law and size
//! and averaged over seeds: what the report's fits and tables are made of.
//!
//! What the report uses of one finished run is its [`RunSummary`], read
//! from the run's logs and summaries once and then kept beside them as
//! `digest.json`: a study whose logs are gone (a new machine, or disk
//! freed) still reports from its runs' digests.

use durian_analyzers::dissipation::{self, Dissipation};
use durian_analyzers::framework::{Analyzer, result_path, results_log, summary};
use durian_analyzers::power_law::PowerLaw;
use durian_analyzers::velocity::{self, Velocity};
use durian_analyzers::{diffusion, displacement_field, rheology, vacf, velocity_field};
use durian_schema::choices::Drag;
use durian_schema::mcap_log::LogReader;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A run's curves that the report plots, each `(x, y)` with both finite.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct Curves {
    /// The final P(Gamma) (dissipation), at the bins' geometric centres.
    pub p_gamma: Vec<(f64, f64)>,
    /// C_vy(x) normalised (velocity_field).
    pub c_vy: Vec<(f64, f64)>,
    /// S_vy along kx (velocity_field).
    pub s_vy_kx: Vec<(f64, f64)>,
    /// <dy^2> / (2 dgamma) against dgamma (diffusion).
    pub msd: Vec<(f64, f64)>,
    /// P(|dv_y|) and P(|dv_y| / gdot^(2/3)) (velocity).
    pub p_dvy: Vec<(f64, f64)>,
    pub p_dvy_scaled: Vec<(f64, f64)>,
    /// C'_vy(dgamma) (vacf).
    pub c_prime_vy: Vec<(f64, f64)>,
    /// S_vy along kx averaged first, normalised once (velocity_field).
    pub s_vy_kx_pooled: Vec<(f64, f64)>,
    /// C'_vy(dgamma) at fixed points, the thesis's eq. 4.1 (velocity_field).
    pub c_prime_vy_eulerian: Vec<(f64, f64)>,
    /// The displacement windows the thesis-protocol fits use
    /// ([`CURVE_WINDOWS`]), each with its curves (displacement_field).
    pub windows: Vec<WindowCurves>,
}

/// One displacement window's curves: C_uy(x) normalised at x = 2, and
/// along kx S_uy, S_eps by central differences and by spectral
/// derivatives, each normalised per frame and pooled (averaged first).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct WindowCurves {
    pub window: f64,
    pub c_uy: Vec<(f64, f64)>,
    pub s_uy_kx: Vec<(f64, f64)>,
    pub s_uy_kx_pooled: Vec<(f64, f64)>,
    pub s_eps_kx: Vec<(f64, f64)>,
    pub s_eps_kx_pooled: Vec<(f64, f64)>,
    pub s_eps_spectral_kx: Vec<(f64, f64)>,
    pub s_eps_spectral_kx_pooled: Vec<(f64, f64)>,
}

/// The windows whose curves a digest keeps: the thesis's smallest S_eps
/// window (Fig 4.14a) and its 1% of C_uy and S_uy (Figs 4.7-4.8).
pub const CURVE_WINDOWS: [f64; 2] = [EPS_SMALL_WINDOW, XI_U_WINDOW];

/// The spectral exponents of one displacement window.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct WindowExponents {
    pub window: f64,
    /// S_uy along kx (transverse) and S_eps along kx (theta = 0).
    pub uy_kx: Option<PowerLaw>,
    pub eps_kx: Option<PowerLaw>,
}

/// A run's power-law fits of spectra (each over the analyzer's k range).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct Exponents {
    /// S_vy along kx (velocity_field).
    pub vy_kx: Option<PowerLaw>,
    /// Per displacement window (displacement_field).
    pub windows: Vec<WindowExponents>,
}

/// One finished run: its parameters (from the log's RunInfo) and the
/// numbers of its analyzers' summaries (NaN where an analyzer was absent).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunSummary {
    /// Where it was read from (not kept in the digest).
    #[serde(skip)]
    pub dir: PathBuf,
    pub drag: Drag,
    pub n: u64,
    pub l: f64,
    pub rate: f64,
    pub seed: u64,
    #[serde(with = "lenient::pair")]
    pub sigma: (f64, f64),
    #[serde(with = "lenient::pair")]
    pub d_e: (f64, f64),
    /// sigma_xy + sigma_drag_xy (rheology): the whole stress, which for
    /// pair drag differs from the elastic sigma; NaN in older digests.
    #[serde(default = "nan_pair", with = "lenient::pair")]
    pub sigma_total: (f64, f64),
    /// From the velocity correlation C_vy(x) (velocity_field); None without
    /// that analyzer, NaN where C(x) has no minimum inside L/2.
    #[serde(with = "lenient::option")]
    pub xi: Option<f64>,
    /// From the 1% displacement correlation C_uy(x) (displacement_field),
    /// the thesis's xi for pair drag (Fig 5.3); None and NaN as for xi.
    #[serde(with = "lenient::option")]
    pub xi_u: Option<f64>,
    /// Where C'_vy falls to 1/e (vacf); None without that analyzer, NaN
    /// where it does not within the analyzer's longest window.
    #[serde(default, with = "lenient::option")]
    pub dgamma_star: Option<f64>,
    /// Likewise from the Eulerian C'_vy (velocity_field).
    #[serde(default, with = "lenient::option")]
    pub dgamma_star_eulerian: Option<f64>,
    /// xi of C_uy in each displacement window, (window, xi), NaN where
    /// C_uy has no minimum inside the box.
    #[serde(default, with = "lenient::pairs")]
    pub xi_u_windows: Vec<(f64, f64)>,
    #[serde(default)]
    pub exponents: Exponents,
    #[serde(default)]
    pub curves: Curves,
    /// What the run cost (None in digests older than the record).
    #[serde(default)]
    pub cost: Option<crate::cost::Cost>,
}

/// Numbers that may be NaN (unmeasured) in JSON, which has no NaN: finite
/// ones as numbers, the others as strings ("NaN"), so that NaN and an
/// absent value (None, null) stay apart.
mod lenient {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Serialize, Deserialize)]
    #[serde(untagged)]
    enum Num {
        Finite(f64),
        Other(String),
    }

    fn to(v: f64) -> Num {
        if v.is_finite() {
            Num::Finite(v)
        } else {
            Num::Other(v.to_string())
        }
    }

    fn from<E: serde::de::Error>(n: Num) -> Result<f64, E> {
        match n {
            Num::Finite(v) => Ok(v),
            Num::Other(s) => s.parse().map_err(E::custom),
        }
    }

    pub mod pair {
        pub fn serialize<S: super::Serializer>(v: &(f64, f64), s: S) -> Result<S::Ok, S::Error> {
            super::Serialize::serialize(&(super::to(v.0), super::to(v.1)), s)
        }
        pub fn deserialize<'de, D: super::Deserializer<'de>>(d: D) -> Result<(f64, f64), D::Error> {
            let (a, b): (super::Num, super::Num) = super::Deserialize::deserialize(d)?;
            Ok((super::from(a)?, super::from(b)?))
        }
    }

    pub mod pairs {
        pub fn serialize<S: super::Serializer>(v: &[(f64, f64)], s: S) -> Result<S::Ok, S::Error> {
            let v: Vec<_> = v.iter().map(|p| (super::to(p.0), super::to(p.1))).collect();
            super::Serialize::serialize(&v, s)
        }
        pub fn deserialize<'de, D: super::Deserializer<'de>>(
            d: D,
        ) -> Result<Vec<(f64, f64)>, D::Error> {
            let v: Vec<(super::Num, super::Num)> = super::Deserialize::deserialize(d)?;
            v.into_iter()
                .map(|(a, b)| Ok((super::from(a)?, super::from(b)?)))
                .collect()
        }
    }

    pub mod option {
        pub fn serialize<S: super::Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
            super::Serialize::serialize(&v.map(super::to), s)
        }
        pub fn deserialize<'de, D: super::Deserializer<'de>>(
            d: D,
        ) -> Result<Option<f64>, D::Error> {
            let n: Option<super::Num> = super::Deserialize::deserialize(d)?;
            n.map(super::from).transpose()
        }
    }
}

fn nan_pair() -> (f64, f64) {
    (f64::NAN, f64::NAN)
}

/// The file a finished run's [`RunSummary`] is kept in, in its directory.
pub const DIGEST: &str = "digest.json";

/// Bumped when the digest gains what older ones lack: those are read again
/// from the run's files where they still exist.
/// Version 2 added the total stress, the Eulerian C'_vy, xi per window and
/// the spectra and correlations the thesis-protocol fits read.
pub const DIGEST_VERSION: u32 = 2;

#[derive(Serialize, Deserialize)]
struct DigestFile {
    version: u32,
    #[serde(flatten)]
    run: RunSummary,
}

/// The displacement window whose xi the report uses (the thesis's 1%).
pub const XI_U_WINDOW: f64 = 0.01;

/// The summary `<name>.json` of `dir` as analyzer type `T`'s: None where
/// the analyzer did not run; one that does not read is said on stderr and
/// counts as absent.
pub(crate) fn summary_of<A: Analyzer>(dir: &Path) -> Option<A::Summary> {
    match summary::read::<A>(dir) {
        Ok(r) => Some(r?.summary),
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
/// `durian launch`) summaries that all say complete and a log whose shear
/// reached its target.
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
        || (!summaries.is_empty()
            && summaries.iter().all(|s| s.complete)
            // An interrupted run ends too, and its analyzers read it to
            // that end: complete summaries of a shear that stopped short.
            && durian_schema::mcap_log::inspect(d.join("frames.mcap"))
                .is_ok_and(|i| i.shear_completed()))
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

/// The run directories under `dir` (folders with frames.mcap or a digest),
/// sorted: the finished ones read, the unfinished and degraded ones named.
pub fn read(dir: &Path) -> Result<Runs, String> {
    let mut out = Vec::new();
    let entries = std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut all: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("frames.mcap").exists() || p.join(DIGEST).exists())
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
    let mut old = Vec::new();
    for d in dirs {
        out.push(digest_or_read(&d, &mut old)?);
    }
    if !old.is_empty() {
        eprintln!(
            "durian report: {} digests of an older version (current {DIGEST_VERSION}) and no log to read again, e.g. {}: what they lack is left out",
            old.len(),
            old[0].display()
        );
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
            "{}: no finished run directories (folders with frames.mcap or {DIGEST}{left})",
            dir.display(),
        ));
    }
    Ok(Runs {
        finished: out,
        unfinished,
        degraded,
    })
}

/// A finished run's summary: its digest where that is current (or the
/// run's files are gone), else read from its files and the digest written.
/// A digest kept as it is for want of its logs is added to `old`.
fn digest_or_read(d: &Path, old: &mut Vec<PathBuf>) -> Result<RunSummary, String> {
    let path = d.join(DIGEST);
    let kept = std::fs::read_to_string(&path).ok().map(|t| {
        serde_json::from_str::<DigestFile>(&t).map_err(|e| format!("{}: {e}", path.display()))
    });
    let has_files = d.join("frames.mcap").exists();
    match kept {
        Some(Ok(f)) if f.version == DIGEST_VERSION || !has_files => {
            if f.version != DIGEST_VERSION {
                old.push(path.clone());
            }
            Ok(RunSummary {
                dir: d.into(),
                ..f.run
            })
        }
        Some(Err(e)) if !has_files => Err(e),
        _ => digest(d),
    }
}

/// Reads what the report uses of the finished run in `d` from its log and
/// its analyzers' summaries and results, and keeps it as `d/digest.json`.
pub fn digest(d: &Path) -> Result<RunSummary, String> {
    let run = read_files(d)?;
    let path = d.join(DIGEST);
    // One line: the curves are most of it, and pretty-printed pairs take
    // four lines each (a digest of L = 80 would be 160 kB instead of 80).
    let text = serde_json::to_string(&DigestFile {
        version: DIGEST_VERSION,
        run: run.clone(),
    })
    .expect("a digest serialises");
    // Written whole or not at all: a digest is what outlives the logs.
    let part = d.join(format!("{DIGEST}.part"));
    std::fs::write(&part, text + "\n")
        .and_then(|()| std::fs::rename(&part, &path))
        .map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(run)
}

/// The last histogram `path` of analyzer `A`'s results log in `d`, as
/// (geometric bin centre, value); empty without that log.
fn last_histogram<A: Analyzer>(d: &Path, path: &str) -> Vec<(f64, f64)> {
    use durian_schema::mcap_log::LogMessage;
    use durian_schema::v1::result::Value as R;
    let Ok(reader) = LogReader::open(results_log::<A>(d)) else {
        return Vec::new();
    };
    let path = result_path::<A>(path);
    let mut last = Vec::new();
    for e in reader.flatten() {
        if let LogMessage::Result(r) = e.message
            && r.path == path
            && let Some(R::Histogram(h)) = r.value
        {
            last = h
                .edges
                .windows(2)
                .zip(&h.counts)
                .map(|(e, &c)| ((e[0] * e[1]).sqrt(), c))
                .filter(|p| p.0.is_finite() && p.1.is_finite())
                .collect();
        }
    }
    last
}

/// A summary's curve without its missing points.
fn measured(points: &durian_analyzers::field_stats::Pairs) -> Vec<(f64, f64)> {
    points
        .iter()
        .filter_map(|&(x, y)| Some((x, y?)))
        .filter(|p| p.0.is_finite() && p.1.is_finite())
        .collect()
}

/// The curves of the [`CURVE_WINDOWS`] of a displacement_field summary.
fn window_curves(u: &displacement_field::Summary) -> Vec<WindowCurves> {
    u.windows
        .iter()
        .filter(|w| CURVE_WINDOWS.contains(&w.window))
        .map(|w| {
            let field = |name: &str| w.fields.as_ref().and_then(|f| f.get(name));
            let kx = |name: &str| field(name).map_or_else(Vec::new, |f| measured(&f.spectrum_kx));
            let pooled =
                |name: &str| field(name).map_or_else(Vec::new, |f| measured(&f.spectrum_kx_pooled));
            WindowCurves {
                window: w.window,
                c_uy: field("uy")
                    .and_then(|f| f.correlation.as_ref())
                    .map_or_else(Vec::new, |c| measured(&c.correlation_x)),
                s_uy_kx: kx("uy"),
                s_uy_kx_pooled: pooled("uy"),
                s_eps_kx: kx("eps"),
                s_eps_kx_pooled: pooled("eps"),
                s_eps_spectral_kx: kx("eps_spectral"),
                s_eps_spectral_kx_pooled: pooled("eps_spectral"),
            }
        })
        .collect()
}

/// What the report uses of the run in `d`, from its files.
fn read_files(d: &Path) -> Result<RunSummary, String> {
    let reader = LogReader::open(d.join("frames.mcap")).map_err(|e| e.to_string())?;
    let info = reader.run_info().map_err(|e| e.to_string())?.clone();
    let rh = summary_of::<rheology::Rheology>(d);
    let df = summary_of::<diffusion::Diffusion>(d);
    let vf = summary_of::<velocity_field::VelocityField>(d);
    let uf = summary_of::<displacement_field::DisplacementField>(d);
    let va = summary_of::<vacf::Vacf>(d);
    let xi = vf.as_ref().map(|v| v.xi.unwrap_or(f64::NAN));
    let xi_u = uf.as_ref().and_then(|v| {
        v.windows
            .iter()
            .find(|w| w.window == XI_U_WINDOW)
            .map(|w| w.xi.unwrap_or(f64::NAN))
    });
    let vy = vf
        .as_ref()
        .and_then(|v| v.fields.as_ref()?.get("vy").cloned());
    let curves = Curves {
        p_gamma: last_histogram::<Dissipation>(d, dissipation::P_GAMMA),
        c_vy: vy
            .as_ref()
            .and_then(|f| f.correlation.as_ref())
            .map_or_else(Vec::new, |c| measured(&c.correlation_x)),
        s_vy_kx: vy
            .as_ref()
            .map_or_else(Vec::new, |f| measured(&f.spectrum_kx)),
        msd: df.as_ref().map_or_else(Vec::new, |d| {
            d.windows
                .iter()
                .zip(&d.msd_over_2dgamma)
                .filter(|(_, m)| m.is_finite())
                .map(|(&w, &m)| (w, m))
                .collect()
        }),
        p_dvy: last_histogram::<Velocity>(d, velocity::P_DVY),
        p_dvy_scaled: last_histogram::<Velocity>(d, velocity::P_DVY_SCALED),
        c_prime_vy: va.as_ref().map_or_else(Vec::new, |v| {
            v.windows
                .iter()
                .zip(&v.c_vy)
                .filter(|(_, c)| c.is_finite())
                .map(|(&w, &c)| (w, c))
                .collect()
        }),
        s_vy_kx_pooled: vy
            .as_ref()
            .map_or_else(Vec::new, |f| measured(&f.spectrum_kx_pooled)),
        c_prime_vy_eulerian: vf
            .as_ref()
            .map_or_else(Vec::new, |v| v.c_prime_vy_eulerian.clone()),
        windows: uf.as_ref().map_or_else(Vec::new, window_curves),
    };
    let exponents = Exponents {
        vy_kx: vf.as_ref().and_then(|v| v.transverse_exponent_vy_kx),
        windows: uf.as_ref().map_or_else(Vec::new, |u| {
            u.windows
                .iter()
                .map(|w| WindowExponents {
                    window: w.window,
                    uy_kx: w.transverse_exponent_uy_kx,
                    eps_kx: w.eps_exponent_kx,
                })
                .collect()
        }),
    };
    let nan = (f64::NAN, f64::NAN);
    let sigma_total = match &rh {
        Some(r) => r.sigma_total_xy.as_ref().map_or(nan, |t| (t.mean, t.error)),
        None => nan,
    };
    Ok(RunSummary {
        sigma_total,
        dgamma_star_eulerian: vf
            .as_ref()
            .map(|v| v.dgamma_star_eulerian.unwrap_or(f64::NAN)),
        xi_u_windows: uf.as_ref().map_or_else(Vec::new, |u| {
            u.windows
                .iter()
                .map(|w| (w.window, w.xi.unwrap_or(f64::NAN)))
                .collect()
        }),
        drag: info
            .drag
            .parse()
            .map_err(|e| format!("{}: {e}", d.display()))?,
        n: info.n,
        l: info.lx,
        rate: info.shear_rate,
        seed: info.seed,
        sigma: rh.map_or(nan, |r| (r.sigma_xy.mean, r.sigma_xy.error)),
        d_e: df.map_or(nan, |d| (d.d_e, d.d_e_error)),
        xi,
        xi_u,
        dgamma_star: va.map(|v| v.dgamma_star.unwrap_or(f64::NAN)),
        exponents,
        curves,
        cost: crate::cost::read(d, reader).ok(),
        dir: d.into(),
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
    /// (value, error) of dgamma* (vacf); None and NaN as for xi.
    pub dgamma_star: Option<(f64, f64)>,
    /// The shortest lag of the C'_vy curves: a dgamma* below it is an
    /// interpolation between C'_vy(0) = 1 and that lag, not a measurement.
    pub first_lag: Option<f64>,
    /// (mean, error) over seeds of C'_vy at dgamma = 1e-2, where the thesis
    /// has it fall to 1/e at slow rates (a test of that without a threshold).
    pub c_prime_at_1pct: Option<(f64, f64)>,
    /// The same two from the Eulerian C'_vy (velocity_field).
    pub dgamma_star_eulerian: Option<(f64, f64)>,
    pub c_prime_eulerian_at_1pct: Option<(f64, f64)>,
    /// sigma_xy + sigma_drag_xy over seeds (NaN where no seed has it).
    pub sigma_total: f64,
    pub sigma_total_error: f64,
    /// (exponent, error) of the spectra: S_vy along kx; S_uy along kx at
    /// 1%; S_eps along kx at 0.1% and at 1% (None where no seed has it).
    pub vy_kx: Option<(f64, f64)>,
    pub uy_kx: Option<(f64, f64)>,
    pub eps_kx_small: Option<(f64, f64)>,
    pub eps_kx: Option<(f64, f64)>,
}

/// The displacement window of the thesis's smallest S_eps (Fig 4.14a).
pub const EPS_SMALL_WINDOW: f64 = 0.001;

/// An exponent over seeds: the seeds' fits combined as values with errors;
/// None where no seed has the fit.
fn combine_exponents(fits: &[Option<PowerLaw>]) -> Option<(f64, f64)> {
    let v: Vec<(f64, f64)> = fits
        .iter()
        .flatten()
        .map(|f| (f.exponent, f.error))
        .collect();
    (!v.is_empty()).then(|| combine(&v))
}

/// A displacement window's fit of a run, by the window asked for.
pub(crate) fn window_fit(
    r: &RunSummary,
    window: f64,
    pick: fn(&WindowExponents) -> Option<PowerLaw>,
) -> Option<PowerLaw> {
    r.exponents
        .windows
        .iter()
        .find(|w| w.window == window)
        .and_then(pick)
}

/// The mean over seeds and its error: the spread of the seeds over sqrt(k)
/// with two or more, the run's own error with one.
pub(crate) fn combine(values: &[(f64, f64)]) -> (f64, f64) {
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

/// The thesis's dgamma* at gdot <= 1e-4 (Fig 4.5).
pub const DGAMMA_STAR_THESIS: f64 = 1e-2;

/// `curve` (sorted by x) at `x`, linearly interpolated; None outside it.
fn value_at(curve: &[(f64, f64)], x: f64) -> Option<f64> {
    let i = curve.iter().position(|p| p.0 >= x)?;
    if curve[i].0 == x {
        return Some(curve[i].1);
    }
    let ((x0, y0), (x1, y1)) = (*curve.get(i.checked_sub(1)?)?, curve[i]);
    Some(y0 + (x - x0) / (x1 - x0) * (y1 - y0))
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
pub fn families(runs: &[RunSummary]) -> BTreeMap<(Drag, u64), Vec<RatePoint>> {
    let mut groups: BTreeMap<(Drag, u64), BTreeMap<u64, Vec<&RunSummary>>> = BTreeMap::new();
    for r in runs {
        groups
            .entry((r.drag, r.n))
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
                    let dgamma_star =
                        combine_lengths(&rs.iter().map(|r| r.dgamma_star).collect::<Vec<_>>());
                    let exponent = |f: &dyn Fn(&RunSummary) -> Option<PowerLaw>| {
                        combine_exponents(&rs.iter().map(|r| f(r)).collect::<Vec<_>>())
                    };
                    let first_lag = rs
                        .iter()
                        // The curve starts at (0, 1).
                        .filter_map(|r| r.curves.c_prime_vy.iter().map(|p| p.0).find(|&x| x > 0.0))
                        .reduce(f64::min);
                    let at_1pct = |curve: fn(&RunSummary) -> &[(f64, f64)]| {
                        let v: Vec<(f64, f64)> = rs
                            .iter()
                            .filter_map(|r| value_at(curve(r), DGAMMA_STAR_THESIS))
                            .map(|c| (c, 0.0))
                            .collect();
                        (!v.is_empty()).then(|| combine(&v))
                    };
                    let (sigma_total, sigma_total_error) =
                        combine(&rs.iter().map(|r| r.sigma_total).collect::<Vec<_>>());
                    RatePoint {
                        dgamma_star_eulerian: combine_lengths(
                            &rs.iter()
                                .map(|r| r.dgamma_star_eulerian)
                                .collect::<Vec<_>>(),
                        ),
                        c_prime_eulerian_at_1pct: at_1pct(|r| &r.curves.c_prime_vy_eulerian),
                        sigma_total,
                        sigma_total_error,
                        dgamma_star,
                        first_lag,
                        c_prime_at_1pct: at_1pct(|r| &r.curves.c_prime_vy),
                        vy_kx: exponent(&|r| r.exponents.vy_kx),
                        uy_kx: exponent(&|r| window_fit(r, XI_U_WINDOW, |w| w.uy_kx)),
                        eps_kx_small: exponent(&|r| window_fit(r, EPS_SMALL_WINDOW, |w| w.eps_kx)),
                        eps_kx: exponent(&|r| window_fit(r, XI_U_WINDOW, |w| w.eps_kx)),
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
    fn a_curve_is_read_between_its_points_and_not_beyond_them() {
        let c = [(1e-3, 0.9), (2e-3, 0.5), (4e-3, 0.1)];
        assert_eq!(super::value_at(&c, 2e-3), Some(0.5));
        let mid = super::value_at(&c, 3e-3).unwrap();
        assert!((mid - 0.3).abs() < 1e-12, "{mid}");
        assert_eq!(super::value_at(&c, 5e-4), None);
        assert_eq!(super::value_at(&c, 1e-2), None);
    }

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
    fn a_digest_keeps_nan_apart_from_absent_and_reads_back_what_was_written() {
        let run = super::RunSummary {
            dir: "x".into(),
            drag: super::Drag::Mean,
            n: 300,
            l: 20.0,
            rate: 1e-3,
            seed: 2,
            sigma: (1.5e-3, 1e-5),
            sigma_total: (1.6e-3, 1e-5),
            d_e: (f64::NAN, f64::NAN),
            dgamma_star_eulerian: None,
            xi_u_windows: vec![(0.01, f64::NAN), (0.02, 7.5)],
            xi: Some(f64::NAN),
            xi_u: None,
            dgamma_star: Some(0.0123),
            exponents: Default::default(),
            curves: super::Curves {
                p_gamma: vec![(1e-6, 3.0), (2e-6, 0.0)],
                ..Default::default()
            },
            cost: Some(crate::cost::Cost {
                integrator: "rkc".into(),
                threads: 1,
                strain: 1.5,
                steps: 1000,
                force_evaluations: 5400,
                velocity_solves: 0,
                wall_seconds: Some(61.5),
                sittings: 2,
                sitting_spans: vec![(1_700_000_000, 60.0), (1_700_090_000, 1.5)],
                disk_bytes: 12345,
            }),
        };
        let text = serde_json::to_string(&super::DigestFile {
            version: super::DIGEST_VERSION,
            run: run.clone(),
        })
        .unwrap();
        assert!(
            text.contains(r#""xi":"NaN""#) && text.contains(r#""xi_u":null"#),
            "{text}"
        );
        let back: super::DigestFile = serde_json::from_str(&text).unwrap();
        let r = back.run;
        assert_eq!(r.sigma, run.sigma);
        assert!(r.d_e.0.is_nan() && r.d_e.1.is_nan());
        assert!(r.xi.unwrap().is_nan() && r.xi_u.is_none());
        assert_eq!(r.dgamma_star, Some(0.0123));
        assert_eq!(r.curves.p_gamma, run.curves.p_gamma);
        assert_eq!(r.sigma_total, run.sigma_total);
        assert_eq!(r.cost, run.cost);
        assert!(r.xi_u_windows[0].1.is_nan() && r.xi_u_windows[1] == (0.02, 7.5));
        assert_eq!(
            r.dir,
            std::path::PathBuf::new(),
            "the directory is where it is read from"
        );
    }

    #[test]
    fn a_first_version_digest_still_reads_with_what_it_lacks_unmeasured() {
        let v1 = r#"{"version": 1, "drag": "pair", "n": 1240, "l": 40.0, "rate": 0.001,
            "seed": 1, "sigma": [0.002, 0.0001], "d_e": [0.5, 0.05], "xi": 6.0,
            "xi_u": "NaN", "dgamma_star": 0.02,
            "curves": {"c_prime_vy": [[0.0, 1.0], [0.01, 0.5]]}}"#;
        let f: super::DigestFile = serde_json::from_str(v1).unwrap();
        assert_eq!(f.version, 1);
        let r = f.run;
        assert!(r.sigma_total.0.is_nan(), "no total stress in version 1");
        assert!(r.xi_u.unwrap().is_nan());
        assert!(r.dgamma_star_eulerian.is_none() && r.xi_u_windows.is_empty());
        assert!(r.curves.windows.is_empty() && r.curves.c_prime_vy.len() == 2);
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
