//! A run's [`RunSummary`] read from its files: the simulator's log and the
//! analyzers' summaries and results logs; [`digest`] keeps it as the run's
//! `digest.json`.

use super::digest_file::{
    CURVE_WINDOWS, Curves, DIGEST, DIGEST_VERSION, DigestFile, Exponents, RunSummary, WindowCurves,
    WindowExponents, XI_U_WINDOW,
};
use durian_analyzers::dissipation::{self, Dissipation};
use durian_analyzers::framework::{Analyzer, result_path, results_log, summary};
use durian_analyzers::velocity_distribution::{self, Velocity};
use durian_analyzers::{diffusion, displacement_field, rheology, vacf, velocity_field};
use durian_schema::mcap_log::LogReader;
use std::path::Path;

/// The summary `<name>.json` of `dir` as analyzer type `T`'s: None where
/// the analyzer did not run; one that does not read is said on stderr and
/// counts as absent.
fn summary_of<A: Analyzer>(dir: &Path) -> Option<A::Summary> {
    match summary::read::<A>(dir) {
        Ok(r) => Some(r?.summary),
        Err(e) => {
            eprintln!("durian report: {e}: left out");
            None
        }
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
fn measured(points: &durian_analyzers::fields::summary::Pairs) -> Vec<(f64, f64)> {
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
        p_dvy: last_histogram::<Velocity>(d, velocity_distribution::P_DVY),
        p_dvy_scaled: last_histogram::<Velocity>(d, velocity_distribution::P_DVY_SCALED),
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
