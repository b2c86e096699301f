//! The thesis's protocol beside durian's: each measurement of a family made
//! the way the dissertation made it, with the passage it follows named in
//! the report, and the stress-convention hypothesis (a model with k/2 in
//! place of k) with its evidence. Durian's own protocol is the rest of the
//! report (`fits`, `tables`); nothing here changes it.

use crate::herschel_bulkley::HbFit;
use crate::power_law::{self, PowerLaw};
use crate::runs::{RatePoint, RunSummary, WindowCurves, XI_U_WINDOW, combine, window_fit};
use crate::spectral_window;
use crate::yield_stress::{self, RateData, YieldStress};
use durian_schema::choices::Drag;
use serde_json::{Value, json};

/// The thesis's exponents of the flow curve: 1/3 for mean drag "for over a
/// decade" (its section 3.1, Fig 3.2), about 1/2 for pair drag (Fig 5.2).
pub(super) fn thesis_beta(drag: Drag) -> f64 {
    if drag == Drag::Pair { 0.5 } else { 1.0 / 3.0 }
}

/// The thesis's yield stress: 0.0011 for mean drag (Fig 4.4, the sigma_y
/// that shows T_eff flat), about 0.0012 for pair drag (chapter 5).
pub(super) fn thesis_sigma_y(drag: Drag) -> f64 {
    if drag == Drag::Pair { 1.2e-3 } else { 1.1e-3 }
}

/// The thesis fits xi(C_vy) only where xi is at least this: "deviations
/// from scaling in the high gdot, small xi regime, below about xi = 5"
/// (section 3.2, Fig 3.6b).
pub(super) const XI_MIN: f64 = 5.0;

/// ... and xi(C_uy) over 1e-6 < gdot <= 1e-4 (section 4.2, Fig 4.7b).
pub(super) const XI_U_RATES: (f64, f64) = (1e-6, 1e-4);

/// Pair drag's D_e follows gdot^-1/2 "for faster rates gdot > 1e-4", and
/// starts to plateau at gdot <= 1e-4 at L = 160 (chapter 5, Fig 5.2b), so
/// the thesis fits it above this rate only. Mean drag's D_e follows its law
/// "for over four decades of rate" at L = 160 (section 4.1, Fig 4.3a): every
/// rate, as durian's fit.
pub(super) const PAIR_D_E_ABOVE: f64 = 1e-4;

/// A xi's error is at least this fraction of it: a run's xi is one grid
/// node of a first minimum (spacing 1/2), and two seeds can agree to the
/// last digit.
pub(super) const XI_ERROR_FLOOR: f64 = 0.05;

/// The thesis's C_uy minimum "at around 6 particle distance" at gdot = 1e-4
/// (section 4.2, Fig 4.7a): a length measured at a rate, which tells the
/// stress conventions apart.
pub(super) const XI_U_AT_1E4: f64 = 6.0;

/// One spectral exponent three or four ways, each (value, error) over seeds.
pub(super) type Ways = Vec<Option<(f64, f64)>>;

/// The spectral exponents of one rate.
pub(super) struct SpectrumRow {
    pub rate: f64,
    /// S_vy(kx): durian's window; the thesis's window, per-frame; pooled.
    pub vy: Ways,
    /// S_uy(kx) at 1%: likewise.
    pub uy: Ways,
    /// S_eps(kx) at 0.1% and at 1%: durian's (central differences, per
    /// frame, 0.5..2.5); central differences in the thesis's window;
    /// spectral derivatives in it; spectral and pooled (the thesis's whole
    /// protocol).
    pub eps_small: Ways,
    pub eps: Ways,
}

/// The evidence on the stress convention: under a k/2 model the thesis's
/// sigma(gdot) is ours at 2 gdot halved, so its sigma_y is half ours, its
/// lengths at gdot are ours at 2 gdot.
pub(super) struct Units {
    /// T_eff's max/min over the fitted rates at sigma_y = the thesis's value
    /// (the conventions equal) and at twice it (the k/2 reading).
    pub spread_same: f64,
    pub spread_k_half: f64,
    /// xi(C_uy, 1%) at 1e-4 and at 2e-4 (log-log between the rates around it).
    pub xi_u_same: Option<f64>,
    pub xi_u_k_half: Option<f64>,
    /// dgamma* (particles) at 1e-4 and at 2e-4, against the thesis's 1e-2.
    pub dgamma_star_same: Option<f64>,
    pub dgamma_star_k_half: Option<f64>,
}

