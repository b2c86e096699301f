//! The velocity system of pair drag, `(shift I + b L) w = rhs`: L is the
//! graph Laplacian of the contact network, one scalar N x N matrix shared by
//! the x and y components, and `shift` the regularising mean drag (massless)
//! or `m / dt` (finite mass).
//!
//! The matrix depends on which pairs touch, not on where the particles are,
//! and every pair that can touch is in the Verlet list. The solve keeps a
//! Cholesky factor (faer, simplicial) on the pattern of the whole list, with
//! zero weight on the pairs apart: when a contact opens or closes, the factor
//! follows by a rank-one update or downdate (`b (e_i - e_j)(e_i - e_j)^T`)
//! along the elimination-tree path of the pair, which the list's pattern
//! already holds, at the cost of one path instead of a factorisation. The
//! factor so stays the exact factor of the current matrix (to rounding), and
//! one correction `w += M^-1 r` from the warm start solves the system;
//! conjugate gradients preconditioned by the factor take over where rounding
//! leaves more. A new factor is made when the list is rebuilt, when an update
//! fails, and after a solve of more than [`REFACTOR_AFTER`] iterations, each
//! in a fill-reducing order of its own (the caller's nested dissection,
//! [`crate::dissection`], or AMD): an order kept from an earlier list gave
//! 2-4 times the fill once the particles had moved (pair drag at N = 19840
//! 3.5x slower, `cargo bench -p durian-sim --bench sim -- PD long`). With
//! mass too (a larger shift, a diagonally dominant matrix) the factor beat
//! the diagonal (Jacobi, about 20 iterations): 2.0x at N = 1240, 1.8x at
//! 4960, 1.5x at 19840 at m = 0.05, dt = 0.05 (`-- PD-mass`).
//!
//! A factor depends on the list it was made for and on the contact changes
//! since. The drag law forgets the factor at every checkpoint and has the
//! list rebuilt there ([`Solver::forget`]): a run resumed from a checkpoint
//! then builds and factorises at the same step as the run that wrote it, and
//! goes on bit for bit.

use crate::blocks::ordered_sum;
use crate::neighbors::Neighbors;

mod factor;

use factor::Factor;
pub use factor::FactorError;

/// Iterations after which the next step factorises its own matrix. A
/// factor that follows the contacts solves in one; more means that
/// rounding has built up in its updates (not seen in the benchmarks: one
/// iteration per step at N = 1240 to 19840).
pub const REFACTOR_AFTER: u32 = 4;

/// The contact network of one step: each contact once, as the touching
/// entries of the Verlet list in its order (i < j, by rising i, then
/// rising j), with the minimum-image separation `(dx, dy) = r_j - r_i`;
/// each particle's number of contacts; and for every entry of the list
/// whether its pair touches.
#[derive(Default)]
pub struct Network {
    pub i: Vec<u32>,
    pub j: Vec<u32>,
    pub dx: Vec<f64>,
    pub dy: Vec<f64>,
    pub degree: Vec<f64>,
    pub touching: Vec<bool>,
}

impl Network {
    /// The network of the list `nl` whose entries have the separations
    /// `sep` (NaN where apart), with each particle's `sum_j dy_ij` (its
    /// shear source) into `affine`.
    pub fn build(&mut self, nl: &Neighbors, sep: &[[f64; 2]], affine: &mut Vec<f64>) {
        let n = nl.offsets.len().saturating_sub(1);
        let entries = sep.len();
        self.touching.clear();
        self.touching.extend(sep.iter().map(|s| !s[0].is_nan()));
        self.i.resize(entries, 0);
        self.j.resize(entries, 0);
        self.dx.resize(entries, 0.0);
        self.dy.resize(entries, 0.0);
        // Every entry is written and kept only where it touches (no branch
        // on the NaN: an entry of the list is apart about one time in seven).
        let mut k = 0;
        let (is, js, dxs, dys) = (
            &mut self.i[..],
            &mut self.j[..],
            &mut self.dx[..],
            &mut self.dy[..],
        );
        for (e, &[dx, dy]) in sep.iter().enumerate() {
            is[k] = nl.owner[e];
            js[k] = nl.list[e];
            dxs[k] = dx;
            dys[k] = dy;
            k += usize::from(!dx.is_nan());
        }
        self.i.truncate(k);
        self.j.truncate(k);
        self.dx.truncate(k);
        self.dy.truncate(k);
        self.degree.clear();
        self.degree.resize(n, 0.0);
        affine.clear();
        affine.resize(n, 0.0);
        for c in 0..k {
            let (i, j) = (self.i[c] as usize, self.j[c] as usize);
            self.degree[i] += 1.0;
            self.degree[j] += 1.0;
            affine[i] += self.dy[c];
            affine[j] -= self.dy[c];
        }
    }

