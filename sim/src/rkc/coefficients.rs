//! The coefficients of RKC's s-stage step (damping 2/13), from the
//! Chebyshev polynomials, and the number of stages a step needs.

use super::MAX_STAGES;

/// The coefficients of an s-stage RKC step (damping 2/13): stage j is
/// `Y_j = mu_j Y_{j-1} + nu_j Y_{j-2} + mu~_j tau F(Y_{j-1}) + gamma~_j tau F(Y_0)`
/// (displacements from `Y_0`), at time `c_j tau`.
#[derive(Clone, Debug)]
pub(super) struct Coefficients {
    pub(super) mu: Vec<f64>,
    pub(super) nu: Vec<f64>,
    pub(super) mu_t: Vec<f64>,
    pub(super) gamma_t: Vec<f64>,
    pub(super) c: Vec<f64>,
}

impl Coefficients {
    pub(super) fn new(s: usize) -> Self {
        assert!(s >= 2);
        let eps = 2.0 / 13.0;
        let w0 = 1.0 + eps / (s * s) as f64;
        // Chebyshev T_j(w0) and its first two derivatives, j = 0..=s.
        let (mut t, mut t1, mut t2) = (vec![0.0; s + 1], vec![0.0; s + 1], vec![0.0; s + 1]);
        t[0] = 1.0;
        t[1] = w0;
        t1[1] = 1.0;
        for j in 2..=s {
            t[j] = 2.0 * w0 * t[j - 1] - t[j - 2];
            t1[j] = 2.0 * t[j - 1] + 2.0 * w0 * t1[j - 1] - t1[j - 2];
            t2[j] = 4.0 * t1[j - 1] + 2.0 * w0 * t2[j - 1] - t2[j - 2];
        }
        let w1 = t1[s] / t2[s];
        let mut b = vec![0.0; s + 1];
        for j in 2..=s {
            b[j] = t2[j] / (t1[j] * t1[j]);
        }
        b[0] = b[2];
        b[1] = b[2];
        let (mut mu, mut nu, mut mu_t, mut gamma_t, mut c) = (
            vec![0.0; s + 1],
            vec![0.0; s + 1],
            vec![0.0; s + 1],
            vec![0.0; s + 1],
            vec![0.0; s + 1],
        );
        mu_t[1] = b[1] * w1;
        c[1] = mu_t[1];
        for j in 2..=s {
            mu[j] = 2.0 * w0 * b[j] / b[j - 1];
            nu[j] = -b[j] / b[j - 2];
            mu_t[j] = 2.0 * w1 * b[j] / b[j - 1];
            gamma_t[j] = -(1.0 - b[j - 1] * t[j - 1]) * mu_t[j];
            // The scheme applied to y' = 1, so the stage times are its own.
            c[j] = mu[j] * c[j - 1] + nu[j] * c[j - 2] + mu_t[j] + gamma_t[j];
        }
        Coefficients {
            mu,
            nu,
            mu_t,
            gamma_t,
            c,
        }
    }
}

/// The fewest stages (at least 2) whose stability interval,
/// `(s^2 - 1) / 1.54` (within RKC's `0.653 (s^2 - 1)`), holds `tau rho`.
pub(super) fn stages_for(tau: f64, rho: f64) -> usize {
    let s = (1.0 + 1.54 * tau * rho).sqrt().ceil();
    (s as usize).clamp(2, MAX_STAGES)
}

/// The longest step that `s` stages keep stable at spectral radius `rho`.
pub(super) fn longest_step(s: usize, rho: f64) -> f64 {
    let s = s as f64;
    (s * s - 1.0) / (1.54 * rho)
}
