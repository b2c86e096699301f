//! The drag-law interface: what a family of equations of motion provides
//! to the run loop. Implementations: [`crate::mean_drag`], [`crate::pair_drag`].

use crate::forces::Totals;
use crate::system::System;

/// The state at the current step, as the observables need it.
#[derive(Clone, Copy, Debug, Default)]
pub struct Evaluation {
    pub totals: Totals,
    /// Dissipation rate Q.
    pub dissipation: f64,
    /// Pair drag: `sum f^D_a r_b` over contacts (xx, xy, yy), not yet divided by the area.
    pub drag_virial: [f64; 3],
    /// Largest force-balance residual of the velocity solve (pair drag), 0 otherwise.
    pub residual: f64,
    /// Solver iterations spent on this step (pair drag).
    pub iterations: u32,
}

#[derive(Debug, thiserror::Error)]
pub enum Instability {
    #[error("a position or velocity became NaN or infinite at step {step}")]
    NotFinite { step: u64 },
    #[error(
        "particle {particle} moved {moved:.3} in one step at step {step}, more than half the Verlet skin ({skin}): the time step is too large for this shear rate"
    )]
    Jump {
        step: u64,
        particle: usize,
        moved: f64,
        skin: f64,
    },
    #[error(
        "runaway overlap {overlap:.3} at step {step} (limit {limit}): the time step is too large or the packing exploded"
    )]
    Overlap { step: u64, overlap: f64, limit: f64 },
    #[error(
        "the pair-drag velocity solve did not converge at step {step}: residual {residual:e} after {iterations} iterations"
    )]
    Solver {
        step: u64,
        residual: f64,
        iterations: u32,
    },
}

pub trait DragLaw: Send {
    /// "mean" or "pair", as in `RunInfo.drag`.
    fn name(&self) -> &'static str;
    /// As in `RunInfo.integrator`.
    fn integrator(&self) -> &'static str;
    /// Forces and non-affine velocities (`sys.vx`, `sys.vy`) at the current
    /// positions and strain.
    fn evaluate(
        &mut self,
        sys: &mut System,
        gdot: f64,
        step: u64,
    ) -> Result<Evaluation, Instability>;
    /// Advances by `dt` from the state of the last `evaluate`, to strain
    /// `strain_next`; returns the largest non-affine displacement of the
    /// step and the particle that made it.
    fn advance(&mut self, sys: &mut System, gdot: f64, dt: f64, strain_next: f64) -> (f64, usize);
}

/// Moves every particle by `dt * (gdot * y_mid + v)` along x and `dt * v` along y
/// and adds `dt * v` to its non-affine displacement, then wraps it into the
/// cell at `strain_next`; returns the largest `|dt * v|` and its particle. `y_mid` is the y the scheme evaluates the affine
/// flow at (the start of the step for Euler, the mean of start and predictor
/// for Heun), so position and displacement stay exactly consistent.
pub fn move_particles(
    sys: &mut System,
    gdot: f64,
    dt: f64,
    strain_next: f64,
    v: (&[f64], &[f64]),
    y_mid: Option<&[f64]>,
) -> (f64, usize) {
    let (vx, vy) = v;
    let mut max2: f64 = 0.0;
    let mut who = 0;
    sys.cell.set_strain(strain_next);
    let cell = sys.cell;
    for i in 0..sys.n() {
        let ym = y_mid.map_or(sys.y[i], |m| m[i]);
        let dux = dt * vx[i];
        let duy = dt * vy[i];
        let (x, y) = cell.wrap(sys.x[i] + dt * gdot * ym + dux, sys.y[i] + duy);
        sys.x[i] = x;
        sys.y[i] = y;
        sys.ux[i] += dux;
        sys.uy[i] += duy;
        let d2 = dux * dux + duy * duy;
        // NaN compares false: keep the first non-finite particle too.
        if d2 > max2 || (d2.is_nan() && !max2.is_nan()) {
            max2 = d2;
            who = i;
        }
    }
    (max2.sqrt(), who)
}

/// A forward-Euler step with the velocities the last `evaluate` left in
/// `sys.vx`, `sys.vy` (mean drag's Euler, pair drag).
pub fn euler_step(sys: &mut System, gdot: f64, dt: f64, strain_next: f64) -> (f64, usize) {
    let vx = std::mem::take(&mut sys.vx);
    let vy = std::mem::take(&mut sys.vy);
    let moved = move_particles(sys, gdot, dt, strain_next, (&vx, &vy), None);
    sys.vx = vx;
    sys.vy = vy;
    moved
}
