//! Mean drag: `F^D_i = -b (v_i - gdot y_i x^)`, massless, so
//! `dr_i/dt = gdot y_i x^ + F_i / b` and the non-affine velocity is `F_i / b`.
//! Integrated by forward Euler or by Heun's predictor-corrector (the thesis's
//! first-order predictor-corrector, second-order accurate) at a fixed step,
//! or by [`crate::rkc`] with a step under error control.

use crate::blocks::BLOCK;
use crate::blocks::team_for;
use crate::drag::{DragLaw, Particles, euler_step, move_block, move_outcome, particle_chunks};
use crate::evaluation::{Evaluation, Instability};
use crate::forces;
use crate::rkc::{ErrorNorm, Rkc, StepStats, Velocities};
use crate::system::System;
use durian_schema::choices::Drag;

// Mean drag's integrators were defined here before pair drag's joined them.
pub use durian_schema::choices::Integrator;

/// Mean drag's non-affine velocities `F / b`, for [`Rkc`]: a force pass.
pub struct Drift;

impl Velocities for Drift {
    fn velocities(&mut self, sys: &mut System, _gdot: f64) -> Result<Evaluation, Instability> {
        let (totals, v2) = sys.forces_and_velocities();
        Ok(Evaluation {
            totals,
            dissipation: sys.b * v2,
            ..Default::default()
        })
    }

    /// `lambda_max(H) / b`, with `H v ~ -(F(r + h v) - F(r)) / h` from
    /// finite differences of the forces (`h v` at most 1e-7 long).
    fn stiffest_rate(
        &mut self,
        sys: &mut System,
        start: Vec<[f64; 2]>,
        iterations: usize,
        stats: &mut StepStats,
    ) -> (f64, Vec<[f64; 2]>) {
        let n = sys.n();
        let (x0, y0, ux0, uy0) = (sys.x.clone(), sys.y.clone(), sys.ux.clone(), sys.uy.clone());
        let (f0x, f0y) = (sys.fx.clone(), sys.fy.clone());
        let (lambda, v) = crate::power_iteration::power_iteration(start, iterations, |v| {
            let vmax = v.iter().map(|a| a[0].hypot(a[1])).fold(0.0, f64::max);
            let h = 1e-7 / vmax.max(1e-300);
            for i in 0..n {
                sys.x[i] = x0[i] + h * v[i][0];
                sys.y[i] = y0[i] + h * v[i][1];
                sys.ux[i] = ux0[i] + h * v[i][0];
                sys.uy[i] = uy0[i] + h * v[i][1];
            }
            sys.forces();
            stats.force_evaluations += 1;
            (0..n)
                .map(|i| [-(sys.fx[i] - f0x[i]) / h, -(sys.fy[i] - f0y[i]) / h])
                .collect()
        });
        (sys.x, sys.y, sys.ux, sys.uy, sys.fx, sys.fy) = (x0, y0, ux0, uy0, f0x, f0y);
        (lambda / sys.b, v)
    }
}

pub struct MeanDrag {
    pub integrator: Integrator,
    // Heun's predictor state, kept to avoid allocating per step.
    xp: Vec<f64>,
    yp: Vec<f64>,
    vxm: Vec<f64>,
    vym: Vec<f64>,
    ux0: Vec<f64>,
    uy0: Vec<f64>,
    rkc: Option<Rkc>,
}

impl MeanDrag {
    /// A fixed-step integrator (Euler or Heun); `Integrator::Rkc` gets
    /// [`MeanDrag::adaptive`]'s default tolerance.
    ///
    /// # Panics
    /// For `Integrator::SemiImplicit`, pair drag's scheme.
    pub fn new(integrator: Integrator) -> Self {
        assert!(
            integrator != Integrator::SemiImplicit,
            "semi-implicit is pair drag's scheme, not mean drag's"
        );
        Self {
            rkc: (integrator == Integrator::Rkc)
                .then(|| Rkc::new(crate::params::DEFAULT_STEP_TOLERANCE, ErrorNorm::Max)),
            integrator,
            xp: Vec::new(),
            yp: Vec::new(),
            vxm: Vec::new(),
            vym: Vec::new(),
            ux0: Vec::new(),
            uy0: Vec::new(),
        }
    }

