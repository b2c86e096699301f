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
use crate::system::block_sum;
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
    /// The one-pass loop's forces of cross entries, by slot.
    pub cross: Vec<[f64; 2]>,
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
    if !separations {
        return one_pass(c, &mut buffers.cross, (fx, fy), None, pool).0;
    }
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

/// Forces without the contact geometry, in one pass over the pairs: each
/// block of particles adds a pair's force to both members where both are in
/// the block, and keeps it in a slot where the higher member lies in a later
/// block; a second, short pass adds those slots. For every particle the
/// order of the sum is fixed by the indices alone: its pairs with lower
/// members of its own block by rising i, then its own row by rising j, then
/// its pairs with lower members of earlier blocks by rising i.
fn one_pass(
    c: &Config,
    cross: &mut Vec<[f64; 2]>,
    (fx, fy): (&mut [f64], &mut [f64]),
    velocities: Option<Velocities>,
    pool: Option<&rayon::ThreadPool>,
) -> (Totals, f64) {
    let totals = pair_pass(c, cross, (fx, fy), pool);
    let sums = match velocities {
        Some(v) => {
            let items = v.vx.chunks_mut(BLOCK).zip(v.vy.chunks_mut(BLOCK)).collect();
            cross_pass(
                c.neighbors,
                cross,
                (fx, fy),
                items,
                pool,
                |_, fxb, fyb, (vxb, vyb)| velocities_of(v.inv_b, (fxb, fyb), (vxb, vyb)),
            )
        }
        None => {
            let items = vec![(); c.x.len().div_ceil(BLOCK)];
            cross_pass(c.neighbors, cross, (fx, fy), items, pool, |_, _, _, ()| 0.0)
        }
    };
    (totals, sums.into_iter().fold(0.0, |t, s| t + s))
}

/// `v = F / b` on one block; returns the block's sum of `v^2`.
#[inline(always)]
pub fn velocities_of(
    inv_b: f64,
    (fx, fy): (&[f64], &[f64]),
    (vx, vy): (&mut [f64], &mut [f64]),
) -> f64 {
    for (v, f) in vx.iter_mut().zip(fx) {
        *v = f * inv_b;
    }
    for (v, f) in vy.iter_mut().zip(fy) {
        *v = f * inv_b;
    }
    block_sum(0..vx.len(), |k| vx[k] * vx[k] + vy[k] * vy[k])
}

/// The first pass of the one-pass loop: every block's own pairs into `fx`,
/// `fy`, and the cross entries' forces into `cross`.
pub fn pair_pass(
    c: &Config,
    cross: &mut Vec<[f64; 2]>,
    (fx, fy): (&mut [f64], &mut [f64]),
    pool: Option<&rayon::ThreadPool>,
) -> Totals {
    let n = c.x.len();
    let nl = c.neighbors;
    let blocks = n.div_ceil(BLOCK);
    cross.resize(nl.cross_start[blocks] as usize, [0.0; 2]);
    let pool = pool.filter(|_| n > BLOCK);
    let mut slots = Vec::with_capacity(blocks);
    let mut rest = &mut cross[..];
    for b in 0..blocks {
        let len = (nl.cross_start[b + 1] - nl.cross_start[b]) as usize;
        let (head, tail) = std::mem::take(&mut rest).split_at_mut(len);
        slots.push(head);
        rest = tail;
    }
    let items: Vec<_> = fx
        .chunks_mut(BLOCK)
        .zip(fy.chunks_mut(BLOCK))
        .zip(slots)
        .collect();
    let (wide, widest) = (wide_vectors(), widest_vectors());
    let totals = run_blocks(pool, blocks, items, |b, (f, slots)| {
        let start = b * BLOCK;
        match (c.law, wide) {
            #[cfg(target_arch = "x86_64")]
            (ContactLaw::Harmonic, true) => {
                // SAFETY: `wide_vectors` found AVX2 on this CPU, and
                // `widest_vectors` AVX-512F where `widest`.
                unsafe { block_pairs_avx2::<HARMONIC>(c, start, f, slots, widest) }
            }
            #[cfg(target_arch = "x86_64")]
            (ContactLaw::Hertz, true) => {
                // SAFETY: as above.
                unsafe { block_pairs_avx2::<HERTZ>(c, start, f, slots, widest) }
            }
            (ContactLaw::Harmonic, _) => block_pairs::<HARMONIC>(c, start, f, slots, false),
            (ContactLaw::Hertz, _) => block_pairs::<HERTZ>(c, start, f, slots, false),
        }
    });
    totals.into_iter().fold(Totals::default(), Totals::add)
}

