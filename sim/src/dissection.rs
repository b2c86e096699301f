//! A nested-dissection ordering of the particles for pair drag's Cholesky
//! factor, by geometric bisection of the periodic cell.
//!
//! The pieces are cut in half at the median of one fractional coordinate
//! (the periodic axes first, then the longer extent); the particles of one
//! half that have a neighbour in the other (in the graph, so across the
//! cell's boundaries too) form the cut's separator, numbered after both
//! halves. In 2D the separators are lines of about sqrt(N) particles, so
//! the factor's fill grows like N log N and its elimination tree stays
//! shallow, and a rank-one update walks one path of that tree. Pieces of
//! 2048 particles or fewer (`LEAF`) are ordered by minimum degree (faer's
//! AMD).
//!
//! Measured on the Verlet-list pattern at phi = 0.9 (fill per particle,
//! mean nonzeros on a leaf-to-root path): N = 19840, AMD alone 39.8 and
//! 193k, this order 40.6 and 124k, which made pair drag 1.08x faster at
//! gdot = 1e-3 (`cargo bench -p durian-sim --bench sim -- PD`; it does
//! about 5 updates per step there). At N = 1240 and 4960 AMD alone gave
//! less fill (21 vs 25-28 and 30 vs 33-36 per particle) with paths as
//! short: hence the large leaves, which leave those sizes to AMD.

/// Pieces of at most this many particles are ordered by minimum degree.
const LEAF: usize = 2048;

/// The graph as both directions of each edge, CSR.
pub struct Graph<'a> {
    pub off: &'a [u32],
    pub adj: &'a [u32],
}

/// The elimination order: `order[k]` is the particle eliminated k-th.
/// Deterministic: it depends on the graph and the coordinates only.
/// `coords` are fractional coordinates in [0, 1) of a cell periodic along
/// both axes.
pub fn nested_dissection(graph: &Graph, coords: &[[f64; 2]]) -> Vec<u32> {
    let n = coords.len();
    let mut ids: Vec<u32> = (0..n as u32).collect();
    let mut order = Vec::with_capacity(n);
    let mut mark = vec![0u32; n];
    let mut stamp = 0u32;
    dissect(
        &mut ids,
        [true, true],
        graph,
        coords,
        &mut mark,
        &mut stamp,
        &mut order,
    );
    order
}

fn dissect(
    ids: &mut [u32],
    periodic: [bool; 2],
    graph: &Graph,
    coords: &[[f64; 2]],
    mark: &mut [u32],
    stamp: &mut u32,
    order: &mut Vec<u32>,
) {
    if ids.len() <= LEAF {
        minimum_degree(ids, graph, mark, stamp, order);
        return;
    }
    // A periodic axis spans the whole cell; otherwise the piece's extent.
    let extent = |a: usize| -> f64 {
        if periodic[a] {
            return 1.0;
        }
        let (lo, hi) = ids.iter().fold((f64::MAX, f64::MIN), |(lo, hi), &i| {
            let c = coords[i as usize][a];
            (lo.min(c), hi.max(c))
        });
        hi - lo
    };
    let axis = if extent(0) >= extent(1) { 0 } else { 1 };
    let mid = ids.len() / 2;
    ids.select_nth_unstable_by(mid, |&a, &b| {
        coords[a as usize][axis]
            .total_cmp(&coords[b as usize][axis])
            .then(a.cmp(&b))
    });
    let (left, right) = ids.split_at_mut(mid);
    let (in_left, in_right) = (*stamp + 1, *stamp + 2);
    *stamp += 2;
    left.iter().for_each(|&i| mark[i as usize] = in_left);
    right.iter().for_each(|&i| mark[i as usize] = in_right);
    let touches = |i: u32, other: u32, mark: &[u32]| {
        let r = graph.off[i as usize] as usize..graph.off[i as usize + 1] as usize;
        graph.adj[r].iter().any(|&j| mark[j as usize] == other)
    };
    // The smaller of the two one-sided separators.
    let left_border = left.iter().filter(|&&i| touches(i, in_right, mark)).count();
    let right_border = right.iter().filter(|&&i| touches(i, in_left, mark)).count();
    let (side, other) = if left_border <= right_border {
        (0, in_right)
    } else {
        (1, in_left)
    };
    let mut halves = [left.to_vec(), right.to_vec()];
    let (rest, separator): (Vec<u32>, Vec<u32>) = halves[side]
        .iter()
        .partition(|&&i| !touches(i, other, mark));
    halves[side] = rest;
    let mut cut = periodic;
    cut[axis] = false;
    for half in &mut halves {
        dissect(half, cut, graph, coords, mark, stamp, order);
    }
    order.extend_from_slice(&separator);
}

