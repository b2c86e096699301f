//! Pair drag: `F^D_i = -b sum_j (v_i - v_j)` over the particles j touching i,
//! with the image velocity `v_j +- gdot ly x^` for contacts across the
//! sheared boundary. Writing `v_i = gdot y_i x^ + w_i`, the relative
//! velocity of a contact is `w_i - w_j - gdot dy_ij x^` (`dy_ij` the
//! minimum-image separation), so the shear enters only through the contacts.
//!
//! Each step solves, for the non-affine velocities w (both components),
//!
//! `(m/dt + eps b) w_i + b sum_j (w_i - w_j) = F_i + b gdot sum_j dy_ij x^ + (m/dt) w_i_old`
//!
//! from the last step's velocities by one correction with the Cholesky
//! factor of the matrix, which follows the contacts as they open and close
//! (conjugate gradients preconditioned by it where rounding leaves more;
//! [`crate::contact_laplacian`]).
//! - Massless (`m = 0`): the contact-network Laplacian is singular (rattlers,
//!   loose clusters, the global translation). The regularisation `eps` is a
//!   weak mean drag `eps b (v_i - gdot y_i x^)` on every particle: rattlers
//!   and floating clusters then follow the affine flow instead of having an
//!   undefined velocity; it changes the rheology by O(eps).
//! - Finite mass: the velocity update is implicit in the drag (backward
//!   Euler), so it is stable at any dt for the drag part; the elastic force
//!   is explicit. The affine-acceleration term `-m gdot w_y x^` is kept.
//!   Positions then advance with the new velocity (semi-implicit Euler).
//!
//! Massless pair drag is a first-order system like mean drag, `dr/dt =
//! gdot y x^ + w(r)`, so it is integrated either by the fixed-step Euler
//! above or by [`crate::rkc`] under error control, one velocity solve per
//! stage ([`PairDrag::adaptive`]).

use crate::contact_laplacian::{Network, Solver};
use crate::drag::{DragLaw, euler_step};
use crate::evaluation::{Evaluation, Instability};
use crate::forces::Totals;
use crate::rkc::{Rkc, StepStats, Velocities};
use crate::system::System;
use durian_schema::choices::{Drag, Integrator};

pub struct PairDrag {
    pub mass: f64,
    pub dt: f64,
    pub regularization: f64,
    /// Largest allowed force-balance residual, relative to the largest
    /// force (elastic plus shear source) on any particle.
    pub tolerance: f64,
    pub max_iterations: u32,
    net: Network,
    solver: Solver,
    /// Largest |right-hand side| of the last solve: the tolerance's scale.
    scale: f64,
    old_x: Vec<f64>,
    old_y: Vec<f64>,
    /// Per particle: its contacts' `sum dy`.
    affine: Vec<f64>,
    /// The adaptive integrator (massless only), none for the fixed step.
    rkc: Option<Rkc>,
}

impl PairDrag {
    pub fn new(mass: f64, dt: f64, regularization: f64, tolerance: f64) -> Self {
        Self {
            mass,
            dt,
            regularization,
            tolerance,
            max_iterations: 20_000,
            net: Network::default(),
            solver: Solver::default(),
            scale: 0.0,
            old_x: Vec::new(),
            old_y: Vec::new(),
            affine: Vec::new(),
            rkc: None,
        }
    }

    /// Massless pair drag under the adaptive integrator `rkc` (its step
    /// tolerance and norm); `dt` is then the interval between samples and
    /// enters no equation.
    pub fn adaptive(regularization: f64, tolerance: f64, rkc: Rkc) -> Self {
        let mut law = Self::new(0.0, 1.0, regularization, tolerance);
        law.rkc = Some(rkc);
        law
    }

    /// The RKC integrator, if this is one (to set a fixed step).
    pub fn rkc_mut(&mut self) -> Option<&mut Rkc> {
        self.rkc.as_mut()
    }

    /// The diagonal shift `m/dt + eps b` of the velocity system.
    fn shift(&self, b: f64) -> f64 {
        if self.mass > 0.0 {
            self.mass / self.dt
        } else {
            self.regularization * b
        }
    }

    /// The contacts of the list's geometry, and the shear source of each
    /// particle into `affine`.
    fn contact_network(&mut self, sys: &System) {
        self.net
            .build(&sys.neighbors, &sys.pairs.separation, &mut self.affine);
    }

