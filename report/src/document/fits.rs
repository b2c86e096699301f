//! The fits of one (drag law, N) family across rates: Herschel-Bulkley on
//! the flow curve, power laws of xi (from C_vy and from the 1% C_uy) and
//! of D_e, and T_eff = D_e (sigma - sigma_y).

use crate::herschel_bulkley::{self, FlowPoint, HbFit};
use crate::power_law;
use crate::runs::RatePoint;
use durian_schema::choices::Drag;
use serde_json::{Value, json};

/// A correlation length at or above this fraction of L is box-limited: its
/// first minimum sits where C(x) is already flattened by the periodic images
/// (at most L/2), so it measures the box, not the rate; such rates are shown
/// but left out of the xi fits (the thesis's quasi-static plateau xi ~ L).
pub const BOX_LIMIT: f64 = 1.0 / 3.0;

/// A power law of xi against the rate over the rates where xi is measured
/// and below the box limit; the error is the seeds' spread, else 5%.
pub(super) fn xi_fit(
    points: &[(f64, Option<(f64, f64)>)],
    l: f64,
) -> Result<power_law::Fit, String> {
    let points: Vec<(f64, (f64, f64))> = points
        .iter()
        .filter_map(|&(g, xi)| Some((g, xi?)))
        .collect();
    if points.is_empty() {
        return Err("no run has this analyzer's results".into());
    }
    let usable: Vec<(f64, f64, f64)> = points
        .iter()
        .filter(|p| p.1.0.is_finite() && p.1.0 > 0.0 && p.1.0 < BOX_LIMIT * l)
        .map(|&(g, (xi, e))| (g, xi, if e > 0.0 { e } else { 0.05 * xi }))
        .collect();
    if usable.len() < 3 {
        return Err(format!(
            "only {} of {} rates have a minimum below L/3 = {:.1}: box-limited at this L",
            usable.len(),
            points.len(),
            BOX_LIMIT * l
        ));
    }
    power_law::fit(&usable)
}

/// The points whose rate is in `fit_rates` (all if None), with a tiny
/// tolerance: rates are decimals.
pub(super) fn in_rates(points: &[RatePoint], fit_rates: Option<(f64, f64)>) -> Vec<RatePoint> {
    points
        .iter()
        .filter(|p| {
            fit_rates
                .is_none_or(|(lo, hi)| p.rate >= lo * (1.0 - 1e-9) && p.rate <= hi * (1.0 + 1e-9))
        })
        .cloned()
        .collect()
}

/// The power law of D_e against the rate over `points` (those with a
/// measured D_e and error).
pub(super) fn d_e_fit<'a>(
    points: impl Iterator<Item = &'a RatePoint>,
) -> Result<power_law::Fit, String> {
    power_law::fit(
        &points
            .map(|p| (p.rate, p.d_e, p.d_e_error))
            .filter(|q| q.1 > 0.0 && q.2 > 0.0)
            .collect::<Vec<_>>(),
    )
}

/// Everything fitted for one family.
#[derive(Clone)]
pub(super) struct FamilyFits {
    pub hb: Result<HbFit, String>,
    pub xi_v: Result<power_law::Fit, String>,
    pub xi_u: Result<power_law::Fit, String>,
    pub d_e: Result<power_law::Fit, String>,
    /// (rate, T_eff) at every rate (empty without the HB fit).
    pub t_eff: Vec<(f64, f64)>,
}

/// The fits of `points` (every rate of a family of box side `l`) over the
/// rates in `fit_rates` (all if None).
pub(super) fn fit_family(
    points: &[RatePoint],
    l: f64,
    fit_rates: Option<(f64, f64)>,
) -> FamilyFits {
    let fitted = in_rates(points, fit_rates);
    let flow_pts: Vec<FlowPoint> = fitted
        .iter()
        .filter(|p| p.sigma.is_finite() && p.sigma_error > 0.0)
        .map(|p| FlowPoint {
            rate: p.rate,
            stress: p.sigma,
            error: p.sigma_error,
        })
        .collect();
    let hb = herschel_bulkley::fit(&flow_pts);
    let xi_v = xi_fit(
        &fitted.iter().map(|p| (p.rate, p.xi)).collect::<Vec<_>>(),
        l,
    );
    let xi_u = xi_fit(
        &fitted.iter().map(|p| (p.rate, p.xi_u)).collect::<Vec<_>>(),
        l,
    );
    let d_e = d_e_fit(fitted.iter());
    let t_eff: Vec<(f64, f64)> = match &hb {
        Ok(f) => points
            .iter()
            .map(|p| (p.rate, p.d_e * (p.sigma - f.sigma_y)))
            .collect(),
        Err(_) => Vec::new(),
    };
    FamilyFits {
        hb,
        xi_v,
        xi_u,
        d_e,
        t_eff,
    }
}

impl FamilyFits {
    /// The family's entry of report.json.
    pub fn json(&self, drag: Drag, n: u64, l: f64, points: &[RatePoint]) -> Value {
        let ok = |f: &Result<power_law::Fit, String>| {
            f.as_ref()
                .ok()
                .map(|f| serde_json::to_value(f).expect("serialises"))
        };
        json!({
            "drag": drag, "n": n, "l": l, "points": points,
            "herschel_bulkley": self.hb.as_ref().ok().map(|f: &HbFit| serde_json::to_value(f).expect("serialises")),
            "herschel_bulkley_error": self.hb.as_ref().err(),
            "xi_exponent": ok(&self.xi_v),
            "xi_exponent_error": self.xi_v.as_ref().err(),
            "xi_u_exponent": ok(&self.xi_u),
            "xi_u_exponent_error": self.xi_u.as_ref().err(),
            "box_limit": BOX_LIMIT * l,
            "d_e_exponent": ok(&self.d_e),
            "t_eff": self.t_eff,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::{BOX_LIMIT, xi_fit};

    #[test]
    fn box_limited_lengths_are_left_out_of_the_xi_fit() {
        let l = 40.0;
        // xi = 0.5 gdot^(-1/3) up to the box, then a plateau near L/2.
        let mut points: Vec<(f64, Option<(f64, f64)>)> = [1e-2, 3e-3, 1e-3, 3e-4, 1e-4]
            .iter()
            .map(|&g: &f64| (g, Some((0.5 * g.powf(-1.0 / 3.0), 0.0))))
            .collect();
        points.push((1e-5, Some((0.45 * l, 1.0))));
        points.push((3e-6, Some((f64::NAN, f64::NAN))));
        let fit = xi_fit(&points, l).unwrap();
        assert_eq!(fit.points, 5);
        assert!((fit.exponent + 1.0 / 3.0).abs() < 1e-9, "{fit:?}");
        // Were the plateau fitted, the slope would flatten.
        let all: Vec<(f64, f64, f64)> = points[..6]
            .iter()
            .map(|&(g, x)| (g, x.unwrap().0, 0.05 * x.unwrap().0))
            .collect();
        let flat = crate::power_law::fit(&all).unwrap().exponent;
        assert!(flat > fit.exponent + 0.01, "{flat}");

        let boxed: Vec<(f64, Option<(f64, f64)>)> = [1e-2, 1e-3, 1e-4]
            .iter()
            .map(|&g| (g, Some((BOX_LIMIT * l + 1.0, 0.5))))
            .collect();
        let err = xi_fit(&boxed, l).unwrap_err();
        assert!(err.contains("box-limited"), "{err}");
        assert!(xi_fit(&[(1e-3, None)], l).unwrap_err().contains("no run"));
    }
}