/// Everything the thesis's protocol gives for one family.
pub(super) struct ProtocolFits {
    pub elastic: YieldStress,
    /// Of the whole stress sigma_xy + sigma_drag_xy (pair drag, where
    /// measured): the thesis's pair-drag flow curve is the stress the walls
    /// feel, which includes the drag.
    pub total: Option<YieldStress>,
    pub xi_v: Result<power_law::Fit, String>,
    pub xi_u: Result<power_law::Fit, String>,
    pub d_e: Result<power_law::Fit, String>,
    pub spectra: Vec<SpectrumRow>,
    pub units: Units,
}

/// Fits of xi against the rate over `rates` (inclusive above, exclusive
/// below) where `min_xi <= xi < L/3`, each error at least
/// [`XI_ERROR_FLOOR`] of its xi.
pub(super) fn xi_fit(
    points: &[(f64, Option<(f64, f64)>)],
    l: f64,
    min_xi: f64,
    rates: Option<(f64, f64)>,
) -> Result<power_law::Fit, String> {
    let usable: Vec<(f64, f64, f64)> = points
        .iter()
        .filter(|p| {
            rates.is_none_or(|(lo, hi)| p.0 > lo * (1.0 + 1e-9) && p.0 <= hi * (1.0 + 1e-9))
        })
        .filter_map(|&(g, xi)| Some((g, xi?)))
        .filter(|&(_, (xi, _))| xi.is_finite() && xi >= min_xi && xi < super::BOX_LIMIT * l)
        .map(|(g, (xi, e))| (g, xi, e.max(XI_ERROR_FLOOR * xi)))
        .collect();
    if usable.len() < 3 {
        return Err(format!(
            "only {} rates with {min_xi} <= xi < L/3 = {:.1}{}",
            usable.len(),
            super::BOX_LIMIT * l,
            rates.map_or(String::new(), |(lo, hi)| format!(
                " in {lo:e} < gdot <= {hi:e}"
            ))
        ));
    }
    power_law::fit(&usable)
}

/// `y` at `x` by log-log interpolation between the points around it.
fn log_interpolate(points: &[(f64, f64)], x: f64) -> Option<f64> {
    let mut p: Vec<(f64, f64)> = points
        .iter()
        .copied()
        .filter(|q| q.0 > 0.0 && q.1 > 0.0 && q.1.is_finite())
        .collect();
    p.sort_by(|a, b| a.0.total_cmp(&b.0));
    let i = p.iter().position(|q| q.0 >= x * (1.0 - 1e-9))?;
    if (p[i].0 / x - 1.0).abs() < 1e-9 {
        return Some(p[i].1);
    }
    let (a, b) = (*p.get(i.checked_sub(1)?)?, p[i]);
    let t = (x.ln() - a.0.ln()) / (b.0.ln() - a.0.ln());
    Some((a.1.ln() + t * (b.1.ln() - a.1.ln())).exp())
}

/// A run's spectral fits, each a function of the run.
type Way<'a> = &'a dyn Fn(&RunSummary) -> Option<PowerLaw>;

/// One way over the seeds of a rate.
fn over_seeds(runs: &[&RunSummary], way: Way) -> Option<(f64, f64)> {
    let v: Vec<(f64, f64)> = runs
        .iter()
        .filter_map(|r| way(r))
        .map(|f| (f.exponent, f.error))
        .collect();
    (!v.is_empty()).then(|| combine(&v))
}

/// A run's curves of displacement window `w` (None where its digest has none).
fn window(r: &RunSummary, w: f64) -> Option<&WindowCurves> {
    r.curves.windows.iter().find(|c| c.window == w)
}