    /// The contact network of `sys` as it stands, for [`PairDrag::mobility`],
    /// [`PairDrag::hessian_times`] and [`PairDrag::contact_drag`]; the
    /// elastic totals of its forces, which this evaluates.
    pub fn take_network(&mut self, sys: &mut System) -> Totals {
        let totals = sys.forces_with(true);
        self.contact_network(sys);
        totals
    }

    /// The drag of non-affine velocities `w` on the network: the
    /// dissipation `b sum |e_ij|^2` and the drag virial `sum f^D_a r_b`
    /// (xx, xy, yy), with the relative velocities `e_ij = w_i - w_j -
    /// gdot dy_ij x^` (the image's affine velocity across the boundary is in
    /// `dy_ij`). For velocities from elsewhere too (an imported trajectory).
    pub fn contact_drag(
        &self,
        b: f64,
        gdot: f64,
        w: impl Fn(usize) -> [f64; 2],
    ) -> (f64, [f64; 3]) {
        let net = &self.net;
        let mut q = 0.0;
        let mut virial = [0.0; 3];
        for c in 0..net.i.len() {
            let (wi, wj) = (w(net.i[c] as usize), w(net.j[c] as usize));
            let ex = wi[0] - wj[0] - gdot * net.dy[c];
            let ey = wi[1] - wj[1];
            q += ex * ex + ey * ey;
            virial[0] += ex * net.dx[c];
            virial[1] += ex * net.dy[c];
            virial[2] += ey * net.dy[c];
        }
        (b * q, [-b * virial[0], -b * virial[1], -b * virial[2]])
    }

    /// The velocities `w = M^-1 f` that the drag of the taken network
    /// gives to the forces `f` (massless: `M = b (eps I + L)`), from rest.
    pub fn mobility(&mut self, sys: &System, f: &[[f64; 2]]) -> Vec<[f64; 2]> {
        let b = sys.b;
        let sc = &mut self.solver;
        sc.rhs.clear();
        sc.rhs.extend_from_slice(f);
        sc.w.clear();
        sc.w.resize(f.len(), [0.0; 2]);
        let scale = f
            .iter()
            .fold(0.0f64, |m, v| m.max(v[0].abs()).max(v[1].abs()));
        // A failed factorisation leaves w at rest: the caller's power
        // iteration then sees a zero mobility (no bound), never a wrong one.
        let _ = sc.solve(
            &self.net,
            &sys.neighbors,
            &mut || dissection_order(sys),
            (self.regularization * b, b),
            (1e-10 * scale, self.max_iterations),
        );
        sc.w.clone()
    }

    /// `H v`, the Hessian of the elastic energy on the taken network's
    /// contacts (the same contacts as the drag's, where finite differences
    /// of the forces would also see pairs that a probe pushes into contact).
    pub fn hessian_times(&self, sys: &System, v: &[[f64; 2]]) -> Vec<[f64; 2]> {
        let net = &self.net;
        let mut h = vec![[0.0; 2]; sys.n()];
        for c in 0..net.i.len() {
            let (i, j) = (net.i[c] as usize, net.j[c] as usize);
            let (rx, ry) = (net.dx[c], net.dy[c]);
            let d = rx.hypot(ry);
            let s = sys.radius[i] + sys.radius[j];
            let (_, g, _) = sys.law.pair(sys.k, d, s);
            let slope = sys.law.pair_slope(sys.k, d, s);
            let (ddx, ddy) = (v[j][0] - v[i][0], v[j][1] - v[i][1]);
            let along = slope * (rx * ddx + ry * ddy) / d;
            let term = [g * ddx + along * rx, g * ddy + along * ry];
            // On j the difference and the separation both flip: -term.
            h[i] = [h[i][0] - term[0], h[i][1] - term[1]];
            h[j] = [h[j][0] + term[0], h[j][1] + term[1]];
        }
        h
    }

    /// `(v . b L v) / (v . v)`: the drag coefficient of the pattern v.
    pub fn drag_of(&self, b: f64, v: &[[f64; 2]]) -> f64 {
        let mut q = vec![[0.0; 2]; v.len()];
        self.net.apply2(0.0, b, v, &mut q);
        let dot = |a: &[[f64; 2]], c: &[[f64; 2]]| -> f64 {
            a.iter()
                .zip(c)
                .map(|(a, c)| a[0] * c[0] + a[1] * c[1])
                .sum()
        };
        dot(v, &q) / dot(v, v)
    }