    /// The RKC integrator, if this is one (to set a fixed step).
    pub fn rkc_mut(&mut self) -> Option<&mut Rkc> {
        self.rkc.as_mut()
    }

    /// Under the adaptive integrator `rkc` (its tolerance and norm).
    pub fn adaptive(rkc: Rkc) -> Self {
        let mut m = Self::new(Integrator::Rkc);
        m.rkc = Some(rkc);
        m
    }
}

impl DragLaw for MeanDrag {
    fn drag(&self) -> Drag {
        Drag::Mean
    }

    fn integrator(&self) -> Integrator {
        self.integrator
    }

    fn evaluate(
        &mut self,
        sys: &mut System,
        gdot: f64,
        _step: u64,
    ) -> Result<Evaluation, Instability> {
        match self.rkc.as_mut() {
            Some(rkc) => rkc.evaluate(sys, &mut Drift, gdot),
            None => Drift.velocities(sys, gdot),
        }
    }

    fn advance(&mut self, sys: &mut System, gdot: f64, dt: f64, strain_next: f64) -> (f64, usize) {
        match self.integrator {
            Integrator::Euler => euler_step(sys, gdot, dt, strain_next),
            Integrator::Heun => self.heun(sys, gdot, dt, strain_next),
            Integrator::Rkc => {
                let rkc = self.rkc.as_mut().expect("an RKC integrator");
                rkc.advance(sys, &mut Drift, gdot, dt, strain_next)
            }
            Integrator::SemiImplicit => unreachable!("refused by MeanDrag::new"),
        }
    }

    fn evaluate_and_advance(
        &mut self,
        sys: &mut System,
        gdot: f64,
        step: u64,
        dt: f64,
        strain_next: f64,
    ) -> Result<(Evaluation, (f64, usize)), Instability> {
        match self.integrator {
            Integrator::Euler => Ok(euler_in_one_pass(sys, gdot, dt, strain_next)),
            Integrator::Heun => Ok(self.heun_in_two_passes(sys, gdot, dt, strain_next)),
            Integrator::Rkc => {
                let e = self.evaluate(sys, gdot, step)?;
                Ok((e, self.advance(sys, gdot, dt, strain_next)))
            }
            Integrator::SemiImplicit => unreachable!("refused by MeanDrag::new"),
        }
    }

    fn step_stats(&self) -> Option<&StepStats> {
        self.rkc.as_ref().map(|r| &r.stats)
    }

    fn step_stats_mut(&mut self) -> Option<&mut StepStats> {
        self.rkc.as_mut().map(|r| &mut r.stats)
    }

    fn forget_caches(&mut self, sys: &mut System) {
        if let Some(rkc) = self.rkc.as_mut() {
            rkc.forget();
            // The list too, so that a resumed run builds where this one does.
            sys.neighbors.invalidate();
        }
    }
}

/// A whole Euler step in the force loop's two passes: the second, block by
/// block, finishes the forces, sets `v = F / b` and moves the block (its
/// neighbours' forces are done by then, so moving it changes no one's).
fn euler_in_one_pass(
    sys: &mut System,
    gdot: f64,
    dt: f64,
    strain_next: f64,
) -> (Evaluation, (f64, usize)) {
    sys.refresh_neighbors();
    let n = sys.n();
    let team = sys.team.clone();
    let team = team_for(&team, n);
    let (mut fx, mut fy) = (std::mem::take(&mut sys.fx), std::mem::take(&mut sys.fy));
    let (mut vx, mut vy) = (std::mem::take(&mut sys.vx), std::mem::take(&mut sys.vy));
    let mut pairs = std::mem::take(&mut sys.pairs);
    let totals = forces::pair_pass(&sys.config(), &mut pairs.cross, (&mut fx, &mut fy), team);
    let mut cell = sys.cell;
    cell.set_strain(strain_next);
    let inv_b = 1.0 / sys.b;
    let u_ref = sys.neighbors.reference(n);
    let items: Vec<_> = particle_chunks(&mut sys.x, &mut sys.y, &mut sys.ux, &mut sys.uy)
        .into_iter()
        .zip(vx.chunks_mut(BLOCK).zip(vy.chunks_mut(BLOCK)))
        .collect();
    let blocks = forces::cross_pass(
        &sys.neighbors,
        &pairs.cross,
        (&mut fx, &mut fy),
        items,
        team,
        |b, fxb, fyb, (p, (vxb, vyb))| {
            let v2 = forces::velocities_of(inv_b, (fxb, fyb), (vxb, vyb));
            let r = b * BLOCK..b * BLOCK + vxb.len();
            let u_ref = (&u_ref.0[r.clone()], &u_ref.1[r]);
            let moved = move_block(&cell, dt, gdot, p, (vxb, vyb), u_ref);
            (v2, moved)
        },
    );
    sys.cell = cell;
    let v2 = blocks.iter().fold(0.0, |t, b| t + b.0);
    let moves: Vec<(f64, f64)> = blocks.iter().map(|b| b.1).collect();
    (sys.fx, sys.fy, sys.pairs) = (fx, fy, pairs);
    let moved = move_outcome(sys, &moves, dt, (&vx, &vy));
    (sys.vx, sys.vy) = (vx, vy);
    let e = Evaluation {
        totals,
        dissipation: sys.b * v2,
        ..Default::default()
    };
    (e, moved)
}