    /// `q = (shift I + b L) p`, both components in one sweep of the contacts.
    pub fn apply2(&self, shift: f64, b: f64, p: &[[f64; 2]], q: &mut [[f64; 2]]) {
        for ((qi, pi), d) in q.iter_mut().zip(p).zip(&self.degree) {
            let a = shift + b * d;
            *qi = [a * pi[0], a * pi[1]];
        }
        for (&i, &j) in self.i.iter().zip(&self.j) {
            let (i, j) = (i as usize, j as usize);
            let (pi, pj) = (p[i], p[j]);
            q[i] = [q[i][0] - b * pj[0], q[i][1] - b * pj[1]];
            q[j] = [q[j][0] - b * pi[0], q[j][1] - b * pi[1]];
        }
    }
}

/// The solve's work arrays (kept between steps) and the factor in use.
#[derive(Default)]
pub struct Solver {
    pub w: Vec<[f64; 2]>,
    pub rhs: Vec<[f64; 2]>,
    r: Vec<[f64; 2]>,
    z: Vec<[f64; 2]>,
    p: Vec<[f64; 2]>,
    q: Vec<[f64; 2]>,
    factor: Option<Factor>,
}

/// What one solve did.
#[derive(Clone, Copy, Debug)]
pub struct Solve {
    /// The largest component of the true residual `rhs - M w`.
    pub residual: f64,
    /// Corrections by the factor and CG iterations after them.
    pub iterations: u32,
    /// Whether this solve factorised its matrix.
    pub factorized: bool,
    /// Contacts opened or closed in the factor (rank-one updates).
    pub updates: u32,
}

impl Solver {
    /// Drops the factor: the next solve factorises its own matrix (the
    /// caller has the list rebuilt too, see the module).
    pub fn forget(&mut self) {
        self.factor = None;
    }

