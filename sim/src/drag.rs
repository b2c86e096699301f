//! The drag-law interface: what a family of equations of motion provides
//! to the run loop. Implementations: [`crate::mean_drag`], [`crate::pair_drag`].

use crate::blocks::BLOCK;
use crate::blocks::team_for;
use crate::evaluation::{Evaluation, Instability};
use crate::forces;
use crate::lees_edwards::Cell;
use crate::system::System;
use durian_schema::choices::{Drag, Integrator};

pub trait DragLaw: Send {
    /// As in `RunInfo.drag`.
    fn drag(&self) -> Drag;
    /// As in `RunInfo.integrator`.
    fn integrator(&self) -> Integrator;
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
    /// `evaluate`, then `advance`, in fewer passes where the law can. The
    /// run loop calls it on steps that emit no frame (a frame needs the
    /// state between the two); the state left and the results are the same
    /// bits as the two calls give.
    fn evaluate_and_advance(
        &mut self,
        sys: &mut System,
        gdot: f64,
        step: u64,
        dt: f64,
        strain_next: f64,
    ) -> Result<(Evaluation, (f64, usize)), Instability> {
        let e = self.evaluate(sys, gdot, step)?;
        Ok((e, self.advance(sys, gdot, dt, strain_next)))
    }
    /// Drops what the law keeps from step to step besides the state in
    /// [`System`] (pair drag's factor, and the Verlet list it is made on).
    /// The run loop calls it at every checkpoint: a run resumed there starts
    /// without them, and so goes on as the run that wrote it.
    fn forget_caches(&mut self, _sys: &mut System) {}
    /// An adaptive integrator's counts (steps taken and refused, force
    /// evaluations, step lengths); none for a fixed step.
    fn step_stats(&self) -> Option<&crate::rkc::StepStats> {
        None
    }
    fn step_stats_mut(&mut self) -> Option<&mut crate::rkc::StepStats> {
        None
    }
}

/// One block's positions and non-affine displacements, to be moved.
pub struct Particles<'a> {
    pub x: &'a mut [f64],
    pub y: &'a mut [f64],
    pub ux: &'a mut [f64],
    pub uy: &'a mut [f64],
}

/// The arrays of the move, by blocks of [`BLOCK`].
pub fn particle_chunks<'a>(
    x: &'a mut [f64],
    y: &'a mut [f64],
    ux: &'a mut [f64],
    uy: &'a mut [f64],
) -> Vec<Particles<'a>> {
    x.chunks_mut(BLOCK)
        .zip(y.chunks_mut(BLOCK))
        .zip(ux.chunks_mut(BLOCK).zip(uy.chunks_mut(BLOCK)))
        .map(|((x, y), (ux, uy))| Particles { x, y, ux, uy })
        .collect()
}

/// Moves one block by `dt * v` plus the affine flow and wraps it into
/// `cell`, the cell at the end of the step: the largest squared step (NaN if
/// a position became NaN) and the largest squared displacement from `u_ref`.
///
/// The affine flow is taken at the mean of the step's first and last
/// heights, `y + dt v_y / 2`, the height the appendix-A rule subtracts:
/// then the position moves by exactly the non-affine step plus the rule's
/// affine part, and the displacement the simulator integrates is the sum
/// of the rule over its steps, the same (to rounding) as the rule rebuilds
/// from frames taken every step. It costs nothing in order: the height of
/// the affine flow is second-order accurate like Heun's, and more accurate
/// than Euler's start of the step.
#[inline(always)]
pub fn move_block(
    cell: &Cell,
    dt: f64,
    gdot: f64,
    p: Particles,
    v: (&[f64], &[f64]),
    u_ref: (&[f64], &[f64]),
) -> (f64, f64) {
    let Particles { x, y, ux, uy } = p;
    #[cfg(target_arch = "x86_64")]
    let (max2, moved2) = if forces::Width::of_this_cpu() >= forces::Width::Avx2 {
        // SAFETY: `Width::of_this_cpu` found AVX2 on this CPU.
        unsafe { move_avx2(dt, gdot, (x, y), (ux, uy), v, u_ref) }
    } else {
        move_unwrapped(dt, gdot, (x, y), (ux, uy), v, u_ref)
    };
    #[cfg(not(target_arch = "x86_64"))]
    let (max2, moved2) = move_unwrapped(dt, gdot, (x, y), (ux, uy), v, u_ref);
    // Apart, so that the loop of the move has no branch: the few particles
    // that left the cell (or whose position is NaN, which is in no cell:
    // the max above would have skipped it).
    let outside: usize = (0..x.len())
        .map(|k| usize::from(!cell.contains_branchless(x[k], y[k])))
        .sum();
    let mut nan = false;
    if outside > 0 {
        for k in 0..x.len() {
            if !cell.contains(x[k], y[k]) {
                nan |= x[k].is_nan() || y[k].is_nan();
                (x[k], y[k]) = cell.wrap(x[k], y[k]);
            }
        }
    }
    (if nan { f64::NAN } else { max2 }, moved2)
}