/// The spectral exponents of the runs of one rate.
fn spectrum_row(rate: f64, runs: &[&RunSummary]) -> SpectrumRow {
    // None: not measured (no window); NaN: no minimum inside the box.
    let xi_at = |r: &RunSummary, w: f64| r.xi_u_windows.iter().find(|p| p.0 == w).map(|p| p.1);
    let thesis = |curve: &[(f64, f64)], xi: Option<f64>, l: f64| {
        (!curve.is_empty())
            .then(|| spectral_window::fit(curve, xi?, l).ok())
            .flatten()
    };
    let xi_v = |r: &RunSummary| r.xi;
    let eps = |w: f64| -> Ways {
        vec![
            over_seeds(runs, &|r| window_fit(r, w, |x| x.eps_kx)),
            over_seeds(runs, &|r| thesis(&window(r, w)?.s_eps_kx, xi_at(r, w), r.l)),
            over_seeds(runs, &|r| {
                thesis(&window(r, w)?.s_eps_spectral_kx, xi_at(r, w), r.l)
            }),
            over_seeds(runs, &|r| {
                thesis(&window(r, w)?.s_eps_spectral_kx_pooled, xi_at(r, w), r.l)
            }),
        ]
    };
    SpectrumRow {
        rate,
        vy: vec![
            over_seeds(runs, &|r| r.exponents.vy_kx),
            over_seeds(runs, &|r| thesis(&r.curves.s_vy_kx, xi_v(r), r.l)),
            over_seeds(runs, &|r| thesis(&r.curves.s_vy_kx_pooled, xi_v(r), r.l)),
        ],
        uy: vec![
            over_seeds(runs, &|r| window_fit(r, XI_U_WINDOW, |x| x.uy_kx)),
            over_seeds(runs, &|r| {
                thesis(&window(r, XI_U_WINDOW)?.s_uy_kx, xi_at(r, XI_U_WINDOW), r.l)
            }),
            over_seeds(runs, &|r| {
                thesis(
                    &window(r, XI_U_WINDOW)?.s_uy_kx_pooled,
                    xi_at(r, XI_U_WINDOW),
                    r.l,
                )
            }),
        ],
        eps_small: eps(crate::runs::EPS_SMALL_WINDOW),
        eps: eps(XI_U_WINDOW),
    }
}

/// One stress series of `points` with their D_e, as the yield-stress fits take it.
fn rate_data(points: &[RatePoint], stress: fn(&RatePoint) -> (f64, f64)) -> Vec<RateData> {
    points
        .iter()
        .map(|p| {
            let (s, e) = stress(p);
            RateData {
                rate: p.rate,
                stress: s,
                stress_error: e,
                d_e: p.d_e,
                d_e_error: p.d_e_error,
            }
        })
        .collect()
}

/// The thesis's protocol for a family: `points` its rates (all), `runs`
/// its runs, `fit_rates` the rates the stress fits see.
pub(super) fn fit_family(
    drag: Drag,
    l: f64,
    points: &[RatePoint],
    runs: &[&RunSummary],
    fit_rates: Option<(f64, f64)>,
) -> ProtocolFits {
    let fitted = super::fits::in_rates(points, fit_rates);
    let beta = thesis_beta(drag);
    let elastic_data = rate_data(&fitted, |p| (p.sigma, p.sigma_error));
    let elastic = yield_stress::estimate(&elastic_data, beta);
    let total =
        (drag == Drag::Pair && fitted.iter().any(|p| p.sigma_total.is_finite())).then(|| {
            yield_stress::estimate(
                &rate_data(&fitted, |p| (p.sigma_total, p.sigma_total_error)),
                beta,
            )
        });
    let xi_of = |f: fn(&RatePoint) -> Option<(f64, f64)>| -> Vec<(f64, Option<(f64, f64)>)> {
        points.iter().map(|p| (p.rate, f(p))).collect()
    };
    let xi_v = xi_fit(&xi_of(|p| p.xi), l, XI_MIN, None);
    let xi_u = if drag == Drag::Pair {
        xi_fit(&xi_of(|p| p.xi_u), l, XI_MIN, None)
    } else {
        xi_fit(&xi_of(|p| p.xi_u), l, 0.0, Some(XI_U_RATES))
    };
    let d_e = d_e_fit(drag, &fitted);
    let spectra = points
        .iter()
        .map(|p| {
            let at: Vec<&RunSummary> = runs.iter().copied().filter(|r| r.rate == p.rate).collect();
            spectrum_row(p.rate, &at)
        })
        .collect();
    let sy = thesis_sigma_y(drag);
    let xi_u_points: Vec<(f64, f64)> = points
        .iter()
        .filter_map(|p| Some((p.rate, p.xi_u?.0)))
        .collect();
    let stars: Vec<(f64, f64)> = points
        .iter()
        .filter_map(|p| Some((p.rate, p.dgamma_star?.0)))
        .collect();
    let units = Units {
        spread_same: yield_stress::t_eff_spread(&elastic_data, sy),
        spread_k_half: yield_stress::t_eff_spread(&elastic_data, 2.0 * sy),
        xi_u_same: log_interpolate(&xi_u_points, 1e-4),
        xi_u_k_half: log_interpolate(&xi_u_points, 2e-4),
        dgamma_star_same: log_interpolate(&stars, 1e-4),
        dgamma_star_k_half: log_interpolate(&stars, 2e-4),
    };
    ProtocolFits {
        elastic,
        total,
        xi_v,
        xi_u,
        d_e,
        spectra,
        units,
    }
}

