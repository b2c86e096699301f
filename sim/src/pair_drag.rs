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
//! by preconditioned conjugate gradients, warm-started from the last step.
//! - Massless (`m = 0`): the contact-network Laplacian is singular (rattlers,
//!   loose clusters, the global translation). The regularisation `eps` is a
//!   weak mean drag `eps b (v_i - gdot y_i x^)` on every particle: rattlers
//!   and floating clusters then follow the affine flow instead of having an
//!   undefined velocity; it changes the rheology by O(eps).
//! - Finite mass: the velocity update is implicit in the drag (backward
//!   Euler), so it is stable at any dt for the drag part; the elastic force
//!   is explicit. The affine-acceleration term `-m gdot w_y x^` is kept.
//!   Positions then advance with the new velocity (semi-implicit Euler).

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
    scratch: Scratch,
    /// Largest |right-hand side| of the last solve: the tolerance's scale.
    scale: f64,
    old_x: Vec<f64>,
    old_y: Vec<f64>,
}

/// The contact network of one step, CSR: the contacts of i are
/// `j[off[i]..off[i + 1]]` with minimum-image separations `dx`, `dy`.
#[derive(Default)]
struct Network {
    off: Vec<u32>,
    j: Vec<u32>,
    dx: Vec<f64>,
    dy: Vec<f64>,
}

impl Network {
    fn range(&self, i: usize) -> std::ops::Range<usize> {
        self.off[i] as usize..self.off[i + 1] as usize
    }
}

#[derive(Default)]
struct Scratch {
    w: Vec<[f64; 2]>,
    rhs: Vec<[f64; 2]>,
    r: Vec<[f64; 2]>,
    z: Vec<[f64; 2]>,
    p: Vec<[f64; 2]>,
    q: Vec<[f64; 2]>,
    diag: Vec<f64>,
}

impl Network {
    /// `q = (shift I + b L) p`, both components in one sweep of the network.
    fn apply2(&self, shift: f64, b: f64, p: &[[f64; 2]], q: &mut [[f64; 2]]) {
        for (i, qi) in q.iter_mut().enumerate() {
            let r = self.range(i);
            let degree = r.len() as f64;
            let (mut sx, mut sy) = (0.0, 0.0);
            for &j in &self.j[r] {
                let [x, y] = p[j as usize];
                sx += x;
                sy += y;
            }
            let [px, py] = p[i];
            *qi = [
                shift * px + b * (degree * px - sx),
                shift * py + b * (degree * py - sy),
            ];
        }
    }
}

/// Jacobi-preconditioned conjugate gradients for `(shift I + b L) w = rhs`,
/// both components at once (they share the matrix, not the iteration), from
/// the warm start in `s.w`, until each component's largest residual is at
/// most `tol`. Returns the true final residual and the iterations.
fn solve(
    net: &Network,
    s: &mut Scratch,
    (shift, b): (f64, f64),
    (tol, max_iterations): (f64, u32),
) -> (f64, u32) {
    let n = s.w.len();
    for v in [&mut s.r, &mut s.z, &mut s.p, &mut s.q] {
        v.resize(n, [0.0; 2]);
    }
    s.diag.resize(n, 0.0);
    for i in 0..n {
        s.diag[i] = shift + b * net.range(i).len() as f64;
    }
    net.apply2(shift, b, &s.w, &mut s.q);
    let mut rmax = [0.0f64; 2];
    for i in 0..n {
        for c in 0..2 {
            s.r[i][c] = s.rhs[i][c] - s.q[i][c];
            rmax[c] = rmax[c].max(s.r[i][c].abs());
            s.z[i][c] = s.r[i][c] / s.diag[i];
            s.p[i][c] = s.z[i][c];
        }
    }
    let dot = |a: &[[f64; 2]], b: &[[f64; 2]], c: usize| ordered_sum(n, |i| a[i][c] * b[i][c]);
    let mut rz = [dot(&s.r, &s.z, 0), dot(&s.r, &s.z, 1)];
    let mut active = [rmax[0] > tol, rmax[1] > tol];
    let mut it = 0;
    while (active[0] || active[1]) && it < max_iterations {
        net.apply2(shift, b, &s.p, &mut s.q);
        let mut alpha = [0.0; 2];
        for c in 0..2 {
            let pq = dot(&s.p, &s.q, c);
            if active[c] && pq > 0.0 {
                alpha[c] = rz[c] / pq;
            } else {
                active[c] = false;
            }
        }
        rmax = [0.0; 2];
        for i in 0..n {
            for c in 0..2 {
                s.w[i][c] += alpha[c] * s.p[i][c];
                s.r[i][c] -= alpha[c] * s.q[i][c];
                rmax[c] = rmax[c].max(s.r[i][c].abs());
                s.z[i][c] = s.r[i][c] / s.diag[i];
            }
        }
        let mut beta = [0.0; 2];
        for c in 0..2 {
            if active[c] {
                let rz_new = dot(&s.r, &s.z, c);
                beta[c] = rz_new / rz[c];
                rz[c] = rz_new;
                active[c] = rmax[c] > tol;
            }
        }
        for i in 0..n {
            for c in 0..2 {
                s.p[i][c] = s.z[i][c] + beta[c] * s.p[i][c];
            }
        }
        it += 1;
    }
    // The true residual, not the recursively updated one.
    net.apply2(shift, b, &s.w, &mut s.q);
    let true_max = (0..n)
        .flat_map(|i| {
            [
                (s.rhs[i][0] - s.q[i][0]).abs(),
                (s.rhs[i][1] - s.q[i][1]).abs(),
            ]
        })
        .fold(0.0, f64::max);
    (true_max, it)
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
            scratch: Scratch::default(),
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
        let sc = &mut self.scratch;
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
        let (residual, iterations) = solve(
            &self.net,
            &mut self.scratch,
            (shift, b),
            (tol, self.max_iterations),
        );
        for i in 0..n {
            [sys.vx[i], sys.vy[i]] = self.scratch.w[i];
        }
        if residual.is_nan() || residual > 10.0 * tol {
            return Err(Instability::Solver {
                step,
                residual,
                iterations,
            });
        }
        // Over contacts, each once: Q = b sum |w_i - w_j - gdot dy x^|^2 and
        // the drag virial sum f^D_a r_b with f^D = -b (relative velocity).
        let (vx, vy) = (&sys.vx, &sys.vy);
        let net = &self.net;
        let per_pair = |i: usize, what: usize| {
            let mut s = 0.0;
            for c in net.range(i) {
                let j = net.j[c] as usize;
                if j > i {
                    let ex = vx[i] - vx[j] - gdot * net.dy[c];
                    let ey = vy[i] - vy[j];
                    s += match what {
                        0 => ex * ex + ey * ey,
                        1 => -b * ex * net.dx[c],
                        2 => -b * ex * net.dy[c],
                        _ => -b * ey * net.dy[c],
                    };
                }
            }
            s
        };
        let dissipation = b * ordered_sum(n, |i| per_pair(i, 0));
        let drag_virial = [
            ordered_sum(n, |i| per_pair(i, 1)),
            ordered_sum(n, |i| per_pair(i, 2)),
            ordered_sum(n, |i| per_pair(i, 3)),
        ];
        Ok(Evaluation {
            totals,
            dissipation,
            drag_virial,
            residual,
            iterations,
        })
    }

    fn advance(&mut self, sys: &mut System, gdot: f64, dt: f64, strain_next: f64) -> (f64, usize) {
        euler_step(sys, gdot, dt, strain_next)
    }
}
