//! The velocity system of pair drag, `(shift I + b L) w = rhs`: L is the
//! graph Laplacian of the contact network, one scalar N x N matrix shared by
//! the x and y components, and `shift` the regularising mean drag (massless)
//! or `m / dt` (finite mass).
//!
//! The matrix depends on which pairs touch, not on where the particles are:
//! from one step to the next it changes only where a contact opens or
//! closes. So the solve is conjugate gradients preconditioned with the
//! Cholesky factor of the matrix of an earlier step. While no contact has
//! changed since that factorisation the factor is exact and the first
//! iteration solves the system; k contacts changed since then change the
//! matrix by a rank-k term, which CG absorbs in about k more iterations.
//! When a solve needs more than [`REFACTOR_AFTER`] iterations, the next one
//! factorises afresh (supernodal or simplicial as faer chooses, one
//! thread), in the fill-reducing ordering (AMD) of the factorisations
//! before it, made anew every [`ORDERING_REUSES`] factorisations. A large
//! shift (finite mass) makes the matrix diagonally dominant, and there the
//! diagonal preconditions it more cheaply ([`JACOBI_SHIFT`]).
//!
//! A factorisation depends only on the contacts of its step and on the
//! ordering, and so the trajectory only on the steps at which factors and
//! orderings were made. The drag law forgets both at every checkpoint
//! ([`Solver::forget`]): a run resumed from a checkpoint then factorises
//! at the same step as the run that wrote it, and goes on bit for bit.

use crate::system::ordered_sum;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::perm::PermRef;
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, LltRef, SymbolicCholesky, SymmetricOrdering,
    factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};

/// Iterations after which the next step factorises its own matrix. Of 2,
/// 4, 8 and 16, 4 gave the most particle-steps per second at N = 1240, 4960
/// and 19840 (`cargo bench -p durian-sim --bench sim -- PD`).
pub const REFACTOR_AFTER: u32 = 4;

/// The contact network of one step, CSR: the contacts of i are
/// `j[off[i]..off[i + 1]]` (by rising j) with minimum-image separations
/// `dx`, `dy`.
#[derive(Default)]
pub struct Network {
    pub off: Vec<u32>,
    pub j: Vec<u32>,
    pub dx: Vec<f64>,
    pub dy: Vec<f64>,
}

impl Network {
    pub fn range(&self, i: usize) -> std::ops::Range<usize> {
        self.off[i] as usize..self.off[i + 1] as usize
    }