/// D_e against the rate over the thesis's range of its law (see
/// [`PAIR_D_E_ABOVE`]).
fn d_e_fit(drag: Drag, points: &[RatePoint]) -> Result<power_law::Fit, String> {
    super::fits::d_e_fit(
        points
            .iter()
            .filter(|p| drag != Drag::Pair || p.rate > PAIR_D_E_ABOVE * (1.0 + 1e-9)),
    )
}

/// "v +- e" of an estimate, or why there is none.
fn sigma_cell(f: &Result<HbFit, String>) -> String {
    f.as_ref().map_or_else(
        |e| format!("n/a ({e})"),
        |f| format!("{:.3e} +- {:.1e}", f.sigma_y, f.sigma_y_error),
    )
}

fn way(v: Option<(f64, f64)>) -> String {
    match v {
        None => "-".into(),
        Some((v, _)) if v.is_nan() => "n/a".into(),
        Some((v, e)) => format!("{v:.2} +- {e:.2}"),
    }
}

/// The yield-stress table of one stress series.
fn yield_table(md: &mut String, what: &str, y: &YieldStress, drag: Drag) {
    use std::fmt::Write as _;
    let half = |v: f64, e: f64| format!("{:.3e} +- {:.1e}", v / 2.0, e / 2.0);
    let beta_name = if drag == Drag::Pair { "1/2" } else { "1/3" };
    let _ = writeln!(
        md,
        "Yield stress of {what}, three ways:\n\n\
         | estimate | sigma_y (k) | beta | chi2 / dof | k/2 reading: sigma_y / 2 | thesis |\n\
         | --- | --- | --- | --- | --- | --- |"
    );
    let row = |md: &mut String, name: &str, f: &Result<HbFit, String>, beta: String| {
        let (chi, halfv) = match f {
            Ok(f) => (
                format!("{:.2} / {}", f.chi2, f.dof),
                half(f.sigma_y, f.sigma_y_error),
            ),
            Err(_) => ("-".into(), "-".into()),
        };
        let _ = writeln!(
            md,
            "| {name} | {} | {beta} | {chi} | {halfv} | {:.1e} |",
            sigma_cell(f),
            thesis_sigma_y(drag)
        );
    };
    row(
        md,
        "free Herschel-Bulkley (durian's)",
        &y.free,
        y.free.as_ref().map_or("-".into(), |f| {
            format!("{:.3} +- {:.3}", f.beta, f.beta_error)
        }),
    );
    row(
        md,
        &format!("beta fixed at {beta_name}"),
        &y.fixed,
        format!(
            "{beta_name} (chi2 {} the free fit's)",
            y.delta_chi2.map_or("-".into(), |d| format!("+{d:.1} over"))
        ),
    );
    match &y.flattest {
        Ok(f) => {
            let _ = writeln!(
                md,
                "| flattest T_eff = D_e (sigma - sigma_y) | {} +- {:.1e} (bootstrap, {} draws) | - | T_eff max/min {:.3} | {} | {:.1e} |",
                // The scan runs over 0 <= sigma_y < min sigma: at its lower
                // end no positive yield stress flattens T_eff.
                if f.sigma_y == 0.0 {
                    "0 (the lower end of the scan)".to_string()
                } else {
                    format!("{:.3e}", f.sigma_y)
                },
                f.sigma_y_error,
                f.draws,
                f.spread,
                half(f.sigma_y, f.sigma_y_error),
                thesis_sigma_y(drag)
            );
        }
        Err(e) => {
            let _ = writeln!(md, "| flattest T_eff | n/a ({e}) | | | | |");
        }
    }
    md.push('\n');
}