/// Appends `ids` in the approximate-minimum-degree order (faer's AMD) of
/// the graph they induce.
fn minimum_degree(
    ids: &[u32],
    graph: &Graph,
    local: &mut [u32],
    stamp: &mut u32,
    order: &mut Vec<u32>,
) {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::sparse::SymbolicSparseColMatRef;
    use faer::sparse::linalg::amd;
    let m = ids.len();
    // `local` holds each member's place in `ids`, offset past the stamps
    // of the dissection (which only ever compares them for equality).
    let base = *stamp + 1;
    *stamp += m as u32 + 1;
    for (k, &i) in ids.iter().enumerate() {
        local[i as usize] = base + k as u32;
    }
    let mut col_ptr = Vec::with_capacity(m + 1);
    let mut rows = Vec::new();
    col_ptr.push(0u32);
    for &i in ids {
        let r = graph.off[i as usize] as usize..graph.off[i as usize + 1] as usize;
        for &j in &graph.adj[r] {
            let l = local[j as usize];
            if l >= base && l < base + m as u32 {
                rows.push(l - base);
            }
        }
        col_ptr.push(rows.len() as u32);
    }
    let pattern = SymbolicSparseColMatRef::new_unsorted_checked(m, m, &col_ptr, None, &rows);
    let (mut fwd, mut inv) = (vec![0u32; m], vec![0u32; m]);
    let mut work = MemBuffer::new(amd::order_maybe_unsorted_scratch::<u32>(m, rows.len()));
    match amd::order_maybe_unsorted(
        &mut fwd,
        &mut inv,
        pattern,
        Default::default(),
        MemStack::new(&mut work),
    ) {
        Ok(_) => order.extend(fwd.iter().map(|&k| ids[k as usize])),
        Err(_) => order.extend_from_slice(ids),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A periodic m x m grid with its four nearest neighbours.
    fn grid(m: usize) -> (Vec<u32>, Vec<u32>, Vec<[f64; 2]>) {
        let (mut off, mut adj) = (vec![0u32], Vec::new());
        let mut coords = Vec::new();
        for a in 0..m {
            for b in 0..m {
                for (da, db) in [(m - 1, 0), (1, 0), (0, m - 1), (0, 1)] {
                    adj.push((((a + da) % m) * m + (b + db) % m) as u32);
                }
                off.push(adj.len() as u32);
                coords.push([(a as f64 + 0.5) / m as f64, (b as f64 + 0.5) / m as f64]);
            }
        }
        (off, adj, coords)
    }

    #[test]
    fn the_order_is_a_permutation_and_separates() {
        // Larger than a leaf: at least one cut.
        let m = 64;
        assert!(m * m > LEAF);
        let (off, adj, coords) = grid(m);
        let order = nested_dissection(
            &Graph {
                off: &off,
                adj: &adj,
            },
            &coords,
        );
        let mut seen = order.clone();
        seen.sort_unstable();
        assert_eq!(seen, (0..(m * m) as u32).collect::<Vec<_>>());
        // The last particles are the first cut's separator: two columns of
        // the periodic grid (m each), one-sided.
        let last: Vec<usize> = order[order.len() - 2 * m..]
            .iter()
            .map(|&i| i as usize)
            .collect();
        let columns: std::collections::BTreeSet<usize> = last.iter().map(|i| i / m).collect();
        assert_eq!(columns.len(), 2, "{columns:?}");
    }
}
