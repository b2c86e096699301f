//! A step that follows the dynamics: the second-order Runge-Kutta-Chebyshev
//! method (RKC; Sommeijer, Shampine and Verwer 1998) under local error
//! control, for both massless drag laws. What it integrates is the
//! [`Velocities`] of a law: mean drag's `F / b`, or pair drag's velocity
//! solve `M^-1 (F + b gdot A)` (`M = b (eps I + L)`), whose Jacobian
//! `-M^-1 H` is similar to a symmetric matrix and so has a real,
//! non-positive spectrum too (reaching about -1.8 at phi = 0.9, against
//! mean drag's -10: pair drag's stages are fewer, each one a solve).
//!
//! Why this method: mean drag is `du/dt = F(u)/b` with Jacobian `-H/b`,
//! whose spectrum is real and reaches `-lambda_max(H)/b` (about -10 here).
//! An explicit method of fixed step must stay below `2 b / lambda_max`
//! whatever the motion, so slow loading costs as many force evaluations as
//! an avalanche. RKC's s stages are Chebyshev polynomials whose real
//! stability interval grows like `0.65 s^2`: a step of length `tau` costs
//! `s ~ sqrt(1.54 tau rho)` evaluations, so evaluations per unit time fall
//! like `1/sqrt(tau)` as the error control lets the step grow. Each stage is
//! one force evaluation, like an explicit step, so nothing else (no
//! Hessian solve, no Newton iteration) enters, and the forces, the Verlet
//! list and the Lees-Edwards cell are those of the fixed-step integrators.
//!
//! The run loop's step (`RunInfo.dt`) is then the interval between the
//! instants the state is sampled (observables, frames): [`Rkc::advance`]
//! takes as many steps of its own as the error allows and lands exactly on
//! the next instant.
//!
//! Error control: the embedded estimate of RKC,
//! `E = 0.8 (u_n - u_{n+1}) + 0.4 tau (v_n + v_{n+1})`, on every particle's
//! non-affine displacement; a step is accepted when the [`ErrorNorm`] of the
//! `|E_i|` (by default the largest) is at most the tolerance (a length), and
//! the next step follows from the last two errors (RKC's controller). A step
//! whose largest non-affine move would exceed a quarter of the Verlet skin
//! is refused too, so that no pair can pass through another between two
//! force evaluations.
//!
//! The spectral radius `rho = lambda_max(H)/b` sets the number of stages.
//! It comes from power iteration on finite differences of the forces (each
//! iteration one force evaluation, counted), at the start and every
//! [`RHO_EVERY`] steps from the last eigenvector, times a safety of 1.1
//! (an underestimate shows as an error far above the tolerance, which
//! refuses the step and has rho estimated again).

mod coefficients;
mod step_stats;

pub use step_stats::{DT_BINS, StepStats, dt_bin_edge};

use crate::evaluation::{Evaluation, Instability};
use crate::system::System;
use coefficients::{Coefficients, longest_step, stages_for};
use serde::{Deserialize, Serialize};

/// The right-hand side that RKC integrates: the non-affine velocities of a
/// massless drag law at the state in `sys`.
pub trait Velocities {
    /// Forces and non-affine velocities (`sys.vx`, `sys.vy`, from which a
    /// solve may start) at the current positions and strain, with what the
    /// observables need of them.
    fn velocities(&mut self, sys: &mut System, gdot: f64) -> Result<Evaluation, Instability>;

    /// The largest rate `lambda_max` of the linearised dynamics at the
    /// evaluated state in `sys` (its forces and velocities are those of
    /// [`Velocities::velocities`] there), by `iterations` of power iteration
    /// from `start`, with the last iterate. Leaves the state as it was,
    /// forces and velocities included; counts what it evaluates in `stats`.
    fn stiffest_rate(
        &mut self,
        sys: &mut System,
        start: Vec<[f64; 2]>,
        iterations: usize,
        stats: &mut StepStats,
    ) -> (f64, Vec<[f64; 2]>);
}

/// Accepted steps between two estimates of the spectral radius.
pub const RHO_EVERY: u64 = 50;

/// The factor on the estimated spectral radius (power iteration approaches
/// it from below).
const SAFETY: f64 = 1.1;

/// The most stages of one step: the stability interval is then
/// `0.65 * 200^2 = 26000` in units of `1/rho`, i.e. steps of over 2000
/// time units here, beyond what any sampling interval asks for.
pub const MAX_STAGES: usize = 200;