/// Combines the blocks' results of a move: notes the displacement since the
/// list build, and finds the particle of a suspicious step.
pub fn move_outcome(
    sys: &mut System,
    blocks: &[(f64, f64)],
    dt: f64,
    (vx, vy): (&[f64], &[f64]),
) -> (f64, usize) {
    // NaN sticks: a block's NaN makes the step's.
    let larger = |a: f64, b: f64| if b > a || b.is_nan() { b } else { a };
    let (max2, moved2) = blocks
        .iter()
        .fold((0.0, 0.0), |(m, d), b| (larger(m, b.0), larger(d, b.1)));
    sys.neighbors.note_moved(moved2);
    let moved = max2.sqrt();
    let who = if moved <= 0.5 * sys.neighbors.skin {
        0
    } else {
        // The first particle whose step is the largest or not finite.
        let step2 = |i: usize| (dt * vx[i]).powi(2) + (dt * vy[i]).powi(2);
        (0..sys.n())
            .find(|&i| {
                let (x, y) = (sys.x[i], sys.y[i]);
                x.is_nan() || y.is_nan() || step2(i).is_nan() || step2(i) == max2
            })
            .unwrap_or(0)
    };
    (moved, who)
}

/// The move of one block, unwrapped: the largest squared step and the
/// largest squared displacement from `u_ref`.
#[inline(always)]
fn move_unwrapped(
    dt: f64,
    gdot: f64,
    (x, y): (&mut [f64], &mut [f64]),
    (ux, uy): (&mut [f64], &mut [f64]),
    (vx, vy): (&[f64], &[f64]),
    (rx, ry): (&[f64], &[f64]),
) -> (f64, f64) {
    let len = x.len();
    let (y, ux, uy, vx, vy, rx, ry) = (
        &mut y[..len],
        &mut ux[..len],
        &mut uy[..len],
        &vx[..len],
        &vy[..len],
        &rx[..len],
        &ry[..len],
    );
    let (mut max2, mut moved2): (f64, f64) = (0.0, 0.0);
    for k in 0..len {
        let dux = dt * vx[k];
        let duy = dt * vy[k];
        let ym = y[k] + 0.5 * duy;
        x[k] = x[k] + dt * gdot * ym + dux;
        y[k] += duy;
        ux[k] += dux;
        uy[k] += duy;
        let d2 = dux * dux + duy * duy;
        max2 = if d2 > max2 { d2 } else { max2 };
        let (mx, my) = (ux[k] - rx[k], uy[k] - ry[k]);
        let m2 = mx * mx + my * my;
        moved2 = if m2 > moved2 { m2 } else { moved2 };
    }
    (max2, moved2)
}

