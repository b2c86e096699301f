//! The families of curves: one curve per rate (the mean over its seeds) of
//! each drag law at its largest size, fast to slow, of P(Gamma), C_vy(x),
//! <dy^2>/(2 dgamma), S_vy(kx), P(|dv_y|) and its gdot^(2/3) collapse, and
//! C'_vy; a rate has one colour (a ramp over the rates), pair drag is
//! dashed.

use crate::plots::Series;
use crate::power_law::local_slopes;
use crate::runs::{Curves, EPS_SMALL_WINDOW, RunSummary, WindowCurves, XI_U_WINDOW};
use durian_schema::choices::Drag;
use std::collections::BTreeMap;
use std::path::Path;

/// The pointwise mean of the seeds' curves where they share one x grid
/// (same size and analyzer settings), else the first seed's curve.
pub(super) fn mean_curve(curves: &[Vec<(f64, f64)>]) -> Vec<(f64, f64)> {
    let curves: Vec<&Vec<(f64, f64)>> = curves.iter().filter(|c| !c.is_empty()).collect();
    let Some(first) = curves.first() else {
        return Vec::new();
    };
    let same_grid = curves.iter().all(|c| {
        c.len() == first.len()
            && c.iter()
                .zip(first.iter())
                .all(|(a, b)| (a.0 - b.0).abs() <= 1e-9 * b.0.abs().max(1.0))
    });
    if !same_grid {
        return first.to_vec();
    }
    (0..first.len())
        .map(|k| {
            let y = curves.iter().map(|c| c[k].1).sum::<f64>() / curves.len() as f64;
            (first[k].0, y)
        })
        .collect()
}

/// Picks one curve of a run's.
type Pick = fn(&Curves) -> &Vec<(f64, f64)>;

/// The curves of the families, in the order of [`PLOTS`].
const CURVES: [Pick; 7] = [
    |c| &c.p_gamma,
    |c| &c.c_vy,
    |c| &c.msd,
    |c| &c.s_vy_kx,
    |c| &c.p_dvy,
    |c| &c.p_dvy_scaled,
    |c| &c.c_prime_vy,
];

/// (stem, title, x label, y label, log axes) of each family plot.
pub(super) const PLOTS: [(&str, &str, &str, &str, bool); 7] = [
    ("p_gamma", "P(Gamma)", "Gamma", "P(Gamma)", true),
    ("c_vy", "C_vy(x) / C_vy(1)", "x", "C_vy(x) / C_vy(1)", false),
    (
        "msd",
        "<dy^2> / (2 dgamma)",
        "dgamma",
        "<dy^2> / (2 dgamma)",
        true,
    ),
    ("spectra", "S_vy along kx", "kx", "S_vy", true),
    ("p_dvy", "P(|dv_y|)", "|dv_y|", "P(|dv_y|)", true),
    (
        "p_dvy_scaled",
        "P(|dv_y| / gdot^(2/3)) (thesis Fig 3.4: one curve for gdot >= 1e-6)",
        "|dv_y| / gdot^(2/3)",
        "P",
        true,
    ),
    (
        "c_prime_vy",
        "C'_vy(dgamma), 1/e at dgamma*",
        "dgamma",
        "C'_vy",
        false,
    ),
];

/// A curve of a displacement window a digest keeps (empty without it).
fn in_window(
    c: &Curves,
    window: f64,
    pick: fn(&WindowCurves) -> &Vec<(f64, f64)>,
) -> Vec<(f64, f64)> {
    c.windows
        .iter()
        .find(|w| w.window == window)
        .map_or_else(Vec::new, |w| pick(w).clone())
}

/// The local slopes are fitted over a factor 1.5 in k: at L = 160 the k
/// grid is 0.04 apart and the three-point chord is mostly noise.
const SLOPE_SPAN: f64 = 1.5;

/// Past k = 3 the grid's interpolation and Nyquist dominate the slope.
const SLOPE_K_MAX: f64 = 3.0;

/// Picks one curve of a run's, owned.
type PickOwned = fn(&Curves) -> Vec<(f64, f64)>;

