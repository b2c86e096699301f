//! Elastic forces, energy and virial stress over the Verlet list.
//!
//! Each particle sums the forces of its own (index-sorted) neighbours, so the
//! work splits over particles with no shared writes, and the result is the
//! same bit for bit on any number of threads. Scalar totals are summed per
//! fixed block of particles and the blocks in order, for the same reason.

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
    pub radius: &'a [f64],
    pub law: ContactLaw,
    pub k: f64,
    pub neighbors: &'a Neighbors,
}

/// Per-neighbour-slot contact geometry, for pair drag: the minimum-image
/// separation `(dx, dy)` where the pair overlaps, NaN elsewhere.
pub type ContactSlots = [[f64; 2]];

/// Computes the force on every particle into `fx`, `fy`, and returns the
/// totals. `slots` (one entry per neighbour-list entry) receives the contact
/// geometry when given.
pub fn compute(
    c: &Config,
    fx: &mut [f64],
    fy: &mut [f64],
    mut slots: Option<&mut ContactSlots>,
    pool: Option<&rayon::ThreadPool>,
) -> Totals {
    let n = c.x.len();
    let run_block =
        |start: usize, fx: &mut [f64], fy: &mut [f64], slots: Option<&mut ContactSlots>| {
            block(c, start, fx, fy, slots)
        };
    let Some(pool) = pool.filter(|_| n > BLOCK) else {
        let mut total = Totals::default();
        for (b, (fxb, fyb)) in fx.chunks_mut(BLOCK).zip(fy.chunks_mut(BLOCK)).enumerate() {
            let start = b * BLOCK;
            let s = slots
                .as_deref_mut()
                .map(|s| slot_range(c.neighbors, s, start, fxb.len()));
            total = total.add(run_block(start, fxb, fyb, s));
        }
        return total;
    };
    let slot_chunks: Vec<Option<&mut ContactSlots>> = match slots {
        Some(s) => split_slots(c.neighbors, s, n),
        None => (0..n.div_ceil(BLOCK)).map(|_| None).collect(),
    };
    let partial: Vec<Totals> = pool.install(|| {
        fx.par_chunks_mut(BLOCK)
            .zip(fy.par_chunks_mut(BLOCK))
            .zip(slot_chunks)
            .enumerate()
            .map(|(b, ((fxb, fyb), s))| run_block(b * BLOCK, fxb, fyb, s))
            .collect()
    });
    partial.into_iter().fold(Totals::default(), Totals::add)
}

fn slot_range<'s>(
    nl: &Neighbors,
    s: &'s mut ContactSlots,
    start: usize,
    len: usize,
) -> &'s mut ContactSlots {
    let a = nl.offsets[start] as usize;
    let b = nl.offsets[start + len] as usize;
    &mut s[a..b]
}

fn split_slots<'s>(
    nl: &Neighbors,
    mut s: &'s mut ContactSlots,
    n: usize,
) -> Vec<Option<&'s mut ContactSlots>> {
    let mut out = Vec::with_capacity(n.div_ceil(BLOCK));
    let mut consumed = 0usize;
    for start in (0..n).step_by(BLOCK) {
        let end = nl.offsets[(start + BLOCK).min(n)] as usize;
        let (head, tail) = std::mem::take(&mut s).split_at_mut(end - consumed);
        out.push(Some(head));
        s = tail;
        consumed = end;
    }
    out
}

#[inline(always)]
fn block(
    c: &Config,
    start: usize,
    fx: &mut [f64],
    fy: &mut [f64],
    mut slots: Option<&mut ContactSlots>,
) -> Totals {
    let (x, y, radius) = (c.x, c.y, c.radius);
    let cell = c.cell;
    let nl = c.neighbors;
    let slot0 = nl.offsets[start] as usize;
    let mut t = Totals::default();
    for (local, (fxi, fyi)) in fx.iter_mut().zip(fy.iter_mut()).enumerate() {
        let i = start + local;
        let (xi, yi, ri) = (x[i], y[i], radius[i]);
        let (mut sx, mut sy) = (0.0, 0.0);
        let first = nl.offsets[i] as usize;
        for (slot, &j) in nl.of(i).iter().enumerate() {
            let j = j as usize;
            let (dx, dy, _) = cell.minimum_image(x[j] - xi, y[j] - yi);
            let s = ri + radius[j];
            let r2 = dx * dx + dy * dy;
            let in_contact = r2 < s * s;
            if let Some(sl) = slots.as_deref_mut() {
                sl[first + slot - slot0] = if in_contact { [dx, dy] } else { [f64::NAN; 2] };
            }
            if !in_contact {
                continue;
            }
            let d = r2.sqrt();
            let (u, g) = c.law.pair(c.k, d, s);
            sx += g * dx;
            sy += g * dy;
            if j > i {
                t.energy += u;
                // f_ij (force on i from j) times r_ij = r_j - r_i.
                t.virial_xx += g * dx * dx;
                t.virial_xy += g * dx * dy;
                t.virial_yy += g * dy * dy;
                t.contacts += 1;
                t.max_overlap = t.max_overlap.max(1.0 - d / s);
            }
        }
        *fxi = sx;
        *fyi = sy;
    }
    t
}

/// Potential energy alone (for finite-difference checks and minimisers).
pub fn energy(c: &Config) -> f64 {
    let n = c.x.len();
    let mut fx = vec![0.0; n];
    let mut fy = vec![0.0; n];
    compute(c, &mut fx, &mut fy, None, None).energy
}