    /// Solves `(shift I + b L) w = rhs` on `net` from the warm start in `w`,
    /// both components at once (they share the matrix and the
    /// preconditioner, not the iteration), until each component's largest
    /// residual is at most `tol`.
    pub fn solve(
        &mut self,
        net: &Network,
        nl: &Neighbors,
        ordering: &mut dyn FnMut() -> Vec<u32>,
        (shift, b): (f64, f64),
        (tol, max_iterations): (f64, u32),
    ) -> Result<Solve, FactorError> {
        let n = self.w.len();
        for v in [&mut self.r, &mut self.z, &mut self.p, &mut self.q] {
            v.resize(n, [0.0; 2]);
        }
        let mut updates = 0;
        if let Some(f) = self.factor.as_mut() {
            match f.follow(net, nl, b) {
                Some(u) if f.shift == shift => updates = u,
                _ => self.factor = None,
            }
        }
        let factorized = self.factor.is_none();
        let factor = match self.factor.as_mut() {
            Some(f) => f,
            None => {
                let fwd = ordering();
                let mut inv = vec![0u32; fwd.len()];
                for (k, &i) in fwd.iter().enumerate() {
                    inv[i as usize] = k as u32;
                }
                self.factor
                    .insert(Factor::new(net, nl, shift, b, Some(&(fwd, inv)))?)
            }
        };
        let mut precondition = |r: &[[f64; 2]], z: &mut [[f64; 2]]| {
            z.copy_from_slice(r);
            factor.solve2(z);
        };
        // r = rhs - M w, and each component's largest |r|.
        let residual =
            |w: &[[f64; 2]], q: &mut [[f64; 2]], r: &mut [[f64; 2]], rhs: &[[f64; 2]]| {
                net.apply2(shift, b, w, q);
                let mut rmax = [0.0f64; 2];
                for i in 0..n {
                    for c in 0..2 {
                        r[i][c] = rhs[i][c] - q[i][c];
                        rmax[c] = rmax[c].max(r[i][c].abs());
                    }
                }
                rmax
            };
        let mut rmax = residual(&self.w, &mut self.q, &mut self.r, &self.rhs);
        let mut it = 0;
        if rmax[0] > tol || rmax[1] > tol {
            // The factor follows the contacts, so it is this matrix's: one
            // correction w += M^-1 r solves the system to rounding (it is
            // CG's first step, whose step length is then 1).
            precondition(&self.r, &mut self.z);
            for (w, z) in self.w.iter_mut().zip(&self.z) {
                *w = [w[0] + z[0], w[1] + z[1]];
            }
            it = 1;
            rmax = residual(&self.w, &mut self.q, &mut self.r, &self.rhs);
        }
        let mut active = [rmax[0] > tol, rmax[1] > tol];
        if active[0] || active[1] {
            // Rounding built up in the factor's updates: conjugate gradients
            // from here, preconditioned by it.
            precondition(&self.r, &mut self.z);
            self.p.copy_from_slice(&self.z);
            let dot =
                |a: &[[f64; 2]], b: &[[f64; 2]], c: usize| ordered_sum(n, |i| a[i][c] * b[i][c]);
            let mut rz = [dot(&self.r, &self.z, 0), dot(&self.r, &self.z, 1)];
            while (active[0] || active[1]) && it < max_iterations {
                net.apply2(shift, b, &self.p, &mut self.q);
                let mut alpha = [0.0; 2];
                for c in 0..2 {
                    let pq = dot(&self.p, &self.q, c);
                    if active[c] && pq > 0.0 {
                        alpha[c] = rz[c] / pq;
                    } else {
                        active[c] = false;
                    }
                }
                rmax = [0.0; 2];
                for i in 0..n {
                    for c in 0..2 {
                        self.w[i][c] += alpha[c] * self.p[i][c];
                        self.r[i][c] -= alpha[c] * self.q[i][c];
                        rmax[c] = rmax[c].max(self.r[i][c].abs());
                    }
                }
                it += 1;
                active = [active[0] && rmax[0] > tol, active[1] && rmax[1] > tol];
                if !(active[0] || active[1]) {
                    break;
                }
                precondition(&self.r, &mut self.z);
                let mut beta = [0.0; 2];
                for c in 0..2 {
                    if active[c] {
                        let rz_new = dot(&self.r, &self.z, c);
                        beta[c] = rz_new / rz[c];
                        rz[c] = rz_new;
                    }
                }
                for i in 0..n {
                    for c in 0..2 {
                        self.p[i][c] = self.z[i][c] + beta[c] * self.p[i][c];
                    }
                }
            }
            // The true residual, not the recursively updated one.
            rmax = residual(&self.w, &mut self.q, &mut self.r, &self.rhs);
        }
        if it > REFACTOR_AFTER {
            self.factor = None;
        }
        Ok(Solve {
            residual: rmax[0].max(rmax[1]),
            iterations: it,
            factorized,
            updates,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::factor::BATCH;
    use super::*;

    /// A random candidate list on `n` particles (each pair (i, j > i) with
    /// probability `p`), and a network where each candidate touches with
    /// probability 0.8, from a fixed xorshift stream.
    fn random_list(n: usize, p: f64, seed: u64) -> (Neighbors, Vec<bool>) {
        let mut state = seed;
        let mut uniform = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut nl = Neighbors::default();
        nl.offsets.push(0);
        let mut touching = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                if uniform() < p {
                    nl.list.push(j as u32);
                    nl.owner.push(i as u32);
                    touching.push(uniform() < 0.8);
                }
            }
            nl.offsets.push(nl.list.len() as u32);
        }
        nl.builds = 1;
        (nl, touching)
    }

    /// The network of `touching` (separations of no interest here).
    fn network(nl: &Neighbors, touching: &[bool]) -> Network {
        let sep: Vec<[f64; 2]> = touching
            .iter()
            .map(|&t| if t { [0.0, 0.0] } else { [f64::NAN; 2] })
            .collect();
        let mut net = Network::default();
        net.build(nl, &sep, &mut Vec::new());
        net
    }

    #[test]
    fn a_factor_that_follows_opened_and_closed_contacts_is_the_factor_of_the_new_matrix() {
        let (shift, b) = (1e-4, 1.0);
        let (nl, mut touching) = random_list(300, 0.02, 7);
        let before = network(&nl, &touching);
        let mut followed = Factor::new(&before, &nl, shift, b, None).unwrap();
        let ordering = followed.ordering();
        // Change one candidate in five: opened and closed contacts, more
        // than a batch, some particles left with no contact at all.
        for (e, t) in touching.iter_mut().enumerate() {
            if e % 5 == 2 {
                *t = !*t;
            }
        }
        let after = network(&nl, &touching);
        let changes = followed.follow(&after, &nl, b).unwrap();
        assert!(changes as usize > BATCH, "{changes} changes");
        let fresh = Factor::new(&after, &nl, shift, b, ordering.as_ref()).unwrap();
        let largest = fresh.values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let worst = followed
            .values
            .iter()
            .zip(&fresh.values)
            .fold(0.0f64, |m, (a, f)| m.max((a - f).abs()));
        assert!(worst < 1e-10 * largest, "worst difference {worst:e}");
        // And it solves the new system: M^-1 (M x) = x.
        let x: Vec<[f64; 2]> = (0..300)
            .map(|i| [i as f64 / 300.0, (i % 7) as f64])
            .collect();
        let mut z = vec![[0.0; 2]; 300];
        after.apply2(shift, b, &x, &mut z);
        followed.solve2(&mut z);
        let err = x.iter().zip(&z).fold(0.0f64, |m, (a, c)| {
            m.max((a[0] - c[0]).abs()).max((a[1] - c[1]).abs())
        });
        assert!(err < 1e-8, "solve error {err:e}");
    }

    #[test]
    fn a_batch_of_changes_gives_the_same_bits_as_one_change_after_another() {
        let (shift, b) = (1e-4, 1.0);
        let (nl, touching) = random_list(200, 0.03, 11);
        let net = network(&nl, &touching);
        let mut batched = Factor::new(&net, &nl, shift, b, None).unwrap();
        let mut single = Factor::new(&net, &nl, shift, b, batched.ordering().as_ref()).unwrap();
        assert_eq!(batched.values, single.values);
        // Changes whose paths cross: every third candidate flipped.
        let changes: Vec<(u32, u32, f64)> = (0..touching.len())
            .filter(|e| e % 3 == 0)
            .map(|e| {
                let sign = if touching[e] { -1.0 } else { 1.0 };
                (nl.owner[e], nl.list[e], sign)
            })
            .collect();
        assert!(changes.len() > 3 * BATCH);
        assert!(batched.update(&changes, b));
        for c in &changes {
            assert!(single.update(std::slice::from_ref(c), b));
        }
        assert!(
            batched.values == single.values,
            "the batch changed the bits"
        );
    }

    #[test]
    fn a_downdate_that_would_lose_positive_definiteness_is_refused() {
        // Closing all contacts of particle i is fine; closing one of them a
        // second time leaves shift I + b L - b (e_i - e_j)(e_i - e_j)^T with
        // i held by the shift alone, indefinite: the update must say so.
        let (shift, b) = (1e-4, 1.0);
        let (nl, touching) = random_list(50, 0.1, 3);
        let net = network(&nl, &touching);
        let mut f = Factor::new(&net, &nl, shift, b, None).unwrap();
        let i = nl.owner[touching.iter().position(|&t| t).unwrap()];
        let of_i: Vec<(u32, u32, f64)> = (0..touching.len())
            .filter(|&e| touching[e] && (nl.owner[e] == i || nl.list[e] == i))
            .map(|e| (nl.owner[e], nl.list[e], -1.0))
            .collect();
        assert!(f.update(&of_i, b), "closing existing contacts failed");
        assert!(!f.update(&of_i[..1], b));
    }
}
