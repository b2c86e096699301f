//! The weighted Herschel-Bulkley fit `sigma = sigma_y + A gdot^beta` of a
//! flow curve, by Levenberg-Marquardt on chi^2 = sum ((sigma_i - f(gdot_i)) /
//! err_i)^2, with parameter errors from the covariance (J^T W J)^-1.

use nalgebra::{Matrix3, Vector3};

/// One point of a flow curve: shear rate, mean stress and its standard error.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct FlowPoint {
    pub rate: f64,
    pub stress: f64,
    pub error: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct HbFit {
    pub sigma_y: f64,
    pub a: f64,
    pub beta: f64,
    /// Standard errors (from the covariance, not rescaled by chi^2).
    pub sigma_y_error: f64,
    pub a_error: f64,
    pub beta_error: f64,
    pub chi2: f64,
    /// Degrees of freedom: points - 3.
    pub dof: usize,
    /// The range of rates fitted.
    pub rate_min: f64,
    pub rate_max: f64,
}

fn model(p: &Vector3<f64>, rate: f64) -> f64 {
    p[0] + p[1] * rate.powf(p[2])
}

fn chi2(points: &[FlowPoint], p: &Vector3<f64>) -> f64 {
    points
        .iter()
        .map(|q| ((q.stress - model(p, q.rate)) / q.error).powi(2))
        .sum()
}

/// `J^T W J` and `J^T W r` at `p`.
fn normal_equations(points: &[FlowPoint], p: &Vector3<f64>) -> (Matrix3<f64>, Vector3<f64>) {
    let (mut jtj, mut jtr) = (Matrix3::zeros(), Vector3::zeros());
    for q in points {
        let g = q.rate.powf(p[2]);
        let j = Vector3::new(1.0, g, p[1] * g * q.rate.ln());
        let w = 1.0 / (q.error * q.error);
        jtj += w * j * j.transpose();
        jtr += w * (q.stress - model(p, q.rate)) * j;
    }
    (jtj, jtr)
}

/// Every point usable by a fit: a positive rate and error, a finite stress.
fn check_points(points: &[FlowPoint]) -> Result<(), String> {
    match points
        .iter()
        .find(|q| !(q.rate > 0.0 && q.error > 0.0 && q.stress.is_finite()))
    {
        Some(q) => Err(format!(
            "flow point {q:?}: needs a positive rate and error and a finite stress"
        )),
        None => Ok(()),
    }
}

/// The smallest and largest rate of `points`.
fn rate_range(points: &[FlowPoint]) -> (f64, f64) {
    points.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), q| {
        (lo.min(q.rate), hi.max(q.rate))
    })
}

/// The fit over `points` (rates > 0, errors > 0; at least 4 points).
pub fn fit(points: &[FlowPoint]) -> Result<HbFit, String> {
    if points.len() < 4 {
        return Err(format!(
            "a Herschel-Bulkley fit needs at least 4 rates, got {}",
            points.len()
        ));
    }
    check_points(points)?;
    // Start: sigma_y below the smallest stress, beta 1/2, A from the largest rate.
    let low = points
        .iter()
        .map(|q| q.stress)
        .fold(f64::INFINITY, f64::min);
    let top = points
        .iter()
        .max_by(|a, b| a.rate.total_cmp(&b.rate))
        .expect("non-empty");
    let mut best: Option<(f64, Vector3<f64>)> = None;
    for beta0 in [0.2, 0.35, 0.5, 0.8, 1.0] {
        let sy0 = 0.8 * low;
        let a0 = ((top.stress - sy0) / top.rate.powf(beta0)).max(1e-12);
        let mut p = Vector3::new(sy0, a0, beta0);
        let mut lambda = 1e-3;
        let mut c = chi2(points, &p);
        for _ in 0..500 {
            let (jtj, jtr) = normal_equations(points, &p);
            let mut damped = jtj;
            for k in 0..3 {
                damped[(k, k)] *= 1.0 + lambda;
            }
            let Some(step) = damped.lu().solve(&jtr) else {
                break;
            };
            let trial = p + step;
            let ct = chi2(points, &trial);
            if ct.is_finite() && ct < c && trial[2] > 0.0 {
                let converged = (c - ct) < 1e-12 * c.max(1e-300);
                (p, c, lambda) = (trial, ct, (lambda / 3.0).max(1e-12));
                if converged {
                    break;
                }
            } else {
                lambda *= 4.0;
                if lambda > 1e12 {
                    break;
                }
            }
        }
        if best.as_ref().is_none_or(|b| c < b.0) {
            best = Some((c, p));
        }
    }
    let (c, p) = best.expect("tried");
    let (jtj, _) = normal_equations(points, &p);
    let cov = jtj
        .try_inverse()
        .ok_or("the fit is degenerate (singular covariance)")?;
    let (rate_min, rate_max) = rate_range(points);
    Ok(HbFit {
        sigma_y: p[0],
        a: p[1],
        beta: p[2],
        sigma_y_error: cov[(0, 0)].sqrt(),
        a_error: cov[(1, 1)].sqrt(),
        beta_error: cov[(2, 2)].sqrt(),
        chi2: c,
        dof: points.len() - 3,
        rate_min,
        rate_max,
    })
}