    /// The force scale of the last solve (its tolerance is `tolerance * scale`).
    pub fn force_scale(&self) -> f64 {
        self.scale
    }

    /// Largest error of the force balance (drag, elastic force, inertia and
    /// regularisation) of the velocities now in `sys`, for the step just
    /// evaluated. `w_old` are the velocities before it (finite mass).
    pub fn force_balance_residual(&self, sys: &System, gdot: f64) -> f64 {
        let shift = self.shift(sys.b);
        let inertia = if self.mass > 0.0 {
            self.mass / self.dt
        } else {
            0.0
        };
        let net = &self.net;
        // sum_j (v_i - v_j - gdot dy_ij x^) for each i, from each contact once.
        let mut rel = vec![[0.0; 2]; sys.n()];
        for c in 0..net.i.len() {
            let (i, j) = (net.i[c] as usize, net.j[c] as usize);
            let ex = sys.vx[i] - sys.vx[j] - gdot * net.dy[c];
            let ey = sys.vy[i] - sys.vy[j];
            rel[i] = [rel[i][0] + ex, rel[i][1] + ey];
            rel[j] = [rel[j][0] - ex, rel[j][1] - ey];
        }
        let mut worst: f64 = 0.0;
        for (i, [dx, dy]) in rel.into_iter().enumerate() {
            let ex = sys.fx[i] - sys.b * dx - shift * sys.vx[i] + inertia * self.old_x[i]
                - self.mass * gdot * self.old_y[i];
            let ey = sys.fy[i] - sys.b * dy - shift * sys.vy[i] + inertia * self.old_y[i];
            worst = worst.max(ex.abs()).max(ey.abs());
        }
        worst
    }
}

impl PairDrag {
    /// Forces, the contact network and the velocity solve at the current
    /// state (the fixed step's evaluation, and each RKC stage's).
    fn solve_at(
        &mut self,
        sys: &mut System,
        gdot: f64,
        step: u64,
    ) -> Result<Evaluation, Instability> {
        let totals = sys.forces_with(true);
        self.contact_network(sys);
        let b = sys.b;
        let shift = self.shift(b);
        let inertia = if self.mass > 0.0 {
            self.mass / self.dt
        } else {
            0.0
        };
        let n = sys.n();
        // The old velocities: the warm start, and the inertia of finite mass.
        self.old_x.clone_from(&sys.vx);
        self.old_y.clone_from(&sys.vy);
        let sc = &mut self.solver;
        sc.rhs.resize(n, [0.0; 2]);
        sc.w.resize(n, [0.0; 2]);
        let mut scale: f64 = 0.0;
        for i in 0..n {
            sc.rhs[i] = [
                sys.fx[i] + b * gdot * self.affine[i] + inertia * self.old_x[i]
                    - self.mass * gdot * self.old_y[i],
                sys.fy[i] + inertia * self.old_y[i],
            ];
            scale = scale.max(sc.rhs[i][0].abs()).max(sc.rhs[i][1].abs());
            sc.w[i] = [self.old_x[i], self.old_y[i]];
        }
        self.scale = scale;
        let tol = self.tolerance * scale;
        let solve = self
            .solver
            .solve(
                &self.net,
                &sys.neighbors,
                &mut || dissection_order(sys),
                (shift, b),
                (tol, self.max_iterations),
            )
            .map_err(|_| Instability::Solver {
                step,
                residual: f64::NAN,
                iterations: 0,
            })?;
        let w = &self.solver.w;
        let (dissipation, drag_virial) = self.contact_drag(b, gdot, |i| w[i]);
        let residual = solve.residual;
        let iterations = solve.iterations;
        for i in 0..n {
            [sys.vx[i], sys.vy[i]] = w[i];
        }
        if residual.is_nan() || residual > 10.0 * tol {
            return Err(Instability::Solver {
                step,
                residual,
                iterations,
            });
        }
        Ok(Evaluation {
            totals,
            dissipation,
            drag_virial,
            residual,
            iterations,
            factorized: solve.factorized,
            updates: solve.updates,
            solves: 1,
        })
    }
}