/// [`move_unwrapped`] four particles at a time in AVX2: the same operations
/// in the same order, so the same positions; the maxima of non-negative
/// numbers do not depend on the order they are taken in.
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn move_avx2(
    dt: f64,
    gdot: f64,
    (x, y): (&mut [f64], &mut [f64]),
    (ux, uy): (&mut [f64], &mut [f64]),
    (vx, vy): (&[f64], &[f64]),
    (rx, ry): (&[f64], &[f64]),
) -> (f64, f64) {
    use std::arch::x86_64::*;
    let len = x.len();
    assert!(
        [
            y.len(),
            ux.len(),
            uy.len(),
            vx.len(),
            vy.len(),
            rx.len(),
            ry.len()
        ]
        .iter()
        .all(|&l| l >= len)
    );
    let whole = len / 4 * 4;
    let (tdt, tdg) = (_mm256_set1_pd(dt), _mm256_set1_pd(dt * gdot));
    let half = _mm256_set1_pd(0.5);
    let (mut max2, mut moved2) = (_mm256_setzero_pd(), _mm256_setzero_pd());
    // SAFETY: k + 4 <= whole <= len, within every slice (asserted above).
    unsafe {
        let at = |s: &[f64], k: usize| _mm256_loadu_pd(s.as_ptr().add(k));
        let put = |s: &mut [f64], k: usize, v: __m256d| _mm256_storeu_pd(s.as_mut_ptr().add(k), v);
        for k in (0..whole).step_by(4) {
            let dux = _mm256_mul_pd(tdt, at(vx, k));
            let duy = _mm256_mul_pd(tdt, at(vy, k));
            let ym = _mm256_add_pd(at(y, k), _mm256_mul_pd(half, duy));
            put(
                x,
                k,
                _mm256_add_pd(_mm256_add_pd(at(x, k), _mm256_mul_pd(tdg, ym)), dux),
            );
            put(y, k, _mm256_add_pd(at(y, k), duy));
            let nux = _mm256_add_pd(at(ux, k), dux);
            let nuy = _mm256_add_pd(at(uy, k), duy);
            put(ux, k, nux);
            put(uy, k, nuy);
            let d2 = _mm256_add_pd(_mm256_mul_pd(dux, dux), _mm256_mul_pd(duy, duy));
            // max_pd(b, a) is `if b > a { b } else { a }`: NaN never wins.
            max2 = _mm256_max_pd(d2, max2);
            let (mx, my) = (_mm256_sub_pd(nux, at(rx, k)), _mm256_sub_pd(nuy, at(ry, k)));
            moved2 = _mm256_max_pd(
                _mm256_add_pd(_mm256_mul_pd(mx, mx), _mm256_mul_pd(my, my)),
                moved2,
            );
        }
    }
    let (mut m, mut d) = ([0.0; 4], [0.0; 4]);
    // SAFETY: four f64 each.
    unsafe {
        _mm256_storeu_pd(m.as_mut_ptr(), max2);
        _mm256_storeu_pd(d.as_mut_ptr(), moved2);
    }
    let (tail_max2, tail_moved2) = move_unwrapped(
        dt,
        gdot,
        (&mut x[whole..len], &mut y[whole..len]),
        (&mut ux[whole..len], &mut uy[whole..len]),
        (&vx[whole..len], &vy[whole..len]),
        (&rx[whole..len], &ry[whole..len]),
    );
    let larger = |a: f64, b: f64| if b > a { b } else { a };
    (
        m.into_iter().fold(tail_max2, larger),
        d.into_iter().fold(tail_moved2, larger),
    )
}

/// A forward-Euler step with the velocities the last `evaluate` left in
/// `sys.vx`, `sys.vy` (mean drag's Euler, pair drag): every particle moves
/// by `dt * v` plus the affine flow at its mean height over the step (see
/// [`move_block`]), `dt * v` is added to its non-affine displacement (so
/// position and displacement stay exactly consistent), and it is wrapped
/// into the cell at `strain_next`.
///
/// Returns the largest `|dt * v|` (NaN if any is) and, where that is more
/// than half the Verlet skin or not finite, the particle that made it (the
/// search costs a second pass, so an ordinary step skips it).
pub fn euler_step(sys: &mut System, gdot: f64, dt: f64, strain_next: f64) -> (f64, usize) {
    let n = sys.n();
    sys.cell.set_strain(strain_next);
    let cell = sys.cell;
    let (vx, vy) = (&sys.vx[..n], &sys.vy[..n]);
    let u_ref = sys.neighbors.reference(n);
    let block = |b: usize, p: Particles| {
        let r = b * BLOCK..b * BLOCK + p.x.len();
        let v = (&vx[r.clone()], &vy[r.clone()]);
        move_block(&cell, dt, gdot, p, v, (&u_ref.0[r.clone()], &u_ref.1[r]))
    };
    let chunks = particle_chunks(&mut sys.x, &mut sys.y, &mut sys.ux, &mut sys.uy);
    let blocks = forces::run_blocks(team_for(&sys.team, n), chunks, block);
    let (vx, vy) = (std::mem::take(&mut sys.vx), std::mem::take(&mut sys.vy));
    let moved = move_outcome(sys, &blocks, dt, (&vx, &vy));
    (sys.vx, sys.vy) = (vx, vy);
    moved
}