/// The second pass: adds the cross entries' forces to their higher members,
/// then runs `then` on each block's finished forces and its item (drag laws
/// finish their step there, in the same pass). Results in block order.
pub fn cross_pass<T: Send, R: Send>(
    nl: &Neighbors,
    cross: &[[f64; 2]],
    (fx, fy): (&mut [f64], &mut [f64]),
    items: Vec<T>,
    pool: Option<&rayon::ThreadPool>,
    then: impl Fn(usize, &mut [f64], &mut [f64], T) -> R + Sync + Send,
) -> Vec<R> {
    let n = fx.len();
    let pool = pool.filter(|_| n > BLOCK);
    let work: Vec<_> = fx
        .chunks_mut(BLOCK)
        .zip(fy.chunks_mut(BLOCK))
        .zip(items)
        .collect();
    run_blocks(pool, n.div_ceil(BLOCK), work, |b, ((fxb, fyb), item)| {
        let start = b * BLOCK;
        for &(j, slot) in nl.cross_into_block(b) {
            let [x, y] = cross[slot as usize];
            fxb[j as usize - start] -= x;
            fyb[j as usize - start] -= y;
        }
        then(b, fxb, fyb, item)
    })
}

/// True where the CPU has AVX2 (checked at run time: the build targets
/// baseline x86-64). The wide loop computes the same IEEE operations on the
/// same lanes as the baseline one (Rust never fuses a multiply and an add),
/// so both give the same bits.
fn wide_vectors() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// [`block_pairs`] compiled for AVX2.
///
/// # Safety
/// The CPU must have AVX2, and AVX-512F if `wide_search`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn block_pairs_avx2<const LAW: u8>(
    c: &Config,
    start: usize,
    f: (&mut [f64], &mut [f64]),
    slots: &mut [[f64; 2]],
    wide_search: bool,
) -> Totals {
    block_pairs::<LAW>(c, start, f, slots, wide_search)
}

/// Entries handled together by the one-pass loop: a chunk's scratch stays in
/// L1, and its contacts go through the contact law side by side.
const CHUNK: usize = 64;
/// Lanes of the contact-law loop and of its sums. Fixed, so that the sums
/// (energy, virial) do not depend on the vector width the CPU offers.
const LANES: usize = 4;

/// Room of the chunk scratch: the fewer than `LANES` contacts held over
/// from the last chunk, a chunk, and the wide search's whole-vector stores
/// past its end.
const CAP: usize = LANES + CHUNK + 8;

/// The touching pairs of one chunk of entries.
struct Touching {
    count: usize,
    entry: [u32; CAP],
    dx: [f64; CAP],
    dy: [f64; CAP],
    r2: [f64; CAP],
    reach: [f64; CAP],
    fx: [f64; CAP],
    fy: [f64; CAP],
}

/// Sums of the contact-law loop, one per lane.
#[derive(Default)]
struct LaneSums {
    energy: [f64; LANES],
    xx: [f64; LANES],
    xy: [f64; LANES],
    yy: [f64; LANES],
    max_overlap: [f64; LANES],
    contacts: u64,
}

