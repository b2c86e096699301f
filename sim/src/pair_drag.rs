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
//! by conjugate gradients preconditioned with the Cholesky factor of an
//! earlier step's matrix, warm-started from the last step's velocities
//! ([`crate::contact_laplacian`]).
//! - Massless (`m = 0`): the contact-network Laplacian is singular (rattlers,
//!   loose clusters, the global translation). The regularisation `eps` is a
//!   weak mean drag `eps b (v_i - gdot y_i x^)` on every particle: rattlers
//!   and floating clusters then follow the affine flow instead of having an
//!   undefined velocity; it changes the rheology by O(eps).
//! - Finite mass: the velocity update is implicit in the drag (backward
//!   Euler), so it is stable at any dt for the drag part; the elastic force
//!   is explicit. The affine-acceleration term `-m gdot w_y x^` is kept.
//!   Positions then advance with the new velocity (semi-implicit Euler).

use crate::contact_laplacian::{Network, Solver};
use crate::drag::{DragLaw, Evaluation, Instability, euler_step};
use crate::system::{System, ordered_sum};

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
        }
    }

    /// The diagonal shift `m/dt + eps b` of the velocity system.
    fn shift(&self, b: f64) -> f64 {
        if self.mass > 0.0 {
            self.mass / self.dt
        } else {
            self.regularization * b
        }
    }

    /// Both directions of every contact, from the half list's geometry.
    fn contact_network(&mut self, sys: &System) {
        let nl = &sys.neighbors;
        let sep = &sys.pairs.separation;
        let net = &mut self.net;
        net.off.clear();
        net.j.clear();
        net.dx.clear();
        net.dy.clear();
        net.off.push(0);
        for i in 0..sys.n() {
            // Partners j < i (seen from j, so the separation flips sign), then j > i.
            for &e in nl.lower_of(i) {
                let [dx, dy] = sep[e as usize];
                if !dx.is_nan() {
                    net.j.push(nl.owner[e as usize]);
                    net.dx.push(-dx);
                    net.dy.push(-dy);
                }
            }
            for e in nl.range(i) {
                let [dx, dy] = sep[e];
                if !dx.is_nan() {
                    net.j.push(nl.list[e]);
                    net.dx.push(dx);
                    net.dy.push(dy);
                }
            }
            net.off.push(net.j.len() as u32);
        }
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
        let mut worst: f64 = 0.0;
        for i in 0..sys.n() {
            let (mut dx, mut dy) = (0.0, 0.0);
            for c in net.range(i) {
                let j = net.j[c] as usize;
                dx += sys.vx[i] - sys.vx[j] - gdot * net.dy[c];
                dy += sys.vy[i] - sys.vy[j];
            }
            let ex = sys.fx[i] - sys.b * dx - shift * sys.vx[i] + inertia * self.old_x[i]
                - self.mass * gdot * self.old_y[i];
            let ey = sys.fy[i] - sys.b * dy - shift * sys.vy[i] + inertia * self.old_y[i];
            worst = worst.max(ex.abs()).max(ey.abs());
        }
        worst
    }
}

impl DragLaw for PairDrag {
    fn name(&self) -> &'static str {
        "pair"
    }

    fn integrator(&self) -> &'static str {
        if self.mass > 0.0 {
            "semi-implicit"
        } else {
            "euler"
        }
    }

    fn evaluate(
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
            let affine: f64 = self.net.dy[self.net.range(i)].iter().sum();
            sc.rhs[i] = [
                sys.fx[i] + b * gdot * affine + inertia * self.old_x[i]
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
            .solve(&self.net, (shift, b), (tol, self.max_iterations))
            .map_err(|_| Instability::Solver {
                step,
                residual: f64::NAN,
                iterations: 0,
            })?;
        let (residual, iterations) = (solve.residual, solve.iterations);
        for i in 0..n {
            [sys.vx[i], sys.vy[i]] = self.solver.w[i];
        }
        if residual.is_nan() || residual > 10.0 * tol {
            return Err(Instability::Solver {
                step,
                residual,
                iterations,
            });
        }
        // Over contacts, each once: Q = b sum |w_i - w_j - gdot dy x^|^2 and
        // the drag virial sum f^D_a r_b with f^D = -b (relative velocity),
        // per particle in one sweep, then each summed in a fixed order.
        let (vx, vy) = (&sys.vx, &sys.vy);
        let net = &self.net;
        let per_particle: Vec<[f64; 4]> = (0..n)
            .map(|i| {
                let mut s = [0.0; 4];
                for c in net.range(i) {
                    let j = net.j[c] as usize;
                    if j > i {
                        let ex = vx[i] - vx[j] - gdot * net.dy[c];
                        let ey = vy[i] - vy[j];
                        s[0] += ex * ex + ey * ey;
                        s[1] += -b * ex * net.dx[c];
                        s[2] += -b * ex * net.dy[c];
                        s[3] += -b * ey * net.dy[c];
                    }
                }
                s
            })
            .collect();
        let sum = |k: usize| ordered_sum(n, |i| per_particle[i][k]);
        let dissipation = b * sum(0);
        let drag_virial = [sum(1), sum(2), sum(3)];
        Ok(Evaluation {
            totals,
            dissipation,
            drag_virial,
            residual,
            iterations,
            factorized: solve.factorized,
        })
    }

    fn advance(&mut self, sys: &mut System, gdot: f64, dt: f64, strain_next: f64) -> (f64, usize) {
        euler_step(sys, gdot, dt, strain_next)
    }

    fn forget_caches(&mut self) {
        self.solver.forget();
    }
}
