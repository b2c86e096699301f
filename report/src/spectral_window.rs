//! A spectrum's exponent where it is a power law. Below `k = 2 pi / xi`
//! the spectrum of a field correlated over xi flattens towards the box;
//! near the particle scale it steepens (the grid interpolates between
//! particles one small diameter apart, and S_vy falls to about k^-3.7 there
//! at L = 160). The analyzers fit a fixed `0.5 <= k <= 2.5`, which reaches
//! into the second; the thesis reads its exponents between the two (its
//! Figs 3.7, 4.8 and 4.14 draw them over the rates' power-law stretch),
//! which is the window here: `2 pi / xi <= k <= K_MAX`.

use crate::power_law::{PowerLaw, power_law_fit};

/// The top of the window: below the particle scale, where the local slope
/// of S_vy at L = 160 still sits near its plateau.
pub const K_MAX: f64 = 1.2;

/// The window must span at least this factor in k to be fitted.
pub const MIN_SPAN: f64 = 2.0;

/// The window of a rate whose correlation length is `xi` in a box of side
/// `l`: from `2 pi / xi` (`xi` at most `l / 2`, the largest a first minimum
/// can be; a NaN `xi`, no minimum inside the box, counts as that) to
/// [`K_MAX`]; None where that spans less than [`MIN_SPAN`].
pub fn window(xi: f64, l: f64) -> Option<(f64, f64)> {
    let xi = if xi.is_nan() {
        l / 2.0
    } else {
        xi.min(l / 2.0)
    };
    let lo = std::f64::consts::TAU / xi;
    (xi > 0.0 && K_MAX / lo >= MIN_SPAN).then_some((lo, K_MAX))
}

/// The power law of `spectrum` over [`window`]`(xi, l)`.
pub fn fit(spectrum: &[(f64, f64)], xi: f64, l: f64) -> Result<PowerLaw, String> {
    let (lo, hi) = window(xi, l).ok_or_else(|| {
        format!(
            "2 pi / xi = {:.2} leaves less than a factor {MIN_SPAN} below k = {K_MAX}",
            std::f64::consts::TAU / xi
        )
    })?;
    power_law_fit(spectrum, lo, hi)
        .ok_or_else(|| format!("fewer than 3 points in {lo:.2} <= k <= {hi:.2}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::power_law::local_slopes;
    use durian_schema::rng::Rng;

    /// Flat below 2 pi / xi, k^-2 up to 1.2, k^-3.7 beyond, on the k grid of
    /// a box of side 160 up to the grid's 2 pi, with 5% noise.
    fn spectrum(xi: f64, noise: f64) -> Vec<(f64, f64)> {
        let (k0, k1) = (std::f64::consts::TAU / xi, K_MAX);
        let mut rng = Rng::new(4);
        (1..=160)
            .map(|p| {
                let k = std::f64::consts::TAU * p as f64 / 160.0;
                let s = if k < k0 {
                    k0.powi(-2)
                } else if k <= k1 {
                    k.powi(-2)
                } else {
                    k1.powi(-2) * (k / k1).powf(-3.7)
                };
                (k, s * (1.0 + noise * rng.normal()))
            })
            .collect()
    }

    #[test]
    fn the_window_between_xi_and_the_particle_scale_finds_the_exponent_the_fixed_one_misses() {
        let s = spectrum(15.0, 0.0);
        let f = fit(&s, 15.0, 160.0).unwrap();
        assert!((f.exponent + 2.0).abs() < 1e-9, "{f:?}");
        let noisy = spectrum(15.0, 0.05);
        let f = fit(&noisy, 15.0, 160.0).unwrap();
        assert!((f.exponent + 2.0).abs() < 3.0 * f.error + 1e-3, "{f:?}");
        // The analyzers' fixed window reaches the steeper particle scale.
        let fixed = power_law_fit(&s, 0.5, 2.5).unwrap();
        assert!(fixed.exponent < -2.5, "{fixed:?}");
        // The local slope is the exponent inside the window, and bends out of it.
        let slopes = local_slopes(&s, 1.0);
        let at = |k: f64| {
            slopes
                .iter()
                .min_by(|a, b| (a.0 - k).abs().total_cmp(&(b.0 - k).abs()))
                .unwrap()
                .1
        };
        assert!(
            (at(0.8) + 2.0).abs() < 1e-9 && (at(2.0) + 3.7).abs() < 1e-9 && at(0.2).abs() < 1e-9
        );
    }

    #[test]
    fn a_correlation_length_near_the_particle_scale_leaves_no_window() {
        assert!(window(4.0, 160.0).is_none(), "2 pi / 4 = 1.57 > 1.2");
        assert!(
            fit(&spectrum(4.0, 0.0), 4.0, 160.0)
                .unwrap_err()
                .contains("factor")
        );
        // No minimum inside the box: the window starts at 2 pi / (L / 2).
        let (lo, _) = window(f64::NAN, 40.0).unwrap();
        assert!((lo - std::f64::consts::TAU / 20.0).abs() < 1e-12);
    }
}