    /// `q = (shift I + b L) p`, both components in one sweep of the network.
    pub fn apply2(&self, shift: f64, b: f64, p: &[[f64; 2]], q: &mut [[f64; 2]]) {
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
    /// The fill-reducing ordering of the last factorisations (forward and
    /// inverse), and how many have used it.
    ordering: Option<(Vec<u32>, Vec<u32>)>,
    ordering_uses: u32,
    /// The diagonal, for the Jacobi preconditioner.
    diag: Vec<f64>,
}

/// Factorisations that reuse one fill-reducing ordering: the network
/// changes little over the strain they span, and the ordering (AMD) costs
/// more than the numerical factorisation at these sizes.
const ORDERING_REUSES: u32 = 8;

/// What one solve did.
#[derive(Clone, Copy, Debug)]
pub struct Solve {
    /// The largest component of the true residual `rhs - M w`.
    pub residual: f64,
    pub iterations: u32,
    /// Whether this solve factorised its matrix.
    pub factorized: bool,
}

/// `shift / b` from which the solve is preconditioned by the diagonal
/// (Jacobi) instead of a factor. At m = 0.05, dt = 0.05 (`m / dt = b`,
/// `cargo bench -p durian-sim --bench sim -- PD-mass` with and without this
/// switch) the factor was 1.3-1.45x faster than Jacobi at N = 1240, Jacobi
/// 1.2-1.3x faster at N = 4960 and 2x at N = 19840 (the matrix is
/// diagonally dominant, and contacts change faster than the factor pays);
/// massless (`shift = 1e-4 b`) the factor is 4-5x faster at every size.
const JACOBI_SHIFT: f64 = 0.5;

/// Sizes below which the factor is simplicial. At N = 4960 simplicial was
/// 1.15x (gdot = 1e-3) and 1.23x (1e-4) faster than faer's automatic
/// choice (supernodal); at N = 19840 it was 0.81x and 1.02x.
const SIMPLICIAL_BELOW: usize = 10_000;

/// `z = P^-1 r`, by the diagonal or by a factor.
enum Precondition<'a> {
    Jacobi(&'a [f64]),
    Cholesky(&'a mut Factor),
}

impl Precondition<'_> {
    fn apply(&mut self, r: &[[f64; 2]], z: &mut [[f64; 2]]) {
        match self {
            Precondition::Jacobi(diag) => {
                for i in 0..r.len() {
                    z[i] = [r[i][0] / diag[i], r[i][1] / diag[i]];
                }
            }
            Precondition::Cholesky(f) => {
                z.copy_from_slice(r);
                f.solve2(z);
            }
        }
    }
}

/// A Cholesky factor `P P^T` of the matrix of one step, with the scratch of
/// its solves.
struct Factor {
    symbolic: SymbolicCholesky<u32>,
    values: Vec<f64>,
    scratch: MemBuffer,
}

#[derive(Debug, thiserror::Error)]
pub enum FactorError {
    #[error("the contact matrix could not be factorised: {0}")]
    Failed(String),
}

impl Factor {
    /// Factorises `shift I + b L` of `net` (`shift > 0`: positive definite),
    /// in the given fill-reducing ordering (forward, inverse) or a new one.
    fn new(
        net: &Network,
        shift: f64,
        b: f64,
        ordering: Option<&(Vec<u32>, Vec<u32>)>,
    ) -> Result<Factor, FactorError> {
        let n = net.off.len() - 1;
        // The lower triangle by columns: the diagonal, then the j > i.
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut rows = Vec::with_capacity(n + net.j.len() / 2);
        let mut vals = Vec::with_capacity(n + net.j.len() / 2);
        col_ptr.push(0u32);
        for i in 0..n {
            let r = net.range(i);
            rows.push(i as u32);
            vals.push(shift + b * r.len() as f64);
            for &j in net.j[r].iter().filter(|&&j| j as usize > i) {
                rows.push(j);
                vals.push(-b);
            }
            col_ptr.push(rows.len() as u32);
        }
        let pattern = SymbolicSparseColMatRef::new_checked(n, n, &col_ptr, None, &rows);
        let fail = |e: &dyn std::fmt::Debug| FactorError::Failed(format!("{e:?}"));
        let order = match ordering {
            Some((fwd, inv)) => SymmetricOrdering::Custom(PermRef::new_checked(fwd, inv, n)),
            None => SymmetricOrdering::Amd,
        };
        // Below SIMPLICIAL_BELOW particles the column-by-column factor solves
        // and factorises faster than faer's automatic (supernodal) choice.
        let params = CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: if n < SIMPLICIAL_BELOW {
                SupernodalThreshold::FORCE_SIMPLICIAL
            } else {
                SupernodalThreshold::AUTO
            },
            ..Default::default()
        };
        let symbolic = factorize_symbolic_cholesky(pattern, Side::Lower, order, params)
            .map_err(|e| fail(&e))?;
        let mut values = vec![0.0; symbolic.len_val()];
        let mut work = MemBuffer::new(
            symbolic.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
        );
        symbolic
            .factorize_numeric_llt(
                &mut values,
                SparseColMatRef::new(pattern, &vals),
                Side::Lower,
                Default::default(),
                Par::Seq,
                MemStack::new(&mut work),
                Default::default(),
            )
            .map_err(|e| fail(&e))?;
        let scratch = MemBuffer::new(symbolic.solve_in_place_scratch::<f64>(2, Par::Seq));
        Ok(Factor {
            symbolic,
            values,
            scratch,
        })
    }

