//! Runs grouped by drag law and size and combined over seeds at each rate:
//! what the report's fits and tables are made of.

use super::digest_file::{EPS_SMALL_WINDOW, RunSummary, WindowExponents, XI_U_WINDOW};
use durian_analyzers::power_law::PowerLaw;
use durian_schema::choices::Drag;
use std::collections::BTreeMap;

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

impl RatePoint {
    /// A point at `rate` with nothing measured (zeros and None), for tests
    /// to fill in what they need.
    #[cfg(test)]
    pub fn empty(rate: f64) -> Self {
        Self {
            rate,
            seeds: 2,
            sigma: 0.0,
            sigma_error: 0.0,
            d_e: 0.0,
            d_e_error: 0.0,
            xi: None,
            xi_u: None,
            dgamma_star: None,
            first_lag: None,
            c_prime_at_1pct: None,
            dgamma_star_eulerian: None,
            c_prime_eulerian_at_1pct: None,
            sigma_total: 0.0,
            sigma_total_error: 0.0,
            vy_kx: None,
            uy_kx: None,
            eps_kx_small: None,
            eps_kx: None,
        }
    }
}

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