/// The fit with the exponent held at `beta` (the thesis quotes beta = 1/3 for
/// mean drag and 1/2 for pair drag rather than fitting it): linear in sigma_y
/// and A, so solved exactly, with errors from its 2x2 covariance;
/// `beta_error` is 0 and `dof` is points - 2. Comparing its chi^2 with the
/// free fit's tells how strongly the data refuse that exponent.
pub fn fit_fixed_beta(points: &[FlowPoint], beta: f64) -> Result<HbFit, String> {
    if points.len() < 3 {
        return Err(format!(
            "a Herschel-Bulkley fit at fixed beta needs at least 3 rates, got {}",
            points.len()
        ));
    }
    if !(beta > 0.0 && beta.is_finite()) {
        return Err(format!("beta = {beta}: needs a positive exponent"));
    }
    check_points(points)?;
    // Weighted least squares of sigma = sigma_y + A x, x = gdot^beta.
    let (mut s, mut sx, mut sxx, mut sy, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for q in points {
        let (w, x) = (1.0 / (q.error * q.error), q.rate.powf(beta));
        s += w;
        sx += w * x;
        sxx += w * x * x;
        sy += w * q.stress;
        sxy += w * x * q.stress;
    }
    let det = s * sxx - sx * sx;
    if det.is_nan() || det <= 0.0 {
        return Err("the fit is degenerate: the rates give one value of gdot^beta".into());
    }
    let a = (s * sxy - sx * sy) / det;
    let sigma_y = (sxx * sy - sx * sxy) / det;
    let p = Vector3::new(sigma_y, a, beta);
    let (rate_min, rate_max) = rate_range(points);
    Ok(HbFit {
        sigma_y,
        a,
        beta,
        sigma_y_error: (sxx / det).sqrt(),
        a_error: (s / det).sqrt(),
        beta_error: 0.0,
        chi2: chi2(points, &p),
        dof: points.len() - 2,
        rate_min,
        rate_max,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use durian_schema::rng::Rng;

    /// A flow curve like the thesis's MD one, with 2% Gaussian noise.
    fn synthetic(rng: &mut Rng, (sy, a, beta): (f64, f64, f64)) -> Vec<FlowPoint> {
        [1e-6, 3e-6, 1e-5, 3e-5, 1e-4, 3e-4, 1e-3, 3e-3, 1e-2]
            .iter()
            .map(|&rate| {
                let s = sy + a * f64::powf(rate, beta);
                let error = 0.02 * s;
                FlowPoint {
                    rate,
                    stress: s + error * rng.normal(),
                    error,
                }
            })
            .collect()
    }

    #[test]
    fn the_fit_recovers_noisy_synthetic_parameters_within_their_errors() {
        let truth = (1.1e-3, 0.05, 0.36);
        let mut rng = Rng::new(3);
        let (mut pulls, mut chi2) = (Vec::new(), 0.0);
        for _ in 0..200 {
            let f = fit(&synthetic(&mut rng, truth)).unwrap();
            pulls.push([
                (f.sigma_y - truth.0) / f.sigma_y_error,
                (f.a - truth.1) / f.a_error,
                (f.beta - truth.2) / f.beta_error,
            ]);
            chi2 += f.chi2 / f.dof as f64;
        }
        errors_mean_what_they_say(&pulls, chi2 / 200.0);
    }

    /// Pulls (fit - truth) / error of unit spread and centred, and a reduced
    /// chi^2 near 1 on average.
    fn errors_mean_what_they_say<const K: usize>(pulls: &[[f64; K]], reduced_chi2: f64) {
        for k in 0..K {
            let mean = pulls.iter().map(|p| p[k]).sum::<f64>() / pulls.len() as f64;
            let sd = (pulls.iter().map(|p| (p[k] - mean).powi(2)).sum::<f64>()
                / pulls.len() as f64)
                .sqrt();
            assert!(
                mean.abs() < 0.3 && (sd - 1.0).abs() < 0.25,
                "parameter {k}: pull mean {mean}, sd {sd}"
            );
        }
        assert!(
            (reduced_chi2 - 1.0).abs() < 0.15,
            "reduced chi2 {reduced_chi2}"
        );
    }

    #[test]
    fn the_fixed_exponent_fit_recovers_sigma_y_and_its_errors_mean_what_they_say() {
        let truth = (1.1e-3, 0.03, 1.0 / 3.0);
        let mut rng = Rng::new(5);
        let (mut pulls, mut chi2) = (Vec::new(), 0.0);
        for _ in 0..200 {
            let f = fit_fixed_beta(&synthetic(&mut rng, truth), truth.2).unwrap();
            assert_eq!((f.beta, f.beta_error, f.dof), (truth.2, 0.0, 7));
            pulls.push([
                (f.sigma_y - truth.0) / f.sigma_y_error,
                (f.a - truth.1) / f.a_error,
            ]);
            chi2 += f.chi2 / f.dof as f64;
        }
        errors_mean_what_they_say(&pulls, chi2 / 200.0);
        // A wrong exponent: the chi^2 says so (beta 0.5 on a beta = 1/3 curve).
        let points = synthetic(&mut rng, truth);
        let wrong = fit_fixed_beta(&points, 0.5).unwrap();
        let right = fit_fixed_beta(&points, truth.2).unwrap();
        assert!(
            wrong.chi2 > 10.0 * right.chi2.max(1.0),
            "{} vs {}",
            wrong.chi2,
            right.chi2
        );
        assert!(
            fit_fixed_beta(&points[..2], 0.5)
                .unwrap_err()
                .contains("at least 3")
        );
        assert!(
            fit_fixed_beta(&points, 0.0)
                .unwrap_err()
                .contains("positive")
        );
    }

    #[test]
    fn too_few_or_bad_points_are_refused() {
        let p = |rate, stress, error| FlowPoint {
            rate,
            stress,
            error,
        };
        assert!(
            fit(&[p(1e-3, 1.0, 0.1); 3])
                .unwrap_err()
                .contains("at least 4")
        );
        let bad = [
            p(1e-3, 1.0, 0.1),
            p(1e-2, 1.0, 0.0),
            p(1e-4, 1.0, 0.1),
            p(1e-5, 1.0, 0.1),
        ];
        assert!(fit(&bad).unwrap_err().contains("positive"));
    }
}