/// Heun's predictor on one block: an Euler step of the positions, unwrapped
/// (minimum images cope), and of the non-affine displacement (so that the
/// neighbour list sees it); returns the largest squared displacement of the
/// predictor from `u_ref`.
#[inline(always)]
fn predict_block(
    dt: f64,
    gdot: f64,
    (x, y, ux, uy): (&[f64], &[f64], &[f64], &[f64]),
    (vx, vy): (&[f64], &[f64]),
    out: Particles,
    (rx, ry): (&[f64], &[f64]),
) -> f64 {
    let len = x.len();
    let (y, ux, uy, vx, vy, rx, ry) = (
        &y[..len],
        &ux[..len],
        &uy[..len],
        &vx[..len],
        &vy[..len],
        &rx[..len],
        &ry[..len],
    );
    let Particles {
        x: xp,
        y: yp,
        ux: upx,
        uy: upy,
    } = out;
    let (xp, yp, upx, upy) = (
        &mut xp[..len],
        &mut yp[..len],
        &mut upx[..len],
        &mut upy[..len],
    );
    let mut moved2: f64 = 0.0;
    for k in 0..len {
        xp[k] = x[k] + dt * (gdot * y[k] + vx[k]);
        yp[k] = y[k] + dt * vy[k];
        upx[k] = ux[k] + dt * vx[k];
        upy[k] = uy[k] + dt * vy[k];
        let (mx, my) = (upx[k] - rx[k], upy[k] - ry[k]);
        let m2 = mx * mx + my * my;
        moved2 = if m2 > moved2 { m2 } else { moved2 };
    }
    moved2
}

/// The larger of two, the second where the first is not larger.
fn larger(a: f64, b: f64) -> f64 {
    if b > a { b } else { a }
}

impl MeanDrag {
    /// Heun's step from the state of the last `evaluate`: the predictor,
    /// then [`MeanDrag::correct_and_move`].
    fn heun(&mut self, sys: &mut System, gdot: f64, dt: f64, strain_next: f64) -> (f64, usize) {
        let n = sys.n();
        self.size_for(n);
        let team = sys.team.clone();
        let team = team_for(&team, n);
        let (ref_ux, ref_uy) = sys.neighbors.reference(n);
        let (x, y, ux, uy, vx, vy) = (&sys.x, &sys.y, &sys.ux, &sys.uy, &sys.vx, &sys.vy);
        let out = particle_chunks(&mut self.xp, &mut self.yp, &mut self.ux0, &mut self.uy0);
        let moved2 = forces::run_blocks(team, out, |b, out| {
            let r = b * BLOCK..b * BLOCK + out.x.len();
            let state = (&x[r.clone()], &y[r.clone()], &ux[r.clone()], &uy[r.clone()]);
            let v = (&vx[r.clone()], &vy[r.clone()]);
            predict_block(dt, gdot, state, v, out, (&ref_ux[r.clone()], &ref_uy[r]))
        });
        sys.neighbors
            .note_moved(moved2.into_iter().fold(0.0, larger));
        let forces = (std::mem::take(&mut sys.fx), std::mem::take(&mut sys.fy));
        let pairs = std::mem::take(&mut sys.pairs);
        self.correct_and_move(sys, forces, pairs, gdot, dt, strain_next)
    }