/// The family's rates in the thesis's units under the k/2 hypothesis: our
/// run at gdot is its run at gdot / 2, with half the stress; strains and
/// lengths are the same, so every exponent is too. The Herschel-Bulkley
/// fit becomes sigma_y / 2, A 2^(beta - 1), beta.
fn units_table(md: &mut String, points: &[RatePoint], y: &YieldStress) {
    use std::fmt::Write as _;
    let cell = |v: Option<(f64, f64)>| match v {
        Some((v, e)) if v.is_finite() => format!("{v:.2} +- {e:.2}"),
        Some(_) => "no minimum".into(),
        None => "-".into(),
    };
    let _ = writeln!(
        md,
        "In the thesis's units under the k/2 hypothesis (rate and stress halved):\n\n\
         | gdot (thesis's units) | sigma | D_e | xi (C_vy) | xi (C_uy, 1%) | dgamma* |\n\
         | --- | --- | --- | --- | --- | --- |"
    );
    for q in points {
        let _ = writeln!(
            md,
            "| {:.1e} | {:.4e} +- {:.1e} | {:.3} +- {:.3} | {} | {} | {} |",
            q.rate / 2.0,
            q.sigma / 2.0,
            q.sigma_error / 2.0,
            q.d_e,
            q.d_e_error,
            cell(q.xi),
            cell(q.xi_u),
            q.dgamma_star
                .filter(|d| d.0.is_finite())
                .map_or("-".into(), |d| format!("{:.2e}", d.0)),
        );
    }
    if let Ok(f) = &y.free {
        let t = in_thesis_units(f);
        let _ = writeln!(
            md,
            "\nIts free Herschel-Bulkley fit there: sigma_y = {:.3e} +- {:.1e}, A = {:.4} +- {:.4}, beta = {:.3} +- {:.3}.",
            t.sigma_y, t.sigma_y_error, t.a, t.a_error, t.beta, t.beta_error
        );
    }
    md.push('\n');
}

/// A Herschel-Bulkley fit of ours in the thesis's units under the k/2
/// hypothesis: sigma'(gdot) = sigma(2 gdot) / 2 = sigma_y / 2 + A 2^(beta - 1) gdot^beta.
fn in_thesis_units(f: &HbFit) -> HbFit {
    let scale = 2f64.powf(f.beta - 1.0);
    HbFit {
        sigma_y: f.sigma_y / 2.0,
        sigma_y_error: f.sigma_y_error / 2.0,
        a: f.a * scale,
        a_error: f.a_error * scale,
        rate_min: f.rate_min / 2.0,
        rate_max: f.rate_max / 2.0,
        ..*f
    }
}

