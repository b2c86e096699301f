//! Power laws `y = prefactor x^exponent`, fitted as straight lines through
//! `(ln x, ln y)` by weighted least squares: one implementation for the
//! analyzers' spectral exponents (unweighted, the error from the scatter)
//! and the report's exponents against the shear rate (weighted by the
//! points' errors, the error from those).

use crate::nan_as_null::nan_if_null;

/// `ln y = intercept + slope ln x` through `(ln x, ln y, weight)`.
struct Line {
    slope: f64,
    intercept: f64,
    /// The weighted spread of ln x about its mean: 1/sxx is the slope's
    /// variance when the weights are 1/variance of ln y.
    sxx: f64,
    /// The weighted sum of squared residuals.
    rss: f64,
}

/// The line, or None where all points share one x.
fn line(points: &[(f64, f64, f64)]) -> Option<Line> {
    let sw: f64 = points.iter().map(|p| p.2).sum();
    let mx = points.iter().map(|p| p.2 * p.0).sum::<f64>() / sw;
    let my = points.iter().map(|p| p.2 * p.1).sum::<f64>() / sw;
    let sxx: f64 = points.iter().map(|p| p.2 * (p.0 - mx).powi(2)).sum();
    let sxy: f64 = points.iter().map(|p| p.2 * ((p.0 - mx) * (p.1 - my))).sum();
    if sxx.is_nan() || sxx <= 0.0 {
        return None;
    }
    let slope = sxy / sxx;
    let intercept = my - slope * mx;
    let rss = points
        .iter()
        .map(|p| p.2 * (p.1 - intercept - slope * p.0).powi(2))
        .sum();
    Some(Line {
        slope,
        intercept,
        sxx,
        rss,
    })
}

/// A power law fitted over `x_min <= x <= x_max` (positive y only).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PowerLaw {
    #[serde(deserialize_with = "nan_if_null")]
    pub exponent: f64,
    /// The standard error of the slope from the scatter about the line.
    #[serde(deserialize_with = "nan_if_null")]
    pub error: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub prefactor: f64,
    pub points: usize,
    pub x_min: f64,
    pub x_max: f64,
}

/// [`PowerLaw`] through the points of `(x, y)` in the range, each of weight
/// 1; `None` with fewer than 3 usable points.
pub fn power_law_fit(points: &[(f64, f64)], x_min: f64, x_max: f64) -> Option<PowerLaw> {
    let pts: Vec<(f64, f64, f64)> = points
        .iter()
        .filter(|(x, y)| *x >= x_min && *x <= x_max && *x > 0.0 && *y > 0.0 && y.is_finite())
        .map(|(x, y)| (x.ln(), y.ln(), 1.0))
        .collect();
    let n = pts.len();
    if n < 3 {
        return None;
    }
    let l = line(&pts)?;
    Some(PowerLaw {
        exponent: l.slope,
        error: (l.rss / (n as f64 - 2.0) / l.sxx).sqrt(),
        prefactor: l.intercept.exp(),
        points: n,
        x_min,
        x_max,
    })
}

/// The local slope d ln y / d ln x of a curve sampled at increasing x: at
/// each interior point the least-squares slope of ln y against ln x over
/// its two neighbours and every point within a factor `span` (>= 1) in x
/// centred on it (for a power law, its exponent exactly), from points with
/// x, y > 0 only. `span` 1 is the chord through the neighbours; a wider one
/// averages the noise of a densely sampled spectrum. Where the slope stays
/// flat is where a power law holds; where it bends (the box at small k, the
/// particle scale at large k) a fit window ends.
pub fn local_slopes(points: &[(f64, f64)], span: f64) -> Vec<(f64, f64)> {
    let usable: Vec<(f64, f64)> = points
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    let half = span.max(1.0).ln() / 2.0;
    (1..usable.len().saturating_sub(1))
        .filter_map(|i| {
            let c = usable[i].0;
            let near: Vec<(f64, f64, f64)> = usable
                .iter()
                .enumerate()
                .filter(|&(j, p)| (j + 1 >= i && j <= i + 1) || (p.0 - c).abs() <= half)
                .map(|(_, p)| (p.0, p.1, 1.0))
                .collect();
            Some((c.exp(), line(&near)?.slope))
        })
        .collect()
}

/// A power law through points with errors.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Fit {
    pub exponent: f64,
    /// The standard error of the exponent from the points' errors.
    pub exponent_error: f64,
    pub prefactor: f64,
    /// Of the residuals in units of the points' errors.
    pub chi2: f64,
    pub points: usize,
    /// The x range of the points fitted.
    pub x_min: f64,
    pub x_max: f64,
}

