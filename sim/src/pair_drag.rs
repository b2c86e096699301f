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
//! by conjugate gradients preconditioned with a Cholesky factor of the
//! matrix that follows the contacts as they open and close (so that one
//! iteration solves it), warm-started from the last step's velocities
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
    /// Per particle: its contacts' `sum dy`, and the sums of the sweep after
    /// the solve (|e|^2, three virial terms, the residual).
    affine: Vec<f64>,
    sums: Vec<[f64; 5]>,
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
            sums: Vec::new(),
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

    /// Both directions of every contact, from the half list's geometry,
    /// and the sum of each particle's contact separations `dy` (its shear
    /// source) into `affine`.
    fn contact_network(&mut self, sys: &System) {
        let nl = &sys.neighbors;
        let sep = &sys.pairs.separation;
        let net = &mut self.net;
        let n = sys.n();
        net.touching.clear();
        net.touching.extend(sep.iter().map(|s| !s[0].is_nan()));
        // Every entry is written and kept only where it touches (no branch
        // on the NaN: a list entry is apart about one time in seven).
        let most = 2 * sep.len();
        net.j.resize(most, 0);
        net.dx.resize(most, 0.0);
        net.dy.resize(most, 0.0);
        net.off.clear();
        net.off.push(0);
        self.affine.resize(n, 0.0);
        let (js, dxs, dys) = (&mut net.j[..], &mut net.dx[..], &mut net.dy[..]);
        let (off, affine) = (&mut net.off, &mut self.affine[..]);
        let mut k = 0;
        let mut keep = |k: &mut usize, aff: &mut f64, j: u32, [dx, dy]: [f64; 2]| {
            js[*k] = j;
            dxs[*k] = dx;
            dys[*k] = dy;
            let touching = !dx.is_nan();
            *aff += if touching { dy } else { 0.0 };
            *k += usize::from(touching);
        };
        for (i, aff) in affine.iter_mut().enumerate() {
            // Partners j < i (seen from j, so the separation flips sign), then j > i.
            *aff = 0.0;
            for &e in nl.lower_of(i) {
                let [dx, dy] = sep[e as usize];
                keep(&mut k, aff, nl.owner[e as usize], [-dx, -dy]);
            }
            for e in nl.range(i) {
                keep(&mut k, aff, nl.list[e], sep[e]);
            }
            off.push(k as u32);
        }
        net.j.truncate(k);
        net.dx.truncate(k);
        net.dy.truncate(k);
    }

    /// The contact network of `sys` as it stands, for [`PairDrag::mobility`]
    /// and [`PairDrag::hessian_times`].
    pub fn take_network(&mut self, sys: &mut System) {
        sys.forces_with(true);
        self.contact_network(sys);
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
        (0..sys.n())
            .map(|i| {
                let mut h = [0.0; 2];
                for c in net.range(i) {
                    let j = net.j[c] as usize;
                    let (rx, ry) = (net.dx[c], net.dy[c]);
                    let d = rx.hypot(ry);
                    let s = sys.radius[i] + sys.radius[j];
                    let (_, g, _) = sys.law.pair(sys.k, d, s);
                    let slope = sys.law.pair_slope(sys.k, d, s);
                    let (ddx, ddy) = (v[j][0] - v[i][0], v[j][1] - v[i][1]);
                    let along = slope * (rx * ddx + ry * ddy) / d;
                    h[0] -= g * ddx + along * rx;
                    h[1] -= g * ddy + along * ry;
                }
                h
            })
            .collect()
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
        // One sweep over both directions of every contact: the true
        // residual of the force balance, `rhs - shift w - b sum_j (w_i - w_j)`
        // (written with the relative velocities e_ij = w_i - w_j - gdot dy x^),
        // and Q = b sum |e|^2 and the drag virial sum f^D_a r_b (f^D = -b e),
        // each contact counted from both ends (so halved), summed per
        // particle and then in a fixed order.
        let (w, net, rhs, affine) = (&self.solver.w, &self.net, &self.solver.rhs, &self.affine);
        self.sums.resize(n, [0.0; 5]);
        for (i, out) in self.sums.iter_mut().enumerate() {
            let [wx, wy] = w[i];
            let mut s = [0.0; 4];
            let (mut sex, mut sey) = (0.0, 0.0);
            for c in net.range(i) {
                let [wjx, wjy] = w[net.j[c] as usize];
                let ex = wx - wjx - gdot * net.dy[c];
                let ey = wy - wjy;
                sex += ex;
                sey += ey;
                s[0] += ex * ex + ey * ey;
                s[1] += ex * net.dx[c];
                s[2] += ex * net.dy[c];
                s[3] += ey * net.dy[c];
            }
            let rx = rhs[i][0] - shift * wx - b * (sex + gdot * affine[i]);
            let ry = rhs[i][1] - shift * wy - b * sey;
            *out = [s[0], s[1], s[2], s[3], rx.abs().max(ry.abs())];
        }
        let residual = self.sums.iter().fold(0.0, |m: f64, s| m.max(s[4]));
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
        let sums = &self.sums;
        let sum = |k: usize| 0.5 * ordered_sum(n, |i| sums[i][k]);
        let dissipation = b * sum(0);
        let drag_virial = [-b * sum(1), -b * sum(2), -b * sum(3)];
        Ok(Evaluation {
            totals,
            dissipation,
            drag_virial,
            residual,
            iterations,
            factorized: solve.factorized,
            updates: solve.updates,
        })
    }

    fn advance(&mut self, sys: &mut System, gdot: f64, dt: f64, strain_next: f64) -> (f64, usize) {
        euler_step(sys, gdot, dt, strain_next)
    }

    fn forget_caches(&mut self, sys: &mut System) {
        self.solver.forget();
        sys.neighbors.invalidate();
    }
}

/// The nested-dissection order of `sys`'s particles on its Verlet list
/// ([`crate::dissection`]).
fn dissection_order(sys: &System) -> Option<Vec<u32>> {
    let nl = &sys.neighbors;
    let n = sys.n();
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
    Some(crate::dissection::nested_dissection(&graph, &coords))
}