/// The family's section of the thesis's protocol.
pub(super) fn section(
    md: &mut String,
    name: &str,
    drag: Drag,
    l: f64,
    points: &[RatePoint],
    durian: &super::fits::FamilyFits,
    p: &ProtocolFits,
) {
    use super::tables::fitted;
    use std::fmt::Write as _;
    let _ = writeln!(md, "### {name} (L = {l:.2}): the thesis's protocol\n");
    if drag == Drag::Pair {
        yield_table(
            md,
            "the elastic stress sigma_xy (durian's flow curve)",
            &p.elastic,
            drag,
        );
        match &p.total {
            Some(t) => yield_table(
                md,
                "the whole stress sigma_xy + sigma_drag_xy (the thesis's)",
                t,
                drag,
            ),
            None => {
                let _ = writeln!(
                    md,
                    "The whole stress sigma_xy + sigma_drag_xy is not in these runs' digests (written before version 2): cannot be fitted.\n"
                );
            }
        }
    } else {
        yield_table(md, "sigma_xy", &p.elastic, drag);
    }
    let u = &p.units;
    let sy = thesis_sigma_y(drag);
    let opt = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.2}"));
    let _ = writeln!(
        md,
        "Stress convention. With tau_D = b/k, a model with k/2 where we have k gives sigma(gdot) = sigma_ours(2 gdot) / 2 \
         (tested: `sim/tests/physics.rs`, k = 0.5 at gdot against k = 1 at 2 gdot): its sigma_y is half ours, its lengths at gdot \
         are ours at 2 gdot. The evidence: the k/2 column above against the thesis's sigma_y = {sy:.1e}; T_eff over the fitted \
         rates has max/min {} at sigma_y = {sy:.1e} (the conventions equal) and {} at sigma_y = {:.1e} (the k/2 reading); \
         xi(C_uy, 1%) is {} at gdot = 1e-4 and {} at 2e-4, where the thesis has about {XI_U_AT_1E4} at 1e-4 (its section 4.2); \
         dgamma* (particles) is {} at 1e-4 and {} at 2e-4, where the thesis has about 1e-2 at and below 1e-4 (Fig 4.5).\n",
        if u.spread_same.is_finite() {
            format!("{:.2}", u.spread_same)
        } else {
            "infinite (T_eff < 0 at some rate)".into()
        },
        if u.spread_k_half.is_finite() {
            format!("{:.2}", u.spread_k_half)
        } else {
            "infinite (T_eff < 0 at some rate)".into()
        },
        2.0 * sy,
        opt(u.xi_u_same),
        opt(u.xi_u_k_half),
        u.dgamma_star_same
            .map_or("-".into(), |v| format!("{v:.2e}")),
        u.dgamma_star_k_half
            .map_or("-".into(), |v| format!("{v:.2e}")),
    );
    units_table(md, points, &p.elastic);
    let _ = writeln!(
        md,
        "| power law | durian's protocol | the thesis's protocol |\n| --- | --- | --- |\n\
         | xi (C_vy) ~ gdot^a | {} | {} (xi >= {XI_MIN}: section 3.2) |\n\
         | xi (C_uy, 1%) ~ gdot^a | {} | {} ({}) |\n\
         | D_e ~ gdot^a | {} | {} ({}) |\n",
        fitted(&durian.xi_v),
        fitted(&p.xi_v),
        fitted(&durian.xi_u),
        fitted(&p.xi_u),
        if drag == Drag::Pair {
            format!("xi >= {XI_MIN}")
        } else {
            format!(
                "{:e} < gdot <= {:e}: section 4.2",
                XI_U_RATES.0, XI_U_RATES.1
            )
        },
        fitted(&durian.d_e),
        fitted(&p.d_e),
        if drag == Drag::Pair {
            format!("gdot > {PAIR_D_E_ABOVE:e}: chapter 5")
        } else {
            "every rate: section 4.1".into()
        },
    );
    let _ = writeln!(
        md,
        "Durian's xi fits take every rate below L/3 with the seeds' spread as error (5% where none); the thesis's also need \
         xi >= {XI_MIN} or its rate range, and every error is at least {:.0}% of xi.\n",
        XI_ERROR_FLOOR * 100.0
    );
    let _ = writeln!(
        md,
        "Spectral exponents: durian's window 0.5 <= k <= 2.5 (\"d\"); the thesis's 2 pi / xi <= k <= {} (\"t\", xi of the run: C_vy \
         for S_vy, C_uy of the window for S_uy and S_eps); \"pooled\" averages the power before normalising (appendix C, eqs. C.10-C.11) \
         where durian normalises each frame; S_eps by central differences (\"fd\") or spectral derivatives (\"sp\").\n\n\
         | gdot | S_vy d | S_vy t | S_vy t pooled | S_uy 1% d | S_uy 1% t | S_uy 1% t pooled |\n\
         | --- | --- | --- | --- | --- | --- | --- |",
        spectral_window::K_MAX
    );
    let rows = |md: &mut String, ways: fn(&SpectrumRow) -> Ways| {
        for r in &p.spectra {
            let cells: Vec<String> = ways(r).into_iter().map(way).collect();
            let _ = writeln!(md, "| {:e} | {} |", r.rate, cells.join(" | "));
        }
    };
    rows(md, |r| [r.vy.clone(), r.uy.clone()].concat());
    let _ = writeln!(
        md,
        "\n| gdot | S_eps 0.1% d | fd t | sp t | sp t pooled | S_eps 1% d | fd t | sp t | sp t pooled |\n\
         | --- | --- | --- | --- | --- | --- | --- | --- | --- |"
    );
    rows(md, |r| [r.eps_small.clone(), r.eps.clone()].concat());
    let _ = writeln!(
        md,
        "\n\"-\": no window (2 pi / xi leaves less than a factor {} below k = {}) or no curve in the digest.\n\n\
         C'_vy following particles (durian's, vacf) and at fixed points (the thesis's eq. 4.1, velocity_field):\n\n\
         | gdot | dgamma* particles | dgamma* fixed points | C'_vy(1e-2) particles | C'_vy(1e-2) fixed points |\n\
         | --- | --- | --- | --- | --- |",
        spectral_window::MIN_SPAN,
        spectral_window::K_MAX
    );
    let star = |v: Option<(f64, f64)>| match v {
        None => "-".to_string(),
        Some((v, _)) if v.is_nan() => "beyond 0.5".to_string(),
        Some((v, e)) => format!("{v:.2e} +- {e:.1e}"),
    };
    for q in points {
        let _ = writeln!(
            md,
            "| {:e} | {} | {} | {} | {} |",
            q.rate,
            star(q.dgamma_star),
            star(q.dgamma_star_eulerian),
            way(q.c_prime_at_1pct),
            way(q.c_prime_eulerian_at_1pct)
        );
    }
    md.push('\n');
}

