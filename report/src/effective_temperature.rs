//! The effective temperature T_eff = D_e (sigma - sigma_y) of the thesis:
//! constant over the shear rates when sigma_y is the yield stress. Read the
//! other way, the sigma_y that makes it flattest is a third estimate of the
//! yield stress, beside the free and the fixed-exponent Herschel-Bulkley
//! fits, and how flat it gets is a test of the claim itself.

/// The sigma_y that makes T_eff flattest, and how flat it is there.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Flattest {
    pub sigma_y: f64,
    /// max / min of T_eff over the rates at that sigma_y (1 is flat).
    pub spread: f64,
}

/// One rate's steady stress and effective diffusion coefficient.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StressAndDiffusion {
    pub stress: f64,
    pub d_e: f64,
}

/// max / min of T_eff = D_e (sigma - sigma_y) over `points`.
pub fn spread(points: &[StressAndDiffusion], sigma_y: f64) -> f64 {
    let (lo, hi) = points
        .iter()
        .map(|p| p.d_e * (p.stress - sigma_y))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), t| {
            (lo.min(t), hi.max(t))
        });
    if lo > 0.0 { hi / lo } else { f64::INFINITY }
}

/// The sigma_y in [0, min sigma) with the smallest max/min of T_eff: a scan
/// of the interval, then golden-section refinement around its best point
/// (the spread is not unimodal in general, so the scan comes first).
pub fn flattest(points: &[StressAndDiffusion]) -> Result<Flattest, String> {
    if points.len() < 2 {
        return Err(format!(
            "T_eff's flatness needs at least 2 rates, got {}",
            points.len()
        ));
    }
    if let Some(p) = points
        .iter()
        .find(|p| !(p.stress > 0.0 && p.d_e > 0.0 && p.d_e.is_finite()))
    {
        return Err(format!(
            "{p:?}: needs a positive stress and a positive, finite D_e"
        ));
    }
    let top = points
        .iter()
        .map(|p| p.stress)
        .fold(f64::INFINITY, f64::min);
    const SCAN: usize = 2000;
    let at = |i: usize| top * i as f64 / SCAN as f64;
    let (best, _) = (0..SCAN)
        .map(|i| (i, spread(points, at(i))))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .expect("non-empty scan");
    let (mut a, mut b) = (at(best.saturating_sub(1)), at((best + 1).min(SCAN - 1)));
    let ratio = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..100 {
        let c = b - ratio * (b - a);
        let d = a + ratio * (b - a);
        if spread(points, c) <= spread(points, d) {
            b = d;
        } else {
            a = c;
        }
    }
    // A minimum at the scan's lower end stays there: the bracket [0, b]
    // shrinks onto 0 without reaching it.
    let sigma_y = if a == 0.0 { 0.0 } else { 0.5 * (a + b) };
    Ok(Flattest {
        sigma_y,
        spread: spread(points, sigma_y),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use durian_schema::rng::Rng;

    const RATES: [f64; 9] = [1e-6, 3e-6, 1e-5, 3e-5, 1e-4, 3e-4, 1e-3, 3e-3, 1e-2];

    /// A flow curve sigma_y + A gdot^beta whose D_e makes T_eff exactly `t`,
    /// times a noise of relative size `noise` on D_e.
    fn synthetic(sigma_y: f64, t: f64, noise: f64, rng: &mut Rng) -> Vec<StressAndDiffusion> {
        RATES
            .iter()
            .map(|&rate| {
                let stress = sigma_y + 0.03 * rate.powf(1.0 / 3.0);
                StressAndDiffusion {
                    stress,
                    d_e: t / (stress - sigma_y) * (1.0 + noise * rng.normal()),
                }
            })
            .collect()
    }

    #[test]
    fn an_exactly_flat_t_eff_gives_back_its_yield_stress() {
        let mut rng = Rng::new(1);
        for sigma_y in [0.0, 1.1e-3, 2.2e-3] {
            let f = flattest(&synthetic(sigma_y, 0.7, 0.0, &mut rng)).unwrap();
            assert!(
                (f.sigma_y - sigma_y).abs() < 1e-9 && (f.spread - 1.0).abs() < 1e-6,
                "{sigma_y}: {f:?}"
            );
        }
    }

    #[test]
    fn with_noise_the_flattest_stays_near_the_truth_and_says_how_flat() {
        let truth = 1.1e-3;
        let points = synthetic(truth, 0.7, 0.03, &mut Rng::new(2));
        let f = flattest(&points).unwrap();
        // The noise leaves T_eff a little uneven even at its best, which is
        // at least as flat as at the true sigma_y and close to it.
        assert!(
            f.spread > 1.0 && f.spread <= spread(&points, truth),
            "{f:?}"
        );
        assert!((f.sigma_y - truth).abs() < 0.1 * truth, "{f:?}");
        // Away from it, T_eff is far from flat: the measure can tell.
        assert!(
            spread(&points, 0.5 * truth) > 1.5,
            "{}",
            spread(&points, 0.5 * truth)
        );
        assert!(flattest(&points[..1]).unwrap_err().contains("at least 2"));
    }
}