impl LaneSums {
    fn totals(&self) -> Totals {
        let sum = |l: &[f64; LANES]| (l[0] + l[1]) + (l[2] + l[3]);
        Totals {
            energy: sum(&self.energy),
            virial_xx: sum(&self.xx),
            virial_xy: sum(&self.xy),
            virial_yy: sum(&self.yy),
            contacts: self.contacts,
            max_overlap: self.max_overlap.iter().copied().fold(0.0, f64::max),
        }
    }
}

/// The one-pass loop over the rows of the block `start..start + BLOCK`, a
/// chunk of entries at a time: find the touching pairs (no branch), apply
/// the contact law to all of them (no branch, vectorised), then add the
/// forces to both members in entry order.
#[inline(always)]
fn block_pairs<const LAW: u8>(
    c: &Config,
    start: usize,
    (fxb, fyb): (&mut [f64], &mut [f64]),
    slots: &mut [[f64; 2]],
    wide_search: bool,
) -> Totals {
    let nl = c.neighbors;
    let end = start + fxb.len();
    fxb.fill(0.0);
    fyb.fill(0.0);
    slots.fill([0.0; 2]);
    let slot0 = nl.cross_start[start / BLOCK] as usize;
    let (first, last) = (nl.offsets[start] as usize, nl.offsets[end] as usize);
    let (owner, list, cross_slot) = (&nl.owner[..], &nl.list[..], &nl.cross_slot[..]);
    let mut sums = LaneSums::default();
    let mut t = Touching {
        count: 0,
        entry: [0; CAP],
        dx: [0.0; CAP],
        dy: [0.0; CAP],
        r2: [0.0; CAP],
        reach: [0.0; CAP],
        fx: [0.0; CAP],
        fy: [0.0; CAP],
    };
    for from in (first..last).step_by(CHUNK) {
        let to = (from + CHUNK).min(last);
        match wide_search {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the caller found AVX-512F on this CPU.
            true => unsafe { find_touching_avx512(c, from, to, &mut t) },
            _ => find_touching(c, from, to, &mut t),
        }
        // Whole lanes only, but at the block's end: a contact's lane is its
        // place among the block's contacts, whatever the chunks (which
        // follow the list, and so the rebuilds).
        let ready = if to == last {
            t.count
        } else {
            t.count / LANES * LANES
        };
        contact_law::<LAW>(c.k, &mut t, ready, &mut sums);
        for m in 0..ready.min(CAP) {
            let e = t.entry[m] as usize;
            let i = owner[e] as usize - start;
            let j = list[e] as usize;
            let (gx, gy) = (t.fx[m], t.fy[m]);
            fxb[i] += gx;
            fyb[i] += gy;
            if j < end {
                fxb[j - start] -= gx;
                fyb[j - start] -= gy;
            } else {
                slots[cross_slot[e] as usize - slot0] = [gx, gy];
            }
        }
        t.hold_over(ready);
    }
    sums.totals()
}

