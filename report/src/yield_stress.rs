//! The yield stress three ways, each with an error: the free
//! Herschel-Bulkley fit, the fit at the thesis's fixed exponent, and the
//! sigma_y that makes T_eff = D_e (sigma - sigma_y) flattest. The first two
//! take their errors from the fit's covariance; the third, which is no
//! least-squares fit, from a parametric bootstrap: each rate's stress and
//! D_e drawn from normals of their own errors (the seeds' spread, or the
//! block error of a single run), the flattest sigma_y found again, and the
//! spread of those taken as its error.

use crate::effective_temperature::{self, Flattest, StressAndDiffusion};
use crate::herschel_bulkley::{self, FlowPoint, HbFit};
use durian_schema::rng::Rng;

/// One rate: the stress and D_e with their errors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RateData {
    pub rate: f64,
    pub stress: f64,
    pub stress_error: f64,
    pub d_e: f64,
    pub d_e_error: f64,
}

/// The three estimates.
#[derive(Clone, Debug)]
pub struct YieldStress {
    pub free: Result<HbFit, String>,
    /// At the exponent `beta`.
    pub fixed: Result<HbFit, String>,
    pub beta: f64,
    /// chi2 of the fixed fit less the free one's: how strongly the data
    /// refuse `beta` (one degree of freedom: 4 is two standard errors).
    pub delta_chi2: Option<f64>,
    pub flattest: Result<FlattestWithError, String>,
}

/// The flattest T_eff's sigma_y with its bootstrap error.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct FlattestWithError {
    pub sigma_y: f64,
    pub sigma_y_error: f64,
    /// max / min of T_eff over the rates at that sigma_y.
    pub spread: f64,
    pub draws: usize,
}

/// Bootstrap draws for the flattest T_eff's error.
pub const DRAWS: usize = 400;

/// The three estimates over `points` (the rates to fit), the fixed fit at
/// exponent `beta`.
pub fn estimate(points: &[RateData], beta: f64) -> YieldStress {
    let flow: Vec<FlowPoint> = points
        .iter()
        .filter(|p| p.stress.is_finite() && p.stress_error > 0.0)
        .map(|p| FlowPoint {
            rate: p.rate,
            stress: p.stress,
            error: p.stress_error,
        })
        .collect();
    let free = herschel_bulkley::fit(&flow);
    let fixed = herschel_bulkley::fit_fixed_beta(&flow, beta);
    let delta_chi2 = match (&free, &fixed) {
        (Ok(a), Ok(b)) => Some(b.chi2 - a.chi2),
        _ => None,
    };
    YieldStress {
        free,
        fixed,
        beta,
        delta_chi2,
        flattest: flattest_with_error(points),
    }
}

/// The rates of `points` with a stress and a positive D_e: those with a T_eff.
fn with_d_e(points: &[RateData]) -> Vec<&RateData> {
    points
        .iter()
        .filter(|p| p.stress.is_finite() && p.d_e.is_finite() && p.d_e > 0.0)
        .collect()
}

fn measured(points: &[&RateData]) -> Vec<StressAndDiffusion> {
    points
        .iter()
        .map(|p| StressAndDiffusion {
            stress: p.stress,
            d_e: p.d_e,
        })
        .collect()
}

/// T_eff's max/min over the rates of `points` that have one, at `sigma_y`.
pub fn t_eff_spread(points: &[RateData], sigma_y: f64) -> f64 {
    effective_temperature::spread(&measured(&with_d_e(points)), sigma_y)
}

