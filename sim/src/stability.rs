//! The time-step bound of the first-order (mean-drag) dynamics.
//!
//! Linearised, `d(dr)/dt = -(H / b) dr` with H the Hessian of the elastic
//! energy, so forward Euler and Heun (both stable on the real interval
//! `[-2, 0]` of `-lambda dt`) need `dt < 2 b / lambda_max(H)`. `lambda_max` is
//! found by power iteration, with `H v` from central differences of the
//! forces of the actual packing.

use crate::system::System;

/// Largest eigenvalue of the Hessian of `sys`'s elastic energy.
pub fn max_stiffness(sys: &System, iterations: usize) -> f64 {
    let n = sys.n();
    let mut probe = sys.clone();
    probe.team = None;
    // A deterministic, non-special start vector.
    let mut vx: Vec<f64> = (0..n).map(|i| ((i * 7919) % 101) as f64 - 50.0).collect();
    let mut vy: Vec<f64> = (0..n).map(|i| ((i * 104729) % 97) as f64 - 48.0).collect();
    let norm = |vx: &[f64], vy: &[f64]| vx.iter().chain(vy).map(|v| v * v).sum::<f64>().sqrt();
    let mut lambda = 0.0;
    let h = 1e-7;
    for _ in 0..iterations {
        let s = norm(&vx, &vy);
        vx.iter_mut().chain(vy.iter_mut()).for_each(|v| *v /= s);
        let mut force_at = |sign: f64| {
            for i in 0..n {
                probe.x[i] = sys.x[i] + sign * h * vx[i];
                probe.y[i] = sys.y[i] + sign * h * vy[i];
            }
            probe.forces();
            (probe.fx.clone(), probe.fy.clone())
        };
        let (fxp, fyp) = force_at(1.0);
        let (fxm, fym) = force_at(-1.0);
        // H v = -dF/dr . v
        for i in 0..n {
            vx[i] = -(fxp[i] - fxm[i]) / (2.0 * h);
            vy[i] = -(fyp[i] - fym[i]) / (2.0 * h);
        }
        lambda = norm(&vx, &vy);
    }
    lambda
}

/// The largest stable time step of mean drag for this packing.
pub fn mean_drag_dt_bound(sys: &System) -> f64 {
    2.0 * sys.b / max_stiffness(sys, 60)
}