/// True where the CPU has AVX-512F (and AVX2), for the contact search.
fn widest_vectors() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx512f") && std::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// [`find_touching`] eight entries at a time: gathered positions, the
/// minimum image in vectors, and the touching pairs compressed into place.
/// The same operations on the same values, so the same bits.
///
/// # Safety
/// The CPU must have AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn find_touching_avx512(c: &Config, from: usize, to: usize, t: &mut Touching) {
    use std::arch::x86_64::*;
    let nl = c.neighbors;
    assert!(to <= nl.list.len() && to - from <= CHUNK && t.count < LANES);
    let (x, y) = (c.x.as_ptr(), c.y.as_ptr());
    let mut m = t.count;
    for q in (from..to).step_by(8) {
        let len = (to - q).min(8);
        let lanes = ((1u16 << len) - 1) as __mmask8;
        let lanes16 = __mmask16::from(lanes);
        // SAFETY: the masked loads read entries q..q + len < to only; the
        // gathers read particle indices from the list, all below N.
        let (i, j, s) = unsafe {
            let i = _mm512_maskz_loadu_epi32(lanes16, nl.owner.as_ptr().add(q).cast());
            let j = _mm512_maskz_loadu_epi32(lanes16, nl.list.as_ptr().add(q).cast());
            let s = _mm512_maskz_loadu_pd(lanes, nl.reach.as_ptr().add(q));
            (_mm512_castsi512_si256(i), _mm512_castsi512_si256(j), s)
        };
        let zero = _mm512_setzero_pd();
        let (dx, dy) = unsafe {
            let xi = _mm512_mask_i32gather_pd::<8>(zero, lanes, i, x);
            let xj = _mm512_mask_i32gather_pd::<8>(zero, lanes, j, x);
            let yi = _mm512_mask_i32gather_pd::<8>(zero, lanes, i, y);
            let yj = _mm512_mask_i32gather_pd::<8>(zero, lanes, j, y);
            (_mm512_sub_pd(xj, xi), _mm512_sub_pd(yj, yi))
        };
        let (dx, dy) = unsafe { c.cell.minimum_image8(dx, dy) };
        let r2 = _mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy));
        let touching = lanes & _mm512_cmp_pd_mask::<_CMP_LT_OQ>(r2, _mm512_mul_pd(s, s));
        let entries = _mm512_add_epi32(
            _mm512_set1_epi32(q as i32),
            _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 0, 0, 0, 0, 0, 0, 0, 0),
        );
        // SAFETY: m < LANES + (q - from) <= LANES + CHUNK - 8, and the
        // arrays hold CAP = LANES + CHUNK + 8 for the whole-vector stores.
        unsafe {
            let e = _mm512_maskz_compress_epi32(__mmask16::from(touching), entries);
            _mm256_storeu_si256(
                t.entry.as_mut_ptr().add(m).cast(),
                _mm512_castsi512_si256(e),
            );
            for (v, out) in [
                (dx, t.dx.as_mut_ptr()),
                (dy, t.dy.as_mut_ptr()),
                (r2, t.r2.as_mut_ptr()),
                (s, t.reach.as_mut_ptr()),
            ] {
                _mm512_storeu_pd(out.add(m), _mm512_maskz_compress_pd(touching, v));
            }
        }
        m += touching.count_ones() as usize;
    }
    finish_touching(t, m);
}

/// The entries `from..to` whose pair touches, with their minimum-image
/// separations, in entry order.
#[inline(always)]
fn find_touching(c: &Config, from: usize, to: usize, t: &mut Touching) {
    let (x, y, cell, nl) = (c.x, c.y, c.cell, c.neighbors);
    let owner = &nl.owner[from..to];
    let list = &nl.list[from..to];
    let reach = &nl.reach[from..to];
    let mut m = t.count;
    for k in 0..to - from {
        let (i, j) = (owner[k] as usize, list[k] as usize);
        let (dx, dy, _) = cell.minimum_image(x[j] - x[i], y[j] - y[i]);
        let r2 = dx * dx + dy * dy;
        let s = reach[k];
        // Written always, kept only if the pair touches (m < LANES + k).
        let w = m.min(CAP - 1);
        t.entry[w] = (from + k) as u32;
        t.dx[w] = dx;
        t.dy[w] = dy;
        t.r2[w] = r2;
        t.reach[w] = s;
        m += usize::from(r2 < s * s);
    }
    finish_touching(t, m);
}

/// Records `m` touching pairs.
#[inline(always)]
fn finish_touching(t: &mut Touching, m: usize) {
    t.count = m;
}

impl Touching {
    /// Moves the pairs from `done` on to the front, for the next chunk.
    #[inline(always)]
    fn hold_over(&mut self, done: usize) {
        let keep = done..self.count;
        self.entry.copy_within(keep.clone(), 0);
        self.dx.copy_within(keep.clone(), 0);
        self.dy.copy_within(keep.clone(), 0);
        self.r2.copy_within(keep.clone(), 0);
        self.reach.copy_within(keep, 0);
        self.count -= done;
    }
}

