//! The time-step bounds of the dynamics, for the actual packing.
//!
//! Mean drag, linearised, is `d(dr)/dt = -(H / b) dr` with H the Hessian of
//! the elastic energy, so forward Euler and Heun (both stable on the real
//! interval `[-2, 0]` of `-lambda dt`) need `dt < 2 b / lambda_max(H)`.
//! Massless pair drag is `d(dr)/dt = -M^-1 H dr` with `M = b (eps I + L)` the
//! drag matrix of the contact network; `M^-1 H` is similar to the symmetric
//! `M^-1/2 H M^-1/2`, so its eigenvalues are real and non-negative and
//! Euler needs `dt < 2 / lambda_max(M^-1 H)`. With mass m, the
//! semi-implicit step (drag implicit, elastic force explicit) of a mode of
//! stiffness k and drag c is stable for `dt^2 k < 2 c dt + 4 m`, which for
//! the stiffest mode of `M^-1 H` (k / c = lambda) gives
//! `dt < (1 + sqrt(1 + 4 lambda m / c)) / lambda`. The largest eigenvalues
//! are found by power iteration, with `H v` from central differences of
//! the forces.

use crate::pair_drag::PairDrag;
use crate::power_iteration::{power_iteration, power_start};
use crate::system::System;

/// Largest eigenvalue of the Hessian of `sys`'s elastic energy.
pub fn max_stiffness(sys: &System, iterations: usize) -> f64 {
    let n = sys.n();
    let mut probe = sys.clone();
    probe.team = None;
    let h = 1e-7;
    let hessian_times = |v: &[[f64; 2]]| {
        let mut force_at = |sign: f64| {
            for i in 0..n {
                probe.x[i] = sys.x[i] + sign * h * v[i][0];
                probe.y[i] = sys.y[i] + sign * h * v[i][1];
            }
            probe.forces();
            (probe.fx.clone(), probe.fy.clone())
        };
        let (fxp, fyp) = force_at(1.0);
        let (fxm, fym) = force_at(-1.0);
        // H v = -dF/dr . v
        (0..n)
            .map(|i| {
                [
                    -(fxp[i] - fxm[i]) / (2.0 * h),
                    -(fyp[i] - fym[i]) / (2.0 * h),
                ]
            })
            .collect()
    };
    power_iteration(power_start(n), iterations, hessian_times).0
}

/// The largest stable time step of mean drag for this packing.
pub fn mean_drag_dt_bound(sys: &System) -> f64 {
    2.0 * sys.b / max_stiffness(sys, 60)
}

/// The largest stable time step of pair drag (mass `mass`, regularisation
/// `eps`) for this packing.
pub fn pair_drag_dt_bound(sys: &System, mass: f64, eps: f64) -> f64 {
    let stiffest = Stiffest::of(sys, eps);
    let lambda = stiffest.rate;
    if mass == 0.0 {
        return 2.0 / lambda;
    }
    let c = stiffest.law.drag_of(sys.b, &stiffest.mode);
    (1.0 + (1.0 + 4.0 * lambda * mass / c).sqrt()) / lambda
}

/// The stiffest mode of massless pair drag, `M^-1 H`, on the contacts of
/// a packing: its rate and pattern, with the law that holds the network
/// and the probe (a single-threaded copy of the packing) it was taken on.
struct Stiffest {
    rate: f64,
    mode: Vec<[f64; 2]>,
    law: PairDrag,
    probe: System,
}

impl Stiffest {
    /// By power iteration.
    fn of(sys: &System, eps: f64) -> Stiffest {
        let mut probe = sys.clone();
        probe.team = None;
        let mut law = PairDrag::new(0.0, 1.0, eps, 1e-10);
        law.take_network(&mut probe);
        let (rate, mode) = power_iteration(power_start(sys.n()), 60, |v| {
            let hv = law.hessian_times(&probe, v);
            law.mobility(&probe, &hv)
        });
        Stiffest {
            rate,
            mode,
            law,
            probe,
        }
    }
}

/// A mode of massless pair drag's dynamics by its Rayleigh quotients: drag
/// `c = v.(bL)v / v.v` and stiffness `k = v.Hv / v.v`.
#[derive(Clone, Copy, Debug)]
pub struct Mode {
    pub drag: f64,
    pub stiffness: f64,
}

impl Mode {
    /// The damping ratio `c / (2 sqrt(m k))` this mode has at mass `m`:
    /// below 1 it rings (underdamped), above 1 it relaxes.
    pub fn damping_ratio(&self, mass: f64) -> f64 {
        self.drag / (2.0 * (mass * self.stiffness).sqrt())
    }
}

/// Two modes of pair drag on the contacts of `sys`, for the damping a mass
/// gives them: the stiffest of `M^-1 H` (power iteration; the mode the
/// time step must resolve) and the box's longest shear wave,
/// `v_i = sin(2 pi y_i / L_y) x^` (continuous across the sheared boundary):
/// the Laplacian's lowest modes are the longest waves, so its drag is
/// about the least of any non-trivial pattern, and it is the mode a mass
/// makes ring first.
pub fn pair_drag_modes(sys: &System, eps: f64) -> (Mode, Mode) {
    let Stiffest {
        rate,
        mode,
        law,
        probe,
    } = Stiffest::of(sys, eps);
    let c = law.drag_of(sys.b, &mode);
    let stiffest = Mode {
        drag: c,
        stiffness: rate * c,
    };
    let ly = sys.cell.ly;
    let wave: Vec<[f64; 2]> = (0..sys.n())
        .map(|i| [(std::f64::consts::TAU * sys.y[i] / ly).sin(), 0.0])
        .collect();
    let hv = law.hessian_times(&probe, &wave);
    let vv: f64 = wave.iter().map(|a| a[0] * a[0]).sum();
    let vhv: f64 = wave.iter().zip(&hv).map(|(a, h)| a[0] * h[0]).sum();
    let slowest = Mode {
        drag: law.drag_of(sys.b, &wave),
        stiffness: vhv / vv,
    };
    (stiffest, slowest)
}