/// [`Fit`] through `(x, y, y_error)` with x, y > 0 and errors > 0 (at least
/// 2 points): the error of ln y is y_error / y.
pub fn fit(points: &[(f64, f64, f64)]) -> Result<Fit, String> {
    if points.len() < 2 {
        return Err(format!(
            "a power law needs at least 2 points, got {}",
            points.len()
        ));
    }
    let mut logs = Vec::with_capacity(points.len());
    for &(x, y, e) in points {
        if !(x > 0.0 && y > 0.0 && e > 0.0) {
            return Err(format!(
                "point ({x}, {y} +- {e}): needs x, y and its error positive"
            ));
        }
        logs.push((x.ln(), y.ln(), (y / e).powi(2)));
    }
    let l = line(&logs).ok_or("all points at one x")?;
    Ok(Fit {
        exponent: l.slope,
        exponent_error: (1.0 / l.sxx).sqrt(),
        prefactor: l.intercept.exp(),
        chi2: l.rss,
        points: points.len(),
        x_min: points.iter().map(|p| p.0).fold(f64::INFINITY, f64::min),
        x_max: points.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn power_law_fits_recover_the_exponent() {
        let mut rng = durian_schema::rng::Rng::new(5);
        let pts: Vec<(f64, f64)> = (1..60)
            .map(|k| {
                let x = 0.1 * k as f64;
                (x, 3.0 * x.powf(-2.7) * (1.0 + 0.02 * rng.normal()))
            })
            .collect();
        let fit = power_law_fit(&pts, 0.5, 4.0).unwrap();
        assert!(
            (fit.exponent + 2.7).abs() < 3.0 * fit.error.max(1e-3),
            "{fit:?}"
        );
        assert!(
            fit.error < 0.05 && (fit.prefactor / 3.0 - 1.0).abs() < 0.05,
            "{fit:?}"
        );
        assert_eq!(fit.points, 36);
        assert!(power_law_fit(&pts, 10.0, 20.0).is_none());
    }

    #[test]
    fn an_exact_power_law_is_recovered() {
        let pts: Vec<_> = [1e-5, 1e-4, 1e-3, 1e-2]
            .iter()
            .map(|&g: &f64| (g, 2.0 * g.powf(-1.0 / 3.0), 0.01))
            .collect();
        let f = fit(&pts).unwrap();
        assert!(
            (f.exponent + 1.0 / 3.0).abs() < 1e-12 && (f.prefactor - 2.0).abs() < 1e-10,
            "{f:?}"
        );
        assert!(f.chi2 < 1e-20 && f.exponent_error > 0.0);
        assert_eq!((f.x_min, f.x_max), (1e-5, 1e-2));
    }

    #[test]
    fn weights_set_the_exponent_error() {
        // Two points of error 10% in y: ln y has error 0.1 at each, so the
        // slope's error over one decade in x is 0.1 sqrt(2) / ln 10.
        let f = fit(&[(1.0, 1.0, 0.1), (10.0, 10.0, 1.0)]).unwrap();
        let want = 0.1 * 2f64.sqrt() / 10f64.ln();
        assert!((f.exponent_error / want - 1.0).abs() < 1e-12, "{f:?}");
        assert!(fit(&[(1.0, 1.0, 0.1), (1.0, 2.0, 0.1)]).is_err());
    }

    #[test]
    fn local_slopes_are_flat_on_a_power_law_and_follow_a_bend() {
        let ks: Vec<f64> = (1..100).map(|i| 0.05 * 1.08f64.powi(i)).collect();
        let pure: Vec<(f64, f64)> = ks.iter().map(|&k| (k, 3.0 * k.powf(-2.0))).collect();
        let slopes = local_slopes(&pure, 1.0);
        assert_eq!(slopes.len(), ks.len() - 2);
        assert!(slopes.iter().all(|(_, s)| (s + 2.0).abs() < 1e-12));
        // -2 below k = 1, -4 above: the local slope goes from one to the other.
        let bent: Vec<(f64, f64)> = ks
            .iter()
            .map(|&k| (k, k.powf(-2.0) / (1.0 + k.powi(2))))
            .collect();
        let s = local_slopes(&bent, 1.0);
        let at = |k0: f64| {
            s.iter()
                .min_by(|a, b| (a.0 - k0).abs().total_cmp(&(b.0 - k0).abs()))
                .unwrap()
                .1
        };
        assert!((at(0.07) + 2.0).abs() < 0.02 && (at(20.0) + 4.0).abs() < 0.02);
        assert!((at(1.0) + 3.0).abs() < 0.05, "{}", at(1.0));
        // Zeros and negative values are left out, not turned into slopes.
        assert_eq!(
            local_slopes(&[(1.0, 1.0), (2.0, 0.0), (3.0, 9.0)], 1.0).len(),
            0
        );
        // A wider span keeps a power law's slope and averages noise away.
        let mut rng = durian_schema::rng::Rng::new(6);
        let noisy: Vec<(f64, f64)> = (1..400)
            .map(|i| 0.01 * i as f64)
            .map(|k| (k, k.powf(-2.0) * (1.0 + 0.2 * rng.normal()).abs()))
            .collect();
        let spread = |s: &[(f64, f64)]| {
            let inner: Vec<f64> = s
                .iter()
                .filter(|p| p.0 > 1.0 && p.0 < 3.0)
                .map(|p| p.1 + 2.0)
                .collect();
            (inner.iter().map(|v| v * v).sum::<f64>() / inner.len() as f64).sqrt()
        };
        let (narrow, wide) = (
            spread(&local_slopes(&noisy, 1.0)),
            spread(&local_slopes(&noisy, 1.5)),
        );
        assert!(wide < narrow / 3.0 && wide < 0.3, "{narrow} -> {wide}");
        assert!((local_slopes(&pure, 1.5)[40].1 + 2.0).abs() < 1e-12);
    }
}