/// `combine` folded over particles of `|a_i - b_i|^2` (`b` = 0 when none),
/// from 0, in four lanes so that it vectorises (the lanes folded in order,
/// then the rest).
fn fold_distance2(
    (ax, ay): (&[f64], &[f64]),
    b: Option<(&[f64], &[f64])>,
    combine: impl Fn(f64, f64) -> f64,
) -> f64 {
    let n = ax.len();
    let (ay, (bx, by)) = (
        &ay[..n],
        b.map_or((&[][..], &[][..]), |(x, y)| (&x[..n], &y[..n])),
    );
    let d2 = |i: usize| {
        let (dx, dy) = match b {
            Some(_) => (ax[i] - bx[i], ay[i] - by[i]),
            None => (ax[i], ay[i]),
        };
        dx * dx + dy * dy
    };
    let mut lanes = [0.0f64; 4];
    let whole = n / 4 * 4;
    for c in (0..whole).step_by(4) {
        for l in 0..4 {
            lanes[l] = combine(lanes[l], d2(c + l));
        }
    }
    let lanes = lanes.into_iter().fold(0.0, &combine);
    (whole..n).fold(lanes, |m, i| combine(m, d2(i)))
}

/// The largest `|a - b|^2` over particles of the 2-vectors `a` and `b`
/// (`b` = 0 when none). NaN never wins a comparison, so it is not seen here
/// (the caller checks the energy).
fn largest_distance2(a: (&[f64], &[f64]), b: Option<(&[f64], &[f64])>) -> f64 {
    fold_distance2(a, b, |m, d2| if d2 > m { d2 } else { m })
}

/// The mean of `|a|^2` over particles of the 2-vector `a`. A NaN stays
/// NaN, which the caller refuses.
fn mean_length2(a: (&[f64], &[f64])) -> f64 {
    fold_distance2(a, None, |s, d2| s + d2) / a.0.len().max(1) as f64
}

/// How one step's errors `|E_i|` over particles are measured against the
/// tolerance.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ErrorNorm {
    /// The largest |E_i|: every particle's error within the tolerance
    #[default]
    Max,
    /// The root mean square of |E_i| (RKC's own norm): does not grow with N at fixed physics
    Rms,
}

impl ErrorNorm {
    /// As in the `[sim]` table and on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            ErrorNorm::Max => "max",
            ErrorNorm::Rms => "rms",
        }
    }
}

