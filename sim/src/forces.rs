//! Elastic forces, energy and virial stress over the Verlet list.
//!
//! Two passes. The pair pass computes each pair of the half list once and
//! stores its force in a per-entry array; the gather pass sums, for every
//! particle, the entries where it is the lower member minus those where it
//! is the higher one, in index order. Both passes split into fixed blocks
//! with no shared writes, so the result is the same bit for bit on any
//! number of threads. Scalar totals are summed per block and the blocks in
//! order, for the same reason.

use crate::contacts::ContactLaw;
use crate::lees_edwards::Cell;
use crate::neighbors::Neighbors;
use rayon::prelude::*;

/// Particles per block of the parallel loops: the unit of work and of the
/// fixed summation order.
pub const BLOCK: usize = 256;

/// Sums over contacts (each pair once).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Totals {
    pub energy: f64,
    /// `sum f_a r_b` over contacts, not yet divided by the area.
    pub virial_xx: f64,
    pub virial_xy: f64,
    pub virial_yy: f64,
    pub contacts: u64,
    pub max_overlap: f64,
}

impl Totals {
    fn add(mut self, o: Totals) -> Totals {
        self.energy += o.energy;
        self.virial_xx += o.virial_xx;
        self.virial_xy += o.virial_xy;
        self.virial_yy += o.virial_yy;
        self.contacts += o.contacts;
        self.max_overlap = self.max_overlap.max(o.max_overlap);
        self
    }
}

/// What a force evaluation reads.
pub struct Config<'a> {
    pub cell: &'a Cell,
    pub x: &'a [f64],
    pub y: &'a [f64],
    pub law: ContactLaw,
    pub k: f64,
    pub neighbors: &'a Neighbors,
}

/// Per-entry results of the pair pass: the force on the lower member i,
/// `[fx, fy]` (zero where the pair does not touch), and, for pair drag, the
/// minimum-image separation `[dx, dy]` of touching pairs (NaN elsewhere).
#[derive(Clone, Debug, Default)]
pub struct PairBuffers {
    pub force: Vec<[f64; 2]>,
    pub separation: Vec<[f64; 2]>,
}

/// Computes the force on every particle into `fx`, `fy`, and returns the
/// totals. With `separations`, also records the contact geometry.
pub fn compute(
    c: &Config,
    buffers: &mut PairBuffers,
    separations: bool,
    fx: &mut [f64],
    fy: &mut [f64],
    pool: Option<&rayon::ThreadPool>,
) -> Totals {
    let n = c.x.len();
    let nl = c.neighbors;
    let entries = nl.list.len();
    buffers.force.resize(entries, [0.0; 2]);
    if separations {
        buffers.separation.resize(entries, [f64::NAN; 2]);
    }
    let pool = pool.filter(|_| n > BLOCK);
    // Pass 1: pairs, by blocks of lower members.
    let blocks = n.div_ceil(BLOCK);
    let totals = {
        let force = split_by_blocks(nl, &mut buffers.force, n);
        let totals: Vec<Totals> = if separations {
            let sep = split_by_blocks(nl, &mut buffers.separation, n);
            run_blocks(
                pool,
                blocks,
                force.into_iter().zip(sep).collect(),
                |b, (f, s)| match c.law {
                    ContactLaw::Harmonic => pairs::<true, HARMONIC>(c, b * BLOCK, f, s),
                    ContactLaw::Hertz => pairs::<true, HERTZ>(c, b * BLOCK, f, s),
                },
            )
        } else {
            run_blocks(pool, blocks, force, |b, f| match c.law {
                ContactLaw::Harmonic => pairs::<false, HARMONIC>(c, b * BLOCK, f, &mut []),
                ContactLaw::Hertz => pairs::<false, HERTZ>(c, b * BLOCK, f, &mut []),
            })
        };
        totals.into_iter().fold(Totals::default(), Totals::add)
    };
    // Pass 2: gather.
    let force = &buffers.force;
    let gather = |start: usize, fxb: &mut [f64], fyb: &mut [f64]| {
        for (k, (fxi, fyi)) in fxb.iter_mut().zip(fyb.iter_mut()).enumerate() {
            let i = start + k;
            let (mut sx, mut sy) = (0.0, 0.0);
            for &e in nl.lower_of(i) {
                let [x, y] = force[e as usize];
                sx -= x;
                sy -= y;
            }
            for e in nl.range(i) {
                let [x, y] = force[e];
                sx += x;
                sy += y;
            }
            *fxi = sx;
            *fyi = sy;
        }
    };
    match pool {
        Some(pool) => pool.install(|| {
            fx.par_chunks_mut(BLOCK)
                .zip(fy.par_chunks_mut(BLOCK))
                .enumerate()
                .for_each(|(b, (fxb, fyb))| gather(b * BLOCK, fxb, fyb))
        }),
        None => fx
            .chunks_mut(BLOCK)
            .zip(fy.chunks_mut(BLOCK))
            .enumerate()
            .for_each(|(b, (fxb, fyb))| gather(b * BLOCK, fxb, fyb)),
    }
    totals
}