/// The flattest T_eff over `points` with D_e measured, and its error by
/// [`DRAWS`] parametric bootstrap draws (a fixed seed: the report is
/// reproducible).
pub fn flattest_with_error(points: &[RateData]) -> Result<FlattestWithError, String> {
    let usable = with_d_e(points);
    // Two rates are always made flat by some sigma_y: no test of the claim.
    if usable.len() < 3 {
        return Err(format!(
            "T_eff's flatness needs at least 3 rates with stress and D_e, got {}",
            usable.len()
        ));
    }
    let Flattest { sigma_y, spread } = effective_temperature::flattest(&measured(&usable))?;
    let mut rng = Rng::new(20);
    let mut values = Vec::with_capacity(DRAWS);
    for _ in 0..DRAWS {
        let pts: Vec<StressAndDiffusion> = usable
            .iter()
            .map(|p| StressAndDiffusion {
                stress: p.stress + p.stress_error.max(0.0) * rng.normal(),
                d_e: p.d_e + p.d_e_error.max(0.0) * rng.normal(),
            })
            .collect();
        // A draw with a non-positive D_e or stress has no T_eff: skipped.
        if let Ok(f) = effective_temperature::flattest(&pts) {
            values.push(f.sigma_y);
        }
    }
    if values.len() < DRAWS / 2 {
        return Err(format!(
            "only {} of {DRAWS} bootstrap draws had a positive stress and D_e at every rate",
            values.len()
        ));
    }
    let mean = values.iter().sum::<f64>() / values.len() as f64;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (values.len() - 1) as f64;
    Ok(FlattestWithError {
        sigma_y,
        sigma_y_error: var.sqrt(),
        spread,
        draws: values.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// sigma = 2.2e-3 + 0.02 gdot^(1/3) and D_e = T / (sigma - sigma_y) with
    /// T = 1e-4, at 1% noise on both.
    fn flow(noise: f64, seed: u64) -> Vec<RateData> {
        let mut rng = Rng::new(seed);
        [1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 3e-6, 1e-6]
            .iter()
            .map(|&g: &f64| {
                let s = 2.2e-3 + 0.02 * g.powf(1.0 / 3.0);
                let d = 1e-4 / (s - 2.2e-3);
                RateData {
                    rate: g,
                    stress: s * (1.0 + noise * rng.normal()),
                    stress_error: noise * s,
                    d_e: d * (1.0 + noise * rng.normal()),
                    d_e_error: noise * d,
                }
            })
            .collect()
    }

    #[test]
    fn a_flow_curve_with_a_known_yield_stress_gives_it_three_ways() {
        // Errors of 1e-9 (a fit needs them positive): the exact answer.
        let y = estimate(&flow(1e-9, 1), 1.0 / 3.0);
        let free = y.free.unwrap();
        let fixed = y.fixed.unwrap();
        let flat = y.flattest.unwrap();
        for (how, v) in [
            ("free", free.sigma_y),
            ("fixed", fixed.sigma_y),
            ("flattest", flat.sigma_y),
        ] {
            assert!((v / 2.2e-3 - 1.0).abs() < 1e-4, "{how}: {v}");
        }
        assert!((free.beta - 1.0 / 3.0).abs() < 1e-6);
        assert!(y.delta_chi2.unwrap().abs() < 10.0, "{:?}", y.delta_chi2);
        assert!(flat.spread < 1.0 + 1e-3, "{flat:?}");
        assert!(flat.sigma_y_error < 1e-9, "{flat:?}");
    }

    #[test]
    fn the_bootstrap_error_of_the_flattest_yield_stress_is_its_scatter_over_noise() {
        // The error one data set's bootstrap gives against the scatter of
        // the estimate over many independent data sets: the same within 40%.
        let one = flattest_with_error(&flow(0.01, 1)).unwrap();
        let estimates: Vec<f64> = (2..42)
            .map(|s| flattest_with_error(&flow(0.01, s)).unwrap().sigma_y)
            .collect();
        let mean = estimates.iter().sum::<f64>() / estimates.len() as f64;
        let scatter = (estimates.iter().map(|v| (v - mean).powi(2)).sum::<f64>()
            / (estimates.len() - 1) as f64)
            .sqrt();
        assert!((mean / 2.2e-3 - 1.0).abs() < 0.05, "{mean}");
        let ratio = one.sigma_y_error / scatter;
        assert!(
            (0.6..1.4).contains(&ratio),
            "bootstrap {} against scatter {scatter}",
            one.sigma_y_error
        );
    }

    #[test]
    fn a_wrong_fixed_exponent_shows_as_a_large_chi2_increase() {
        let y = estimate(&flow(0.01, 3), 0.5);
        assert!(y.delta_chi2.unwrap() > 25.0, "{:?}", y.delta_chi2);
        let y = estimate(&flow(0.01, 3), 1.0 / 3.0);
        assert!(y.delta_chi2.unwrap() < 9.0, "{:?}", y.delta_chi2);
    }
}
