//! The blocks of particles the parallel loops work on, and the fixed order
//! of their sums: a sum is taken over each block, then over the blocks, so
//! that every scalar reduction (energies, norms, dot products) is the same
//! bit for bit whatever the thread count.

use crate::team::Team;

/// Particles per block of the parallel loops: the unit of work and of the
/// fixed summation order.
pub const BLOCK: usize = 256;

/// Sum in a fixed order (blocks of `BLOCK`, then the blocks), so
/// scalar reductions do not depend on the thread count.
pub fn ordered_sum(n: usize, term: impl Fn(usize) -> f64) -> f64 {
    (0..n)
        .step_by(BLOCK)
        .map(|start| block_sum(start..(start + BLOCK).min(n), &term))
        .fold(0.0, |total, s| total + s)
}

/// The sum of one block in [`ordered_sum`]'s order: four lanes, particle i
/// in lane `(i - start) % 4`, so that the compiler can vectorise it.
#[inline(always)]
pub fn block_sum(r: std::ops::Range<usize>, term: impl Fn(usize) -> f64) -> f64 {
    let mut lanes = [0.0; 4];
    let whole = r.start + r.len() / 4 * 4;
    for q in (r.start..whole).step_by(4) {
        for (l, lane) in lanes.iter_mut().enumerate() {
            *lane += term(q + l);
        }
    }
    for (l, i) in (whole..r.end).enumerate() {
        lanes[l] += term(i);
    }
    (lanes[0] + lanes[1]) + (lanes[2] + lanes[3])
}

/// The team, where there is one and `n` particles make more than one block.
pub fn team_for(team: &Option<std::sync::Arc<Team>>, n: usize) -> Option<&Team> {
    team.as_deref().filter(|_| n > BLOCK)
}