    /// [`MeanDrag::heun`] with its evaluation, in the two force loops'
    /// passes: the first loop's last pass makes the velocities and the
    /// predictor, block by block; the second's makes the predictor's
    /// velocities, the corrector and the move. The same operations on the
    /// same values as `evaluate` and `heun`, so the same bits.
    fn heun_in_two_passes(
        &mut self,
        sys: &mut System,
        gdot: f64,
        dt: f64,
        strain_next: f64,
    ) -> (Evaluation, (f64, usize)) {
        let n = sys.n();
        self.size_for(n);
        let inv_b = 1.0 / sys.b;
        let team = sys.team.clone();
        let team = team_for(&team, n);
        // The step's forces and velocities, and the predictor.
        sys.refresh_neighbors();
        let (mut fx, mut fy) = (std::mem::take(&mut sys.fx), std::mem::take(&mut sys.fy));
        let mut pairs = std::mem::take(&mut sys.pairs);
        let totals = forces::pair_pass(&sys.config(), &mut pairs.cross, (&mut fx, &mut fy), team);
        let (ref_ux, ref_uy) = sys.neighbors.reference(n);
        let out = particle_chunks(&mut self.xp, &mut self.yp, &mut self.ux0, &mut self.uy0);
        let items: Vec<_> = sys
            .vx
            .chunks_mut(BLOCK)
            .zip(sys.vy.chunks_mut(BLOCK))
            .zip(out)
            .collect();
        let (x, y, ux, uy) = (&sys.x, &sys.y, &sys.ux, &sys.uy);
        let first = forces::cross_pass(
            &sys.neighbors,
            &pairs.cross,
            (&mut fx, &mut fy),
            items,
            team,
            |b, fxb, fyb, ((vx, vy), out)| {
                let v2 = forces::velocities_of(inv_b, (fxb, fyb), (vx, vy));
                let r = b * BLOCK..b * BLOCK + vx.len();
                let state = (&x[r.clone()], &y[r.clone()], &ux[r.clone()], &uy[r.clone()]);
                let u_ref = (&ref_ux[r.clone()], &ref_uy[r]);
                (v2, predict_block(dt, gdot, state, (vx, vy), out, u_ref))
            },
        );
        let v2 = first.iter().fold(0.0, |t, b| t + b.0);
        sys.neighbors
            .note_moved(first.iter().fold(0.0, |m, b| larger(m, b.1)));
        let evaluation = Evaluation {
            totals,
            dissipation: sys.b * v2,
            ..Default::default()
        };
        let moved = self.correct_and_move(sys, (fx, fy), pairs, gdot, dt, strain_next);
        (evaluation, moved)
    }

    /// The scratch of a step for `n` particles.
    fn size_for(&mut self, n: usize) {
        for v in [
            &mut self.xp,
            &mut self.yp,
            &mut self.ux0,
            &mut self.uy0,
            &mut self.vxm,
            &mut self.vym,
        ] {
            v.resize(n, 0.0);
        }
    }

    /// Swaps the predictor (in `xp`, `yp`, `ux0`, `uy0`) and the system's
    /// positions and displacements.
    fn swap_state(&mut self, sys: &mut System) {
        std::mem::swap(&mut sys.x, &mut self.xp);
        std::mem::swap(&mut sys.y, &mut self.yp);
        std::mem::swap(&mut sys.ux, &mut self.ux0);
        std::mem::swap(&mut sys.uy, &mut self.uy0);
    }