/// The contact law on the first `ready` touching pairs, lane by lane
/// (padded to whole lanes with pairs at zero overlap: zero force, energy).
#[inline(always)]
fn contact_law<const LAW: u8>(k: f64, t: &mut Touching, ready: usize, sums: &mut LaneSums) {
    let law = match LAW {
        HARMONIC => ContactLaw::Harmonic,
        _ => ContactLaw::Hertz,
    };
    sums.contacts += ready as u64;
    let padded = (ready.div_ceil(LANES) * LANES).min(CAP);
    for m in ready..padded {
        t.dx[m] = 0.0;
        t.dy[m] = 0.0;
        t.r2[m] = 1.0;
        t.reach[m] = 1.0;
    }
    for q in (0..padded).step_by(LANES) {
        for l in 0..LANES {
            let m = q + l;
            let (dx, dy) = (t.dx[m], t.dy[m]);
            let (u, g, overlap) = law.pair(k, t.r2[m].sqrt(), t.reach[m]);
            let (gx, gy) = (g * dx, g * dy);
            t.fx[m] = gx;
            t.fy[m] = gy;
            sums.energy[l] += u;
            sums.xx[l] += gx * dx;
            sums.xy[l] += gx * dy;
            sums.yy[l] += gy * dy;
            if overlap > sums.max_overlap[l] {
                sums.max_overlap[l] = overlap;
            }
        }
    }
}

/// Mean drag's non-affine velocities `v = F / b`, made by the force loop's
/// last pass.
pub struct Velocities<'a> {
    pub inv_b: f64,
    pub vx: &'a mut [f64],
    pub vy: &'a mut [f64],
}

/// [`compute`] without the contact geometry, also setting `v.vx`, `v.vy` to
/// `F / b`; returns the totals and the sum of `v^2` (in the order of
/// [`crate::system::ordered_sum`]).
pub fn compute_with_velocities(
    c: &Config,
    buffers: &mut PairBuffers,
    (fx, fy): (&mut [f64], &mut [f64]),
    v: Velocities,
    pool: Option<&rayon::ThreadPool>,
) -> (Totals, f64) {
    one_pass(c, &mut buffers.cross, (fx, fy), Some(v), pool)
}