impl ProtocolFits {
    /// The family's entry of report.json's `thesis_protocol`.
    pub fn json(&self, drag: Drag, n: u64, l: f64) -> Value {
        let hb = |f: &Result<HbFit, String>| {
            f.as_ref()
                .ok()
                .map(|f| serde_json::to_value(f).expect("serialises"))
        };
        let ys = |y: &YieldStress| {
            json!({
                "free": hb(&y.free), "fixed_beta": y.beta, "fixed": hb(&y.fixed),
                "delta_chi2": y.delta_chi2,
                "flattest_t_eff": y.flattest.as_ref().ok(),
            })
        };
        let fit = |f: &Result<power_law::Fit, String>| {
            f.as_ref()
                .ok()
                .map(|f| serde_json::to_value(f).expect("serialises"))
        };
        json!({
            "drag": drag, "n": n, "l": l,
            "yield_stress": ys(&self.elastic),
            "yield_stress_total": self.total.as_ref().map(ys),
            "xi_exponent": fit(&self.xi_v),
            "xi_u_exponent": fit(&self.xi_u),
            "d_e_exponent": fit(&self.d_e),
            "units": {
                "t_eff_spread_at_thesis_sigma_y": self.units.spread_same,
                "t_eff_spread_at_twice_thesis_sigma_y": self.units.spread_k_half,
                "xi_u_at_1e-4": self.units.xi_u_same,
                "xi_u_at_2e-4": self.units.xi_u_k_half,
                "dgamma_star_at_1e-4": self.units.dgamma_star_same,
                "dgamma_star_at_2e-4": self.units.dgamma_star_k_half,
            },
            "spectra": self.spectra.iter().map(|r| json!({
                "rate": r.rate, "vy": r.vy, "uy": r.uy, "eps_small": r.eps_small, "eps": r.eps,
            })).collect::<Vec<_>>(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_thesis_xi_fit_leaves_out_short_lengths_and_has_no_zero_errors() {
        let l = 160.0;
        // xi = gdot^(-1/3) with 3% noise, exact zero spreads; below
        // xi = 5 a flatter branch (the particle scale) that durian's fit took.
        let mut rng = durian_schema::rng::Rng::new(8);
        let rates = [
            1e-1, 3e-2, 1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 3e-6, 1e-6,
        ];
        let points: Vec<(f64, Option<(f64, f64)>)> = rates
            .iter()
            .map(|&g: &f64| {
                let xi = g.powf(-1.0 / 3.0);
                let xi = if xi < 5.0 {
                    3.0 + 0.3 * xi
                } else {
                    xi * (1.0 + 0.03 * rng.normal())
                };
                (g, Some((xi, 0.0)))
            })
            .collect();
        let f = xi_fit(&points, l, XI_MIN, None).unwrap();
        assert!(
            (f.exponent + 1.0 / 3.0).abs() < 3.0 * f.exponent_error,
            "{f:?}"
        );
        assert!(f.exponent_error > 0.0 && f.chi2.is_finite());
        let all = super::super::fits::xi_fit(&points, l).unwrap();
        assert!(
            all.exponent > f.exponent + 0.02,
            "the short branch flattens: {all:?}"
        );
        // The rate range of C_uy: 1e-6 excluded, 1e-4 included.
        // (In a box where 1e-6's xi = 100 is below L/3.)
        let ranged = xi_fit(&points, 320.0, 0.0, Some(XI_U_RATES)).unwrap();
        assert_eq!((ranged.points, ranged.x_min, ranged.x_max), (4, 3e-6, 1e-4));
    }

    #[test]
    fn the_thesis_d_e_fit_of_pair_drag_leaves_out_the_plateau() {
        // D_e = gdot^-1/2 above 1e-4, a plateau at and below it (the box).
        let rates = [1e-1, 3e-2, 1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5, 1e-5];
        let points: Vec<RatePoint> = rates
            .iter()
            .map(|&g: &f64| {
                let d = g.max(1e-4).powf(-0.5);
                RatePoint {
                    d_e: d,
                    d_e_error: 0.02 * d,
                    ..RatePoint::empty(g)
                }
            })
            .collect();
        let pair = d_e_fit(Drag::Pair, &points).unwrap();
        assert_eq!((pair.points, pair.x_min, pair.x_max), (6, 3e-4, 1e-1));
        assert!((pair.exponent + 0.5).abs() < 1e-9, "{pair:?}");
        // Mean drag's law spans every rate: the plateau is in its fit.
        let mean = d_e_fit(Drag::Mean, &points).unwrap();
        assert_eq!(mean.points, 9);
        assert!(mean.exponent > -0.45, "{mean:?}");
    }

    #[test]
    fn a_flow_curve_in_the_thesis_units_is_the_fit_of_the_rescaled_curve() {
        use crate::herschel_bulkley::{FlowPoint, fit};
        let ours = |g: f64| 2.2e-3 + 0.03 * g.powf(0.4);
        let rates = [1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5, 1e-5];
        let point = |g: f64, s: f64| FlowPoint {
            rate: g,
            stress: s,
            error: 1e-3 * s,
        };
        let f = fit(&rates.iter().map(|&g| point(g, ours(g))).collect::<Vec<_>>()).unwrap();
        // The thesis's run at gdot is ours at 2 gdot with half the stress.
        let direct = fit(&rates
            .iter()
            .map(|&g| point(g / 2.0, ours(g) / 2.0))
            .collect::<Vec<_>>())
        .unwrap();
        let t = in_thesis_units(&f);
        for (a, b) in [
            (t.sigma_y, direct.sigma_y),
            (t.a, direct.a),
            (t.beta, direct.beta),
        ] {
            assert!((a / b - 1.0).abs() < 1e-6, "{a} against {b}");
        }
        assert!((t.sigma_y - 1.1e-3).abs() < 1e-9);
    }

    #[test]
    fn lengths_at_a_rate_between_two_measured_ones_are_read_log_log() {
        let p = [(1e-4, 6.0), (3e-4, 6.0 * 3f64.powf(-1.0 / 3.0))];
        let v = log_interpolate(&p, 2e-4).unwrap();
        assert!((v - 6.0 * 2f64.powf(-1.0 / 3.0)).abs() < 1e-9, "{v}");
        assert_eq!(log_interpolate(&p, 1e-4), Some(6.0));
        assert_eq!(log_interpolate(&p, 1e-3), None);
    }
}