    /// The ordering, forward and inverse.
    fn ordering(&self) -> Option<(Vec<u32>, Vec<u32>)> {
        self.symbolic.perm().map(|p| {
            let (fwd, inv) = p.arrays();
            (fwd.to_vec(), inv.to_vec())
        })
    }

    /// `z = M^-1 z` for both components.
    fn solve2(&mut self, z: &mut [[f64; 2]]) {
        let n = z.len();
        let z = MatMut::from_row_major_slice_mut(z.as_flattened_mut(), n, 2);
        LltRef::new(&self.symbolic, &self.values).solve_in_place_with_conj(
            Conj::No,
            z,
            Par::Seq,
            MemStack::new(&mut self.scratch),
        );
    }
}

impl Solver {
    /// Drops the factor: the next solve factorises its own matrix.
    pub fn forget(&mut self) {
        self.factor = None;
        self.ordering = None;
    }

    /// Solves `(shift I + b L) w = rhs` on `net` from the warm start in `w`,
    /// both components at once (they share the matrix and the
    /// preconditioner, not the iteration), until each component's largest
    /// residual is at most `tol`.
    pub fn solve(
        &mut self,
        net: &Network,
        (shift, b): (f64, f64),
        (tol, max_iterations): (f64, u32),
    ) -> Result<Solve, FactorError> {
        let n = self.w.len();
        for v in [&mut self.r, &mut self.z, &mut self.p, &mut self.q] {
            v.resize(n, [0.0; 2]);
        }
        // A large shift (finite mass) makes the matrix diagonally dominant:
        // its diagonal alone preconditions it well, for less than a factor.
        let jacobi = shift >= JACOBI_SHIFT * b;
        let factorized = !jacobi && self.factor.is_none();
        if factorized {
            if self.ordering_uses >= ORDERING_REUSES
                || self.ordering.as_ref().is_some_and(|o| o.0.len() != n)
            {
                self.ordering = None;
            }
            let factor = Factor::new(net, shift, b, self.ordering.as_ref())?;
            if self.ordering.is_none() {
                self.ordering = factor.ordering();
                self.ordering_uses = 0;
            }
            self.ordering_uses += 1;
            self.factor = Some(factor);
        }
        let mut precondition = match self.factor.as_mut() {
            Some(f) => Precondition::Cholesky(f),
            None => {
                self.diag.clear();
                self.diag
                    .extend((0..n).map(|i| shift + b * net.range(i).len() as f64));
                Precondition::Jacobi(&self.diag)
            }
        };
        net.apply2(shift, b, &self.w, &mut self.q);
        let mut rmax = [0.0f64; 2];
        for i in 0..n {
            for c in 0..2 {
                self.r[i][c] = self.rhs[i][c] - self.q[i][c];
                rmax[c] = rmax[c].max(self.r[i][c].abs());
            }
        }
        precondition.apply(&self.r, &mut self.z);
        self.p.copy_from_slice(&self.z);
        let dot = |a: &[[f64; 2]], b: &[[f64; 2]], c: usize| ordered_sum(n, |i| a[i][c] * b[i][c]);
        let mut rz = [dot(&self.r, &self.z, 0), dot(&self.r, &self.z, 1)];
        let mut active = [rmax[0] > tol, rmax[1] > tol];
        let mut it = 0;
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
            precondition.apply(&self.r, &mut self.z);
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
        if it > REFACTOR_AFTER {
            self.factor = None;
        }
        // The true residual, not the recursively updated one.
        net.apply2(shift, b, &self.w, &mut self.q);
        let residual = (0..n)
            .flat_map(|i| {
                [
                    (self.rhs[i][0] - self.q[i][0]).abs(),
                    (self.rhs[i][1] - self.q[i][1]).abs(),
                ]
            })
            .fold(0.0, f64::max);
        Ok(Solve {
            residual,
            iterations: it,
            factorized,
        })
    }
}
