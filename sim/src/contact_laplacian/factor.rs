//! The Cholesky factor of the contact matrix on the pattern of one Verlet
//! list, made by faer and then kept exact by rank-one updates and downdates
//! along the elimination tree as contacts open and close (see the parent
//! module for why).

use super::Network;
use crate::neighbors::Neighbors;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::perm::PermRef;
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, LltRef, SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
    factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};

/// A Cholesky factor `P P^T` of the matrix of the current step, on the
/// pattern of one Verlet list, with the scratch of its solves and updates.
pub(super) struct Factor {
    pub(super) symbolic: SymbolicCholesky<u32>,
    pub(super) values: Vec<f64>,
    pub(super) scratch: MemBuffer,
    /// The list's build count and the shift when the factor was made.
    pub(super) build: u64,
    pub(super) shift: f64,
    /// Whether each entry of the list touches in the factored matrix.
    pub(super) touching: Vec<bool>,
    /// The elimination tree (parent of each permuted column, [`ROOT`] at a
    /// root) and the permuted index of each particle.
    pub(super) parent: Vec<u32>,
    pub(super) position: Vec<u32>,
    /// One work column per change of a batch, and the changes of a step.
    pub(super) work: Vec<f64>,
    pub(super) changes: Vec<(u32, u32, f64)>,
}

/// Changes an update carries along the union of their paths at once.
pub(super) const BATCH: usize = 8;

const ROOT: u32 = u32::MAX;

#[derive(Debug, thiserror::Error)]
pub enum FactorError {
    #[error("the contact matrix could not be factorised: {0}")]
    Failed(String),
}

impl Factor {
    /// Factorises `shift I + b L` of `net` (`shift > 0`: positive definite)
    /// on the pattern of the list `nl`, in the given fill-reducing ordering
    /// (forward, inverse; the tests compare factors in one) or a new one.
    pub(super) fn new(
        net: &Network,
        nl: &Neighbors,
        shift: f64,
        b: f64,
        ordering: Option<&(Vec<u32>, Vec<u32>)>,
    ) -> Result<Factor, FactorError> {
        let n = net.degree.len();
        // The lower triangle by columns: the diagonal, then the list's
        // partners j > i, a weight -b where they touch and 0 where not.
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut rows = Vec::with_capacity(n + nl.list.len());
        let mut vals = Vec::with_capacity(n + nl.list.len());
        col_ptr.push(0u32);
        for i in 0..n {
            rows.push(i as u32);
            vals.push(shift + b * net.degree[i]);
            for e in nl.range(i) {
                rows.push(nl.list[e]);
                vals.push(if net.touching[e] { -b } else { 0.0 });
            }
            col_ptr.push(rows.len() as u32);
        }
        let pattern = SymbolicSparseColMatRef::new_checked(n, n, &col_ptr, None, &rows);
        let fail = |e: &dyn std::fmt::Debug| FactorError::Failed(format!("{e:?}"));
        let order = match ordering {
            Some((fwd, inv)) => SymmetricOrdering::Custom(PermRef::new_checked(fwd, inv, n)),
            None => SymmetricOrdering::Amd,
        };
        // Column by column (simplicial): the updates walk its columns.
        let params = CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SIMPLICIAL,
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
        let SymbolicCholeskyRaw::Simplicial(l) = symbolic.raw() else {
            return Err(FactorError::Failed("a supernodal factor".into()));
        };
        // A column's rows rise from its diagonal; the first below it is the
        // column's parent in the elimination tree.
        let (lp, li) = (l.col_ptr(), l.row_idx());
        let parent: Vec<u32> = (0..n)
            .map(|k| {
                let first = lp[k] as usize + 1;
                if first < lp[k + 1] as usize {
                    li[first]
                } else {
                    ROOT
                }
            })
            .collect();
        let position = match symbolic.perm() {
            Some(p) => p.arrays().1.to_vec(),
            None => (0..n as u32).collect(),
        };
        Ok(Factor {
            symbolic,
            values,
            scratch,
            build: nl.builds,
            shift,
            touching: net.touching.clone(),
            parent,
            position,
            work: vec![0.0; BATCH * n],
            changes: Vec::new(),
        })
    }