/// Runs `work` on every block (in parallel with a pool) and returns the
/// results in block order.
pub fn run_blocks<T: Send, R: Send>(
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::packing::{bidisperse_radii, random_system, side_for};
    use crate::system::{Model, System};

    /// A random (unrelaxed, so strongly overlapping) packing of three and a
    /// bit blocks in a sheared cell, with its list built.
    fn sheared_system() -> System {
        let radii = bidisperse_radii(3 * BLOCK + 77, 0.5, 0.7, 0.5);
        let model = Model {
            law: ContactLaw::Harmonic,
            k: 1.0,
            b: 1.0,
            skin: 0.3,
        };
        let l = side_for(&radii, 0.9);
        let mut sys = random_system(radii, l, 11, model);
        sys.cell.set_strain(0.37);
        sys.wrap_all();
        sys.refresh_neighbors();
        sys
    }

    #[test]
    fn every_vector_width_gives_the_same_bits() {
        let sys = sheared_system();
        for law in [ContactLaw::Harmonic, ContactLaw::Hertz] {
            let c = Config {
                law,
                ..sys.config()
            };
            let nl = c.neighbors;
            let n = c.x.len();
            let run = |variant: u8| {
                let mut fx = vec![0.0; n];
                let mut fy = vec![0.0; n];
                let mut slots = vec![[0.0; 2]; nl.cross_start[n.div_ceil(BLOCK)] as usize];
                let mut totals = Vec::new();
                for (b, ((fxb, fyb), _)) in fx
                    .chunks_mut(BLOCK)
                    .zip(fy.chunks_mut(BLOCK))
                    .zip(0..)
                    .enumerate()
                {
                    let r = nl.cross_start[b] as usize..nl.cross_start[b + 1] as usize;
                    let s = &mut slots[r];
                    let start = b * BLOCK;
                    let t = match (variant, law) {
                        (0, ContactLaw::Harmonic) => {
                            block_pairs::<HARMONIC>(&c, start, (fxb, fyb), s, false)
                        }
                        (0, ContactLaw::Hertz) => {
                            block_pairs::<HERTZ>(&c, start, (fxb, fyb), s, false)
                        }
                        #[cfg(target_arch = "x86_64")]
                        (w, ContactLaw::Harmonic) => unsafe {
                            block_pairs_avx2::<HARMONIC>(&c, start, (fxb, fyb), s, w == 2)
                        },
                        #[cfg(target_arch = "x86_64")]
                        (w, ContactLaw::Hertz) => unsafe {
                            block_pairs_avx2::<HERTZ>(&c, start, (fxb, fyb), s, w == 2)
                        },
                        #[cfg(not(target_arch = "x86_64"))]
                        _ => unreachable!(),
                    };
                    totals.push(t);
                }
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<u64>>();
                let slot_bits: Vec<[u64; 2]> = slots
                    .iter()
                    .map(|[a, b]| [a.to_bits(), b.to_bits()])
                    .collect();
                (bits(&fx), bits(&fy), slot_bits, format!("{totals:?}"))
            };
            let baseline = run(0);
            assert!(baseline.2.len() > 10, "too few cross entries to test");
            let mut variants = Vec::new();
            if wide_vectors() {
                variants.push(1);
            }
            if widest_vectors() {
                variants.push(2);
            }
            if variants.is_empty() {
                eprintln!("this CPU has no AVX2: only the baseline loop was run");
            }
            for v in variants {
                assert!(
                    run(v) == baseline,
                    "{law:?}: variant {v} differs from the baseline"
                );
            }
        }
    }

    #[test]
    fn forces_and_sums_do_not_depend_on_the_list() {
        // A larger skin lists more pairs that do not touch, which moves
        // every chunk boundary: the resumed run's list differs like that.
        let sys = sheared_system();
        let mut wide = sys.clone();
        wide.neighbors = Neighbors::new(0.9);
        wide.refresh_neighbors();
        assert!(wide.neighbors.list.len() > sys.neighbors.list.len() + 100);
        let (mut a, mut b) = (sys.clone(), wide);
        let (ta, tb) = (a.forces(), b.forces());
        assert_eq!(format!("{ta:?}"), format!("{tb:?}"));
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert!(bits(&a.fx) == bits(&b.fx) && bits(&a.fy) == bits(&b.fy));
    }

    #[test]
    fn one_pass_equals_the_two_pass_forces_and_obeys_newton() {
        let mut sys = sheared_system();
        let n = sys.n();
        let one = sys.forces_with(false);
        let (fx1, fy1) = (sys.fx.clone(), sys.fy.clone());
        let two = sys.forces_with(true);
        let scale = fx1.iter().map(|f| f.abs()).fold(0.0, f64::max);
        for i in 0..n {
            assert!((fx1[i] - sys.fx[i]).abs() <= 1e-13 * scale, "fx[{i}]");
            assert!((fy1[i] - sys.fy[i]).abs() <= 1e-13 * scale, "fy[{i}]");
        }
        assert_eq!(one.contacts, two.contacts);
        assert!((one.energy - two.energy).abs() <= 1e-12 * two.energy);
        assert!((one.virial_xy - two.virial_xy).abs() <= 1e-12 * two.virial_xx.abs());
        // Newton's third law: the forces sum to zero.
        let (sx, sy): (f64, f64) = (fx1.iter().sum(), fy1.iter().sum());
        assert!(sx.abs() < 1e-10 * scale * n as f64 && sy.abs() < 1e-10 * scale * n as f64);
    }
}