    /// The rest of Heun's step once the predictor is made: its forces (the
    /// predictor swapped in at the end-of-step strain), then, in the force
    /// loop's second pass, its velocities, the corrector (the mean of the two
    /// velocities; the affine flow at the mean of the step's first and last
    /// heights, see [`move_block`]) and the move of the
    /// step's state, block by block. `forces` and `pairs` are the system's,
    /// taken out for the passes and put back.
    fn correct_and_move(
        &mut self,
        sys: &mut System,
        (mut fx, mut fy): (Vec<f64>, Vec<f64>),
        mut pairs: forces::PairBuffers,
        gdot: f64,
        dt: f64,
        strain_next: f64,
    ) -> (f64, usize) {
        let n = sys.n();
        let inv_b = 1.0 / sys.b;
        let team = sys.team.clone();
        let team = team_for(&team, n);
        self.swap_state(sys);
        sys.cell.set_strain(strain_next);
        let cell = sys.cell;
        sys.refresh_neighbors();
        forces::pair_pass(&sys.config(), &mut pairs.cross, (&mut fx, &mut fy), team);
        // The step's state is in the predictor's buffers now.
        let u_ref = sys.neighbors.reference(n);
        let state = particle_chunks(&mut self.xp, &mut self.yp, &mut self.ux0, &mut self.uy0);
        let items: Vec<_> = state
            .into_iter()
            .zip(self.vxm.chunks_mut(BLOCK).zip(self.vym.chunks_mut(BLOCK)))
            .collect();
        let (v0x, v0y) = (&sys.vx, &sys.vy);
        let moves = forces::cross_pass(
            &sys.neighbors,
            &pairs.cross,
            (&mut fx, &mut fy),
            items,
            team,
            |b, fxb, fyb, (p, (vxm, vym))| {
                forces::velocities_of(inv_b, (fxb, fyb), (vxm, vym));
                let r = b * BLOCK..b * BLOCK + vxm.len();
                let len = r.len();
                let (v0x, v0y) = (&v0x[r.clone()], &v0y[r.clone()]);
                let vym = &mut vym[..len];
                for k in 0..len {
                    vxm[k] = 0.5 * (v0x[k] + vxm[k]);
                    vym[k] = 0.5 * (v0y[k] + vym[k]);
                }
                let u_ref = (&u_ref.0[r.clone()], &u_ref.1[r]);
                move_block(&cell, dt, gdot, p, (vxm, vym), u_ref)
            },
        );
        self.swap_state(sys);
        (sys.fx, sys.fy, sys.pairs) = (fx, fy, pairs);
        move_outcome(sys, &moves, dt, (&self.vxm, &self.vym))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contacts::ContactLaw;
    use crate::packing::{bidisperse_radii, random_system, relax, side_for};
    use crate::system::Model;

    /// Fingerprint of everything a step leaves.
    fn state(sys: &System, e: &Evaluation, moved: (f64, usize)) -> Vec<u64> {
        let mut v: Vec<u64> = [&sys.x, &sys.y, &sys.ux, &sys.uy, &sys.vx, &sys.vy]
            .iter()
            .flat_map(|a| a.iter().map(|x| x.to_bits()))
            .collect();
        let t = &e.totals;
        for x in [
            t.energy,
            t.virial_xx,
            t.virial_xy,
            t.virial_yy,
            e.dissipation,
            moved.0,
        ] {
            v.push(x.to_bits());
        }
        v.extend([t.contacts, moved.1 as u64, sys.cell.strain.to_bits()]);
        v
    }

    #[test]
    fn whole_steps_equal_evaluate_then_advance_bit_for_bit() {
        let radii = bidisperse_radii(700, 0.5, 0.7, 0.5);
        let model = Model {
            law: ContactLaw::Harmonic,
            k: 1.0,
            b: 1.0,
            skin: 0.3,
        };
        let mut start = random_system(radii.clone(), side_for(&radii, 0.9), 5, model);
        relax(&mut start, 1e-4, 100_000, false);
        let (gdot, dt) = (1e-2, 0.05);
        for integrator in [Integrator::Euler, Integrator::Heun] {
            for threads in [1, 2] {
                let mut split = start.clone();
                let mut whole = start.clone();
                split.set_threads(threads);
                whole.set_threads(threads);
                let (mut a, mut b) = (MeanDrag::new(integrator), MeanDrag::new(integrator));
                // Long enough for list rebuilds at both the predictor and
                // the corrector, and particles across the boundary.
                for step in 0..400u64 {
                    let next = (step + 1) as f64 * gdot * dt;
                    let e = a.evaluate(&mut split, gdot, step).unwrap();
                    let m = a.advance(&mut split, gdot, dt, next);
                    let (ew, mw) = b
                        .evaluate_and_advance(&mut whole, gdot, step, dt, next)
                        .unwrap();
                    assert!(
                        state(&split, &e, m) == state(&whole, &ew, mw),
                        "{integrator:?}, {threads} threads: step {step} differs"
                    );
                }
                assert!(split.neighbors.builds > 2, "no rebuild in the test");
            }
        }
    }
}