    /// `P P^T += sign_t b (e_i - e_j)(e_i - e_j)^T` for each change t =
    /// (i, j, sign_t) in turn: a contact of i and j opened (+1) or closed
    /// (-1). Each is Carlson's rank-one update along the elimination-tree
    /// path from the pair's first column (in Davis and Hager's sparse
    /// form); the paths of a batch share their upper columns, so the batch
    /// walks the union of its paths once, applying at each column the
    /// changes whose path holds it in their order. Every entry sees the same
    /// operations in the same order as one change after another, so the
    /// factor is the same bits. False when a result would not be positive
    /// definite (the factor is then spoilt).
    pub(super) fn update(&mut self, changes: &[(u32, u32, f64)], b: f64) -> bool {
        let SymbolicCholeskyRaw::Simplicial(l) = self.symbolic.raw() else {
            return false;
        };
        let (lp, li) = (l.col_ptr(), l.row_idx());
        let n = self.parent.len();
        let s = b.sqrt();
        for batch in changes.chunks(BATCH) {
            let k = batch.len();
            // The next column on each change's path, and its running beta.
            let mut next = [ROOT; BATCH];
            let mut beta = [1.0f64; BATCH];
            let mut sign = [0.0f64; BATCH];
            for (t, &(i, j, sg)) in batch.iter().enumerate() {
                let w = &mut self.work[t * n..(t + 1) * n];
                let (pi, pj) = (self.position[i as usize], self.position[j as usize]);
                let mut c = pi.min(pj);
                next[t] = c;
                while c != ROOT {
                    w[c as usize] = 0.0;
                    c = self.parent[c as usize];
                }
                w[pi as usize] = s;
                w[pj as usize] = -s;
                sign[t] = sg;
            }
            let x = &mut self.values;
            let w = &mut self.work;
            loop {
                let c = next[..k].iter().copied().min().unwrap_or(ROOT);
                if c == ROOT {
                    break;
                }
                let col = c as usize;
                let d = lp[col] as usize;
                // The changes at this column, with their scalars from the
                // diagonal as each leaves it.
                let mut here = [(0usize, 0.0f64, 0.0f64, 0.0f64); BATCH];
                let mut m = 0;
                for t in 0..k {
                    if next[t] != c {
                        continue;
                    }
                    let alpha = w[t * n + col] / x[d];
                    let beta2 = beta[t] * beta[t] + sign[t] * alpha * alpha;
                    // Not positive (or NaN): the factor is spoilt.
                    if beta2.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
                        return false;
                    }
                    let beta2 = beta2.sqrt();
                    let gamma = sign[t] * alpha / (beta2 * beta[t]);
                    let delta = if sign[t] > 0.0 {
                        let delta = beta[t] / beta2;
                        x[d] = delta * x[d] + gamma * w[t * n + col];
                        delta
                    } else {
                        let delta = beta2 / beta[t];
                        x[d] *= delta;
                        delta
                    };
                    beta[t] = beta2;
                    here[m] = (t, alpha, gamma, delta);
                    m += 1;
                    next[t] = self.parent[col];
                }
                // Each entry's changes run one after another (each needs the
                // last's value); four entries side by side keep four such
                // chains in flight. Their rows differ, so their w do too.
                let (mut p, end) = (d + 1, lp[col + 1] as usize);
                while p + 4 <= end {
                    let r = [0, 1, 2, 3].map(|u| li[p + u] as usize);
                    let mut xp = [x[p], x[p + 1], x[p + 2], x[p + 3]];
                    for &(t, alpha, gamma, delta) in &here[..m] {
                        let wt = &mut w[t * n..(t + 1) * n];
                        let up = sign[t] > 0.0;
                        for u in 0..4 {
                            let w1 = wt[r[u]];
                            let w2 = w1 - alpha * xp[u];
                            wt[r[u]] = w2;
                            xp[u] = delta * xp[u] + gamma * if up { w1 } else { w2 };
                        }
                    }
                    x[p..p + 4].copy_from_slice(&xp);
                    p += 4;
                }
                for p in p..end {
                    let r = li[p] as usize;
                    let mut xp = x[p];
                    for &(t, alpha, gamma, delta) in &here[..m] {
                        let w1 = w[t * n + r];
                        let w2 = w1 - alpha * xp;
                        w[t * n + r] = w2;
                        xp = delta * xp + gamma * if sign[t] > 0.0 { w1 } else { w2 };
                    }
                    x[p] = xp;
                }
            }
        }
        true
    }

    /// Brings the factor to the contacts of `net`; None when it cannot
    /// follow them (another list, or a failed update).
    pub(super) fn follow(&mut self, net: &Network, nl: &Neighbors, b: f64) -> Option<u32> {
        if self.build != nl.builds || self.touching.len() != net.touching.len() {
            return None;
        }
        self.changes.clear();
        for e in 0..net.touching.len() {
            let now = net.touching[e];
            if now != self.touching[e] {
                let sign = if now { 1.0 } else { -1.0 };
                self.changes.push((nl.owner[e], nl.list[e], sign));
                self.touching[e] = now;
            }
        }
        let changes = std::mem::take(&mut self.changes);
        let ok = self.update(&changes, b);
        let updates = changes.len() as u32;
        self.changes = changes;
        ok.then_some(updates)
    }

    /// The ordering, forward and inverse.
    #[cfg(test)]
    pub(super) fn ordering(&self) -> Option<(Vec<u32>, Vec<u32>)> {
        self.symbolic.perm().map(|p| {
            let (fwd, inv) = p.arrays();
            (fwd.to_vec(), inv.to_vec())
        })
    }

    /// `z = M^-1 z` for both components.
    pub(super) fn solve2(&mut self, z: &mut [[f64; 2]]) {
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