/// Runs `work` on every block (in parallel with a pool) and returns the
/// results in block order.
fn run_blocks<T: Send, R: Send>(
    pool: Option<&rayon::ThreadPool>,
    blocks: usize,
    items: Vec<T>,
    work: impl Fn(usize, T) -> R + Sync + Send,
) -> Vec<R> {
    debug_assert_eq!(items.len(), blocks);
    match pool {
        Some(pool) => pool.install(|| {
            items
                .into_par_iter()
                .enumerate()
                .map(|(b, t)| work(b, t))
                .collect()
        }),
        None => items
            .into_iter()
            .enumerate()
            .map(|(b, t)| work(b, t))
            .collect(),
    }
}

/// Splits a per-entry array into the entries of each block of lower members.
fn split_by_blocks<'s, T>(nl: &Neighbors, mut s: &'s mut [T], n: usize) -> Vec<&'s mut [T]> {
    let mut out = Vec::with_capacity(n.div_ceil(BLOCK));
    let mut consumed = 0usize;
    for start in (0..n).step_by(BLOCK) {
        let end = nl.offsets[(start + BLOCK).min(n)] as usize;
        let (head, tail) = std::mem::take(&mut s).split_at_mut(end - consumed);
        out.push(head);
        s = tail;
        consumed = end;
    }
    out
}

// The contact law as a const parameter: one specialised loop per law.
const HARMONIC: u8 = 0;
const HERTZ: u8 = 1;

/// The pair pass over the lower members `start..start + BLOCK`.
#[inline(always)]
fn pairs<const SEPARATIONS: bool, const LAW: u8>(
    c: &Config,
    start: usize,
    force: &mut [[f64; 2]],
    separation: &mut [[f64; 2]],
) -> Totals {
    let (x, y) = (c.x, c.y);
    let cell = c.cell;
    let nl = c.neighbors;
    let end = (start + BLOCK).min(x.len());
    let base = nl.offsets[start] as usize;
    let mut t = Totals::default();
    for i in start..end {
        let (xi, yi) = (x[i], y[i]);
        let r = nl.range(i);
        let local = r.start - base..r.end - base;
        let js = &nl.list[r.clone()];
        let reach = &nl.reach[r];
        let out = &mut force[local.clone()];
        let sep: &mut [[f64; 2]] = if SEPARATIONS {
            &mut separation[local]
        } else {
            &mut []
        };
        for (k, ((&j, &s), f)) in js.iter().zip(reach).zip(out.iter_mut()).enumerate() {
            let j = j as usize;
            let (dx, dy, _) = cell.minimum_image(x[j] - xi, y[j] - yi);
            let r2 = dx * dx + dy * dy;
            if r2 >= s * s {
                *f = [0.0; 2];
                if SEPARATIONS {
                    sep[k] = [f64::NAN; 2];
                }
                continue;
            }
            let d = r2.sqrt();
            let (u, g, overlap) = match LAW {
                HARMONIC => ContactLaw::Harmonic.pair(c.k, d, s),
                _ => ContactLaw::Hertz.pair(c.k, d, s),
            };
            *f = [g * dx, g * dy];
            if SEPARATIONS {
                sep[k] = [dx, dy];
            }
            // f_ij (force on i from j) times r_ij = r_j - r_i.
            t.energy += u;
            t.virial_xx += g * dx * dx;
            t.virial_xy += g * dx * dy;
            t.virial_yy += g * dy * dy;
            t.contacts += 1;
            t.max_overlap = t.max_overlap.max(overlap);
        }
    }
    t
}

/// Potential energy alone (for finite-difference checks and minimisers).
pub fn energy(c: &Config) -> f64 {
    let n = c.x.len();
    let (mut fx, mut fy) = (vec![0.0; n], vec![0.0; n]);
    compute(
        c,
        &mut PairBuffers::default(),
        false,
        &mut fx,
        &mut fy,
        None,
    )
    .energy
}