/// The plots of the thesis's protocol: (stem, title, x label, y label, log
/// y, whether the local slope d ln y / d ln x of the seeds' mean is drawn
/// instead of the curve, the curve). Their x axes are logarithmic.
pub(super) const PROTOCOL_PLOTS: [(&str, &str, &str, &str, bool, bool, PickOwned); 5] = [
    (
        "local_slope_s_vy",
        "local slope of S_vy(kx) (thesis: -2; its window 2 pi / xi .. 1.2)",
        "kx",
        "d ln S_vy / d ln k",
        false,
        true,
        // Per frame where a digest predates the pooled spectra (version 1).
        |c| {
            if c.s_vy_kx_pooled.is_empty() {
                c.s_vy_kx.clone()
            } else {
                c.s_vy_kx_pooled.clone()
            }
        },
    ),
    (
        "local_slope_s_uy",
        "local slope of S_uy(kx), 1% (thesis: -2.7)",
        "kx",
        "d ln S_uy / d ln k",
        false,
        true,
        |c| in_window(c, XI_U_WINDOW, |w| &w.s_uy_kx_pooled),
    ),
    (
        "local_slope_s_eps",
        "local slope of S_eps(kx), 1%, spectral derivative (thesis: -0.7 at 1e-5)",
        "kx",
        "d ln S_eps / d ln k",
        false,
        true,
        |c| in_window(c, XI_U_WINDOW, |w| &w.s_eps_spectral_kx_pooled),
    ),
    (
        "local_slope_s_eps_small",
        "local slope of S_eps(kx), 0.1%, spectral derivative (thesis: flat, 0, at 1e-5)",
        "kx",
        "d ln S_eps / d ln k",
        false,
        true,
        |c| in_window(c, EPS_SMALL_WINDOW, |w| &w.s_eps_spectral_kx_pooled),
    ),
    (
        "c_prime_vy_eulerian",
        "C'_vy(dgamma) at fixed points (thesis eq. 4.1), 1/e at dgamma*",
        "dgamma",
        "C'_vy",
        false,
        false,
        |c| c.c_prime_vy_eulerian.clone(),
    ),
];

/// Writes the family plots of `runs` into `out`; returns the protocol
/// plots written (one whose curves no digest has is left out).
pub(super) fn write_families(runs: &[RunSummary], out: &Path) -> Result<Vec<&'static str>, String> {
    let mut families: [Vec<Series>; 7] = Default::default();
    let mut protocol: [Vec<Series>; 5] = Default::default();
    let largest = |drag: Drag| runs.iter().filter(|r| r.drag == drag).map(|r| r.n).max();
    let mut groups: BTreeMap<(Drag, u64), Vec<&RunSummary>> = BTreeMap::new();
    for r in runs.iter().filter(|r| Some(r.n) == largest(r.drag)) {
        groups
            .entry((r.drag, r.rate.to_bits()))
            .or_default()
            .push(r);
    }
    let mut groups: Vec<Vec<&RunSummary>> = groups.into_values().collect();
    groups.sort_by(|a, b| {
        a[0].drag
            .cmp(&b[0].drag)
            .then(b[0].rate.total_cmp(&a[0].rate))
    });
    let mut rates: Vec<f64> = groups.iter().map(|g| g[0].rate).collect();
    rates.sort_by(|a, b| b.total_cmp(a));
    rates.dedup();
    for seeds in &groups {
        let r = seeds[0];
        let style = Series {
            label: format!(
                "{} N{} gdot {:e} ({} seeds)",
                r.drag,
                r.n,
                r.rate,
                seeds.len()
            ),
            color: Some(crate::plots::ramp(
                rates.iter().position(|&g| g == r.rate).unwrap_or(0),
                rates.len(),
            )),
            dashed: r.drag == Drag::Pair,
            ..Default::default()
        };
        for (family, plot) in protocol.iter_mut().zip(PROTOCOL_PLOTS) {
            let mean = mean_curve(
                &seeds
                    .iter()
                    .map(|r| (plot.6)(&r.curves))
                    .collect::<Vec<_>>(),
            );
            family.push(Series {
                points: if plot.5 {
                    local_slopes(&mean, SLOPE_SPAN)
                        .into_iter()
                        .filter(|p| p.0 <= SLOPE_K_MAX)
                        .collect()
                } else {
                    mean
                },
                label: style.label.clone(),
                ..style
            });
        }
        for (family, curve) in families.iter_mut().zip(CURVES) {
            family.push(Series {
                points: mean_curve(
                    &seeds
                        .iter()
                        .map(|r| curve(&r.curves).clone())
                        .collect::<Vec<_>>(),
                ),
                label: style.label.clone(),
                ..style
            });
        }
    }
    let mut plots: Vec<super::Figure> = PLOTS
        .into_iter()
        .zip(families)
        .map(|((stem, title, x, y, log), series)| (stem, title, x, y, (log, log), series))
        .collect();
    let mut written = Vec::new();
    for ((stem, title, x, y, log_y, _, _), series) in PROTOCOL_PLOTS.into_iter().zip(protocol) {
        if series.iter().any(|s| !s.points.is_empty()) {
            written.push(stem);
            plots.push((stem, title, x, y, (true, log_y), series));
        }
    }
    super::write_figures(out, plots)?;
    Ok(written)
}

#[cfg(test)]
mod tests {
    #[test]
    fn seeds_average_pointwise_on_one_grid_and_not_across_grids() {
        let a = vec![(1.0, 2.0), (2.0, 4.0)];
        let b = vec![(1.0, 4.0), (2.0, 8.0)];
        assert_eq!(
            super::mean_curve(&[a.clone(), b, vec![]]),
            vec![(1.0, 3.0), (2.0, 6.0)]
        );
        let other = vec![(1.5, 4.0), (2.0, 8.0)];
        assert_eq!(super::mean_curve(&[a.clone(), other]), a);
        assert!(super::mean_curve(&[]).is_empty());
    }
}
