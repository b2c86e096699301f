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
/// cell at `strain_next`. `y_mid` is the y the scheme evaluates the affine
/// flow at (the start of the step for Euler, the mean of start and predictor
/// for Heun), so position and displacement stay exactly consistent.
///
/// Returns the largest `|dt * v|` (NaN if any is) and, where that is more
/// than half the Verlet skin or not finite, the particle that made it (the
/// search costs a second pass, so an ordinary step skips it).
pub fn move_particles(
    sys: &mut System,
    gdot: f64,
    dt: f64,
    strain_next: f64,
    v: (&[f64], &[f64]),
    y_mid: Option<&[f64]>,
) -> (f64, usize) {
    let (vx, vy) = v;
    let n = sys.n();
    sys.cell.set_strain(strain_next);
    let cell = sys.cell;
    let y_mid = y_mid.unwrap_or(&[]);
    let (x, y) = (&mut sys.x[..n], &mut sys.y[..n]);
    let (ux, uy) = (&mut sys.ux[..n], &mut sys.uy[..n]);
    let (vx, vy) = (&vx[..n], &vy[..n]);
    let mut max2: f64 = 0.0;
    // A NaN displacement makes this NaN, where the max would skip it.
    let mut all = 0.0;
    for i in 0..n {
        let ym = if y_mid.is_empty() { y[i] } else { y_mid[i] };
        let dux = dt * vx[i];
        let duy = dt * vy[i];
        let (xn, yn) = cell.wrap(x[i] + dt * gdot * ym + dux, y[i] + duy);
        x[i] = xn;
        y[i] = yn;
        ux[i] += dux;
        uy[i] += duy;
        let d2 = dux * dux + duy * duy;
        all += d2;
        max2 = if d2 > max2 { d2 } else { max2 };
    }
    let moved = if all.is_nan() { f64::NAN } else { max2.sqrt() };
    let who = if moved <= 0.5 * sys.neighbors.skin {
        0
    } else {
        // The first particle whose step is the largest or not finite.
        let step2 = |i: usize| (dt * vx[i]).powi(2) + (dt * vy[i]).powi(2);
        (0..n)
            .find(|&i| step2(i).is_nan() || step2(i) == max2 && !all.is_nan())
            .unwrap_or(0)
    };
    (moved, who)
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