impl std::fmt::Display for ErrorNorm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A displacement of every particle from the start of the step: x (with
/// the affine flow), y, and the non-affine x (the non-affine y is y's).
#[derive(Clone, Default)]
struct Displacement {
    x: Vec<f64>,
    y: Vec<f64>,
    ux: Vec<f64>,
}

impl Displacement {
    /// `n` zeros (the start of a step, `Y_0 - Y_0`).
    fn zero(&mut self, n: usize) {
        for v in [&mut self.x, &mut self.y, &mut self.ux] {
            v.clear();
            v.resize(n, 0.0);
        }
    }

    /// `n` entries, whatever they hold (a stage about to be written whole).
    fn size(&mut self, n: usize) {
        for v in [&mut self.x, &mut self.y, &mut self.ux] {
            v.resize(n, 0.0);
        }
    }
}

pub struct Rkc {
    /// Largest error of a step in the particles' non-affine displacements,
    /// as `norm` measures it.
    pub tolerance: f64,
    pub norm: ErrorNorm,
    /// Steps of exactly this length, every one accepted (no error
    /// control): for measuring the method's order.
    pub fixed_step: Option<f64>,
    pub stats: StepStats,
    /// The step the controller proposes next (none: the first step).
    proposal: Option<f64>,
    /// The last accepted step and its error, for the controller.
    last: Option<(f64, f64)>,
    /// Spectral radius of `H/b` (with the safety factor), its eigenvector,
    /// and the accepted steps since it was estimated.
    rho: Option<f64>,
    eigenvector: Vec<[f64; 2]>,
    since_rho: u64,
    /// The state at the start of the step and its non-affine velocities.
    x0: Vec<f64>,
    y0: Vec<f64>,
    ux0: Vec<f64>,
    uy0: Vec<f64>,
    v0x: Vec<f64>,
    v0y: Vec<f64>,
    f0x: Vec<f64>,
    f0y: Vec<f64>,
    prev: Displacement,
    cur: Displacement,
    next: Displacement,
    /// The last evaluation, at the state the step left (the next sample's
    /// evaluation), while that state stands.
    fresh: Option<Evaluation>,
}

/// The state an RKC step starts from must have been evaluated (forces and
/// velocities in `sys`): the run loop's evaluation does it.
impl Rkc {
    pub fn new(tolerance: f64, norm: ErrorNorm) -> Self {
        Rkc {
            tolerance,
            norm,
            fixed_step: None,
            stats: StepStats::default(),
            proposal: None,
            last: None,
            rho: None,
            eigenvector: Vec::new(),
            since_rho: 0,
            x0: Vec::new(),
            y0: Vec::new(),
            ux0: Vec::new(),
            uy0: Vec::new(),
            v0x: Vec::new(),
            v0y: Vec::new(),
            f0x: Vec::new(),
            f0y: Vec::new(),
            prev: Displacement::default(),
            cur: Displacement::default(),
            next: Displacement::default(),
            fresh: None,
        }
    }

    /// The forces and velocities at the current state: those the last step
    /// ended with when the state has not changed since, else evaluated.
    /// (What its solve cost is in the step counts already.)
    pub fn evaluate(
        &mut self,
        sys: &mut System,
        rate: &mut dyn Velocities,
        gdot: f64,
    ) -> Result<Evaluation, Instability> {
        match self.fresh.take() {
            Some(e) => Ok(e),
            None => self.stage(sys, rate, gdot),
        }
    }

    /// One evaluation of `rate`, counted with its solve.
    fn stage(
        &mut self,
        sys: &mut System,
        rate: &mut dyn Velocities,
        gdot: f64,
    ) -> Result<Evaluation, Instability> {
        self.stats.force_evaluations += 1;
        let e = rate.velocities(sys, gdot)?;
        self.stats.count_solve(&e);
        Ok(e)
    }

    /// Drops what carries from step to step (the step proposal, the
    /// spectral radius): a run resumed from a checkpoint starts there
    /// without them, and so does the run that wrote it.
    pub fn forget(&mut self) {
        self.proposal = None;
        self.last = None;
        self.rho = None;
        self.eigenvector.clear();
        self.since_rho = 0;
        self.fresh = None;
    }

    /// Advances by `span` (time) from the evaluated state in `sys` to the
    /// strain `strain_next`, in steps of its own, the last one clipped to
    /// land there. Returns the largest non-affine move of one step and the
    /// particle that made it.
    pub fn advance(
        &mut self,
        sys: &mut System,
        rate: &mut dyn Velocities,
        gdot: f64,
        span: f64,
        strain_next: f64,
    ) -> (f64, usize) {
        let strain0 = sys.cell.strain;
        let mut done = 0.0;
        let mut largest = (0.0f64, 0usize);
        loop {
            let remaining = span - done;
            let rho = self.spectral_radius(sys, rate);
            let wanted = self
                .fixed_step
                .or(self.proposal)
                .unwrap_or(1.0 / rho)
                .min(longest_step(MAX_STAGES, rho));
            // The last step lands on the sample: what remains is cut into
            // equal steps no longer than the proposal.
            // (A rounding hair above a whole number of steps is not one more.)
            let pieces = (remaining / wanted - 1e-9).ceil().max(1.0);
            let (tau, last) = if pieces <= 1.0 {
                (remaining, true)
            } else {
                (remaining / pieces, false)
            };
            let strain_end = if last {
                strain_next
            } else {
                strain0 + gdot * (done + tau)
            };
            match self.step(sys, rate, gdot, tau, rho, strain_end) {
                // (An accepted step's move is finite: `step` refuses others.)
                Ok(moved) => {
                    if moved.0 > largest.0 {
                        largest = moved;
                    }
                    if last {
                        return largest;
                    }
                    done += tau;
                }
                Err(()) => {
                    // Refused down to nothing (or a fixed step refused): hand
                    // the failure to the run loop's checks (a NaN move).
                    let shortest = 1e-12 * span.max(1.0);
                    let hopeless = self.fixed_step.is_some()
                        || self.proposal.is_none_or(|h| h.is_nan() || h <= shortest);
                    if hopeless {
                        return (f64::NAN, 0);
                    }
                }
            }
        }
    }

    /// One RKC step of length `tau` from the evaluated state in `sys`.
    /// Accepted: the state is the step's end, evaluated, and the result is
    /// its largest non-affine move. Refused: the state is back where it
    /// was and the proposal is shorter.
    fn step(
        &mut self,
        sys: &mut System,
        rate: &mut dyn Velocities,
        gdot: f64,
        tau: f64,
        rho: f64,
        strain_end: f64,
    ) -> Result<(f64, usize), ()> {
        let n = sys.n();
        let s = stages_for(tau, rho);
        let k = Coefficients::new(s);
        let strain0 = sys.cell.strain;
        let strain_at = |c: f64| strain0 + (strain_end - strain0) * c;
        // The start is kept aside (swapped, not copied: every stage
        // overwrites the system's arrays).
        self.swap_start(sys);
        // A solve's warm start: the velocities at the start (mean drag
        // overwrites them).
        sys.vx[..n].copy_from_slice(&self.v0x[..n]);
        sys.vy[..n].copy_from_slice(&self.v0y[..n]);
        self.prev.zero(n);
        self.cur.size(n);
        self.next.size(n);
        // Y_1 = mu~_1 tau F(Y_0), placed in `sys` for its evaluation.
        let h1 = k.mu_t[1] * tau;
        {
            let c = &mut self.cur;
            let (x0, y0) = (&self.x0[..n], &self.y0[..n]);
            let (ux0, uy0) = (&self.ux0[..n], &self.uy0[..n]);
            let (v0x, v0y) = (&self.v0x[..n], &self.v0y[..n]);
            let (cx, cy, cux) = (&mut c.x[..n], &mut c.y[..n], &mut c.ux[..n]);
            let (x, y) = (&mut sys.x[..n], &mut sys.y[..n]);
            let (ux, uy) = (&mut sys.ux[..n], &mut sys.uy[..n]);
            for i in 0..n {
                cx[i] = h1 * (gdot * y0[i] + v0x[i]);
                cy[i] = h1 * v0y[i];
                cux[i] = h1 * v0x[i];
                x[i] = x0[i] + cx[i];
                y[i] = y0[i] + cy[i];
                ux[i] = ux0[i] + cux[i];
                uy[i] = uy0[i] + cy[i];
            }
            let (rx, ry) = sys.neighbors.reference(n);
            let r2 = largest_distance2((ux, uy), Some((rx, ry)));
            sys.neighbors.note_moved(r2);
        }
        let mut end = None;
        let mut failed = false;
        for j in 2..=s {
            // F at Y_{j-1}, at its time; then Y_j, placed for the next.
            sys.cell.set_strain(strain_at(k.c[j - 1]));
            if self.stage(sys, rate, gdot).is_err() {
                failed = true;
                break;
            }
            let (mu, nu) = (k.mu[j], k.nu[j]);
            let (ht, hg) = (k.mu_t[j] * tau, k.gamma_t[j] * tau);
            let (p, c, q) = (&self.prev, &self.cur, &mut self.next);
            let (x0, y0) = (&self.x0[..n], &self.y0[..n]);
            let (ux0, uy0) = (&self.ux0[..n], &self.uy0[..n]);
            let (v0x, v0y) = (&self.v0x[..n], &self.v0y[..n]);
            let (px, py, pux) = (&p.x[..n], &p.y[..n], &p.ux[..n]);
            let (cx, cy, cux) = (&c.x[..n], &c.y[..n], &c.ux[..n]);
            let (qx, qy, qux) = (&mut q.x[..n], &mut q.y[..n], &mut q.ux[..n]);
            let (vx, vy) = (&sys.vx[..n], &sys.vy[..n]);
            let (x, y) = (&mut sys.x[..n], &mut sys.y[..n]);
            let (ux, uy) = (&mut sys.ux[..n], &mut sys.uy[..n]);
            for i in 0..n {
                let yj = y0[i] + cy[i];
                qx[i] = mu * cx[i]
                    + nu * px[i]
                    + ht * (gdot * yj + vx[i])
                    + hg * (gdot * y0[i] + v0x[i]);
                qy[i] = mu * cy[i] + nu * py[i] + ht * vy[i] + hg * v0y[i];
                qux[i] = mu * cux[i] + nu * pux[i] + ht * vx[i] + hg * v0x[i];
                x[i] = x0[i] + qx[i];
                y[i] = y0[i] + qy[i];
                ux[i] = ux0[i] + qux[i];
                uy[i] = uy0[i] + qy[i];
            }
            // The largest move since the list was built (so the list needs
            // no pass of its own).
            let (rx, ry) = sys.neighbors.reference(n);
            let r2 = largest_distance2((ux, uy), Some((rx, ry)));
            sys.neighbors.note_moved(r2);
            std::mem::swap(&mut self.prev, &mut self.cur);
            std::mem::swap(&mut self.cur, &mut self.next);
        }
        // The step's affine part at the mean of its first and last heights,
        // as the fixed-step moves take it (`drag::move_block`), so that the
        // displacement integrated is the sum of the appendix-A rule over the
        // steps. Second order like the stages' own combination.
        {
            let c = &self.cur;
            let (x0, y0) = (&self.x0[..n], &self.y0[..n]);
            let (cy, cux) = (&c.y[..n], &c.ux[..n]);
            let x = &mut sys.x[..n];
            for i in 0..n {
                x[i] = x0[i] + (gdot * tau * (y0[i] + 0.5 * cy[i]) + cux[i]);
            }
        }
        // The step's largest non-affine move (of its last stage, the end),
        // and the error from F at the end.
        let moved2 = largest_distance2((&self.cur.ux[..n], &self.cur.y[..n]), None);
        let moved = moved2.sqrt();
        let mut err = f64::INFINITY;
        if !failed && moved.is_finite() && moved <= 0.25 * sys.neighbors.skin {
            sys.cell.set_strain(strain_end);
            end = self.stage(sys, rate, gdot).ok();
        }
        if end.is_some() {
            let c = &self.cur;
            let (cy, cux) = (&c.y[..n], &c.ux[..n]);
            let (v0x, v0y) = (&self.v0x[..n], &self.v0y[..n]);
            let (vx, vy) = (&sys.vx[..n], &sys.vy[..n]);
            let (ex, ey) = (&mut self.next.x[..n], &mut self.next.y[..n]);
            for i in 0..n {
                ex[i] = -0.8 * cux[i] + 0.4 * tau * (v0x[i] + vx[i]);
                ey[i] = -0.8 * cy[i] + 0.4 * tau * (v0y[i] + vy[i]);
            }
            let e2 = match self.norm {
                ErrorNorm::Max => largest_distance2((ex, ey), None),
                ErrorNorm::Rms => mean_length2((ex, ey)),
            };
            err = e2.sqrt() / self.tolerance;
        }
        // A position gone NaN leaves the maxima above alone (NaN never
        // wins a comparison) but not the energy; a failed solve refuses the
        // step too (a shorter one changes fewer contacts).
        if err.is_nan() || end.is_none_or(|e| !e.totals.energy.is_finite()) {
            err = f64::INFINITY;
        }
        if err <= 1.0 || (self.fixed_step.is_some() && err.is_finite()) {
            // The controller of RKC: the plain estimate, and where the last
            // step was accepted the one that also uses its error.
            let mut fac = if err > 0.0 {
                0.8 * err.powf(-1.0 / 3.0)
            } else {
                10.0
            };
            if let Some((h_last, err_last)) = self.last
                && err > 0.0
                && err_last > 0.0
            {
                fac = fac.min(0.8 * (tau / h_last) * err_last.cbrt() / err.powf(2.0 / 3.0));
            }
            let fac = fac.clamp(0.1, 10.0);
            self.proposal = Some(tau * fac);
            self.last = Some((tau, err));
            self.stats.accept(tau, s);
            self.since_rho += 1;
            sys.wrap_all();
            self.fresh = end;
            // The particle of the largest move, for the run loop's message.
            let c = &self.cur;
            let who = (0..n)
                .find(|&i| c.ux[i] * c.ux[i] + c.y[i] * c.y[i] == moved2)
                .unwrap_or(0);
            Ok((moved, who))
        } else {
            self.stats.rejected += 1;
            let fac = if err.is_finite() {
                (0.8 * err.powf(-1.0 / 3.0)).clamp(0.1, 0.9)
            } else {
                0.25
            };
            self.proposal = Some(tau * fac);
            // An error far above the tolerance is the mark of a stiff mode
            // outside the stability interval: the packing stiffened.
            if err > 100.0 {
                self.rho = None;
            }
            self.restore(sys, strain0);
            Err(())
        }
    }

    /// Back to the start of a refused step, forces and velocities included.
    fn restore(&mut self, sys: &mut System, strain0: f64) {
        sys.cell.set_strain(strain0);
        self.swap_start(sys);
        self.fresh = None;
    }

    /// Exchanges the system's state (positions, displacements, velocities,
    /// forces) with the start kept aside.
    fn swap_start(&mut self, sys: &mut System) {
        let n = sys.n();
        for (a, b) in [
            (&mut sys.x, &mut self.x0),
            (&mut sys.y, &mut self.y0),
            (&mut sys.ux, &mut self.ux0),
            (&mut sys.uy, &mut self.uy0),
            (&mut sys.vx, &mut self.v0x),
            (&mut sys.vy, &mut self.v0y),
            (&mut sys.fx, &mut self.f0x),
            (&mut sys.fy, &mut self.f0y),
        ] {
            b.resize(n, 0.0);
            std::mem::swap(a, b);
        }
    }

    /// `rho = 1.1 lambda_max` of the linearised dynamics, estimated afresh when there is none
    /// or it is [`RHO_EVERY`] steps old. Leaves the state of `sys` as it
    /// was (its forces and velocities too).
    fn spectral_radius(&mut self, sys: &mut System, rate: &mut dyn Velocities) -> f64 {
        if let Some(rho) = self.rho
            && self.since_rho < RHO_EVERY
        {
            return rho;
        }
        let n = sys.n();
        let (start, iterations) = if self.eigenvector.len() == n {
            (std::mem::take(&mut self.eigenvector), 8)
        } else {
            (crate::power_iteration::power_start(n), 40)
        };
        let (lambda, v) = rate.stiffest_rate(sys, start, iterations, &mut self.stats);
        self.eigenvector = v;
        let rho = SAFETY * lambda;
        self.rho = Some(rho);
        self.since_rho = 0;
        rho
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Both norms over every length (whole lanes of four and the rest),
    /// against the plain sums; a NaN makes the mean NaN (refused) and is
    /// passed over by the maximum (the energy catches it).
    #[test]
    fn the_norms_take_every_particle() {
        for n in 0..11 {
            let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).sin()).collect();
            let y: Vec<f64> = (0..n).map(|i| (i as f64 * 1.3).cos()).collect();
            let d2 = |i: usize| x[i] * x[i] + y[i] * y[i];
            let mean = (0..n).map(d2).sum::<f64>() / n.max(1) as f64;
            let max = (0..n).map(d2).fold(0.0, f64::max);
            assert!(
                (mean_length2((&x, &y)) - mean).abs() <= 1e-15 * mean.max(1.0),
                "n {n}"
            );
            assert_eq!(largest_distance2((&x, &y), None), max, "n {n}");
        }
        let mut x = vec![0.1; 7];
        x[6] = f64::NAN;
        assert!(mean_length2((&x, &[0.0; 7])).is_nan());
        assert_eq!(largest_distance2((&x, &[0.0; 7]), None), 0.1 * 0.1);
    }

    #[test]
    fn the_stage_coefficients_integrate_a_constant_and_a_linear_rate_exactly() {
        // y' = 1 gives c_s = 1 (the step's end); second order: a scalar
        // linear problem y' = -lambda y over a small step matches
        // exp(-lambda tau) to O(tau^3).
        for s in [2, 3, 5, 10, 50, 200] {
            let k = Coefficients::new(s);
            assert!((k.c[s] - 1.0).abs() < 1e-12, "s = {s}: c_s = {}", k.c[s]);
            let step = |z: f64| {
                // Y_j for y' = lambda y with z = lambda tau, y0 = 1.
                let (mut p, mut c) = (1.0, 1.0 + k.mu_t[1] * z);
                for j in 2..=s {
                    let q = (1.0 - k.mu[j] - k.nu[j])
                        + k.mu[j] * c
                        + k.nu[j] * p
                        + k.mu_t[j] * z * c
                        + k.gamma_t[j] * z;
                    (p, c) = (c, q);
                }
                c
            };
            let (z1, z2) = (-1e-2, -2e-2);
            let e1 = (step(z1) - z1.exp()).abs();
            let e2 = (step(z2) - z2.exp()).abs();
            let order = (e2 / e1).log2();
            assert!(order > 2.7, "s = {s}: local error order {order}");
            // Stable (|R| <= 1) over the whole interval that `stages_for` uses.
            let beta = longest_step(s, 1.0);
            for m in 1..=400 {
                let z = -beta * m as f64 / 400.0;
                assert!(step(z).abs() <= 1.0 + 1e-12, "s = {s}: |R({z})| > 1");
            }
        }
    }

    #[test]
    fn stages_grow_with_the_square_root_of_the_step() {
        assert_eq!(stages_for(0.01, 10.0), 2);
        for s in [3, 10, 100] {
            let tau = longest_step(s, 10.0);
            assert_eq!(stages_for(tau * 0.999, 10.0), s);
            assert_eq!(stages_for(tau * 1.001, 10.0), s + 1);
        }
        assert_eq!(stages_for(1e9, 10.0), MAX_STAGES);
    }
}