impl Velocities for PairDrag {
    fn velocities(&mut self, sys: &mut System, gdot: f64) -> Result<Evaluation, Instability> {
        // (No step number: a failed stage refuses its step, see `Rkc`, and a
        // failed sample evaluation gets the sample's in `evaluate`.)
        self.solve_at(sys, gdot, 0)
    }

    /// `lambda_max(M^-1 H)` on the network of the state, with `H v` from
    /// the contacts ([`PairDrag::hessian_times`]) and `M^-1` by the solve
    /// ([`PairDrag::mobility`]): the shear source's own dependence on the
    /// positions is of order gdot and left out (RKC's safety factor and its
    /// refusal of a step whose error is far above the tolerance cover it).
    fn stiffest_rate(
        &mut self,
        sys: &mut System,
        start: Vec<[f64; 2]>,
        iterations: usize,
        stats: &mut StepStats,
    ) -> (f64, Vec<[f64; 2]>) {
        // The network of this state (a refused step leaves the last trial's),
        // and the state's forces back afterwards.
        let (fx, fy) = (sys.fx.clone(), sys.fy.clone());
        self.take_network(sys);
        stats.force_evaluations += 1;
        let out = crate::power_iteration::power_iteration(start, iterations, |v| {
            let hv = self.hessian_times(sys, v);
            stats.velocity_solves += 1;
            self.mobility(sys, &hv)
        });
        (sys.fx, sys.fy) = (fx, fy);
        out
    }
}

impl DragLaw for PairDrag {
    fn drag(&self) -> Drag {
        Drag::Pair
    }

    fn integrator(&self) -> Integrator {
        if self.rkc.is_some() {
            Integrator::Rkc
        } else if self.mass > 0.0 {
            Integrator::SemiImplicit
        } else {
            Integrator::Euler
        }
    }

    fn evaluate(
        &mut self,
        sys: &mut System,
        gdot: f64,
        step: u64,
    ) -> Result<Evaluation, Instability> {
        match self.rkc.take() {
            Some(mut rkc) => {
                let e = rkc.evaluate(sys, self, gdot);
                self.rkc = Some(rkc);
                // (`Velocities` has no step number: the sample's is this one.)
                e.map_err(|e| match e {
                    Instability::Solver {
                        residual,
                        iterations,
                        ..
                    } => Instability::Solver {
                        step,
                        residual,
                        iterations,
                    },
                    other => other,
                })
            }
            None => self.solve_at(sys, gdot, step),
        }
    }

    fn advance(&mut self, sys: &mut System, gdot: f64, dt: f64, strain_next: f64) -> (f64, usize) {
        match self.rkc.take() {
            Some(mut rkc) => {
                let moved = rkc.advance(sys, self, gdot, dt, strain_next);
                self.rkc = Some(rkc);
                moved
            }
            None => euler_step(sys, gdot, dt, strain_next),
        }
    }

    fn step_stats(&self) -> Option<&StepStats> {
        self.rkc.as_ref().map(|r| &r.stats)
    }

    fn step_stats_mut(&mut self) -> Option<&mut StepStats> {
        self.rkc.as_mut().map(|r| &mut r.stats)
    }

    fn forget_caches(&mut self, sys: &mut System) {
        self.solver.forget();
        if let Some(rkc) = self.rkc.as_mut() {
            rkc.forget();
        }
        sys.neighbors.invalidate();
    }
}

/// The nested-dissection order of `sys`'s particles on its Verlet list
/// ([`crate::dissection`]).
fn dissection_order(sys: &System) -> Vec<u32> {
    let nl = &sys.neighbors;
    let n = sys.n();
    // Both directions of every entry, through the list's transposed index
    // (built by the force pass that records the contact geometry).
    let mut off = Vec::with_capacity(n + 1);
    let mut adj = Vec::with_capacity(2 * nl.list.len());
    off.push(0u32);
    for i in 0..n {
        adj.extend(nl.lower_of(i).iter().map(|&e| nl.owner[e as usize]));
        adj.extend_from_slice(&nl.list[nl.range(i)]);
        off.push(adj.len() as u32);
    }
    let coords: Vec<[f64; 2]> = (0..n)
        .map(|i| {
            let (a, b) = sys.cell.fractional(sys.x[i], sys.y[i]);
            [a, b]
        })
        .collect();
    let graph = crate::dissection::Graph {
        off: &off,
        adj: &adj,
    };
    crate::dissection::nested_dissection(&graph, &coords)
}
