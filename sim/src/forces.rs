//! Elastic forces, energy and virial stress over the Verlet list.
//!
//! Mean drag uses the one-pass loop ([`pair_pass`] then [`cross_pass`]): each
//! block of [`BLOCK`] particles finds its touching pairs, applies the contact
//! law to them side by side and adds each force to both members, keeping the
//! pairs whose higher member lies in a later block in slots that the short
//! second pass adds. Pair drag, which needs the contact geometry too, uses
//! the two-pass loop: per-entry forces, then a gather by the transposed
//! index. Both split into fixed blocks with no shared writes, and every sum
//! has an order fixed by the particle indices, so the result is the same bit
//! for bit on any number of threads and whatever else the list holds.

use crate::contacts::ContactLaw;
use crate::lees_edwards::Cell;
use crate::neighbors::Neighbors;
use crate::system::block_sum;
use crate::team::Team;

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
    /// The one-pass loop's scratch, block after block
    /// ([`Neighbors::scratch`]): the forces from higher members, then minus
    /// the force on the lower member of each cross entry.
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
    team: Option<&Team>,
) -> Totals {
    if !separations {
        return one_pass(c, &mut buffers.cross, (fx, fy), None, team).0;
    }
    let n = c.x.len();
    let nl = c.neighbors;
    let entries = nl.list.len();
    buffers.force.resize(entries, [0.0; 2]);
    if separations {
        buffers.separation.resize(entries, [f64::NAN; 2]);
    }
    let team = team.filter(|_| n > BLOCK);
    // Pass 1: pairs, by blocks of lower members.
    let totals = {
        let force = split_by_blocks(nl, &mut buffers.force, n);
        let totals: Vec<Totals> = if separations {
            let sep = split_by_blocks(nl, &mut buffers.separation, n);
            run_blocks(
                team,
                force.into_iter().zip(sep).collect(),
                |b, (f, s)| match c.law {
                    ContactLaw::Harmonic => pairs::<true, HARMONIC>(c, b * BLOCK, f, s),
                    ContactLaw::Hertz => pairs::<true, HERTZ>(c, b * BLOCK, f, s),
                },
            )
        } else {
            run_blocks(team, force, |b, f| match c.law {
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
    if team.is_none() {
        // On one thread, a pass over the entries that adds each force to
        // both members adds them to every particle in the gather's order
        // (its lower partners by rising i, then its higher ones by rising
        // j), so the same bits, without the transposed index's indirection.
        fx.fill(0.0);
        fy.fill(0.0);
        for (e, &[x, y]) in force.iter().enumerate() {
            let (i, j) = (nl.owner[e] as usize, nl.list[e] as usize);
            fx[i] += x;
            fy[i] += y;
            fx[j] -= x;
            fy[j] -= y;
        }
        return totals;
    }
    let items = fx.chunks_mut(BLOCK).zip(fy.chunks_mut(BLOCK)).collect();
    run_blocks(team, items, |b, (fxb, fyb)| gather(b * BLOCK, fxb, fyb));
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
    team: Option<&Team>,
) -> (Totals, f64) {
    let totals = pair_pass(c, cross, (fx, fy), team);
    let sums = match velocities {
        Some(v) => {
            let items = v.vx.chunks_mut(BLOCK).zip(v.vy.chunks_mut(BLOCK)).collect();
            cross_pass(
                c.neighbors,
                cross,
                (fx, fy),
                items,
                team,
                |_, fxb, fyb, (vxb, vyb)| velocities_of(v.inv_b, (fxb, fyb), (vxb, vyb)),
            )
        }
        None => {
            let items = vec![(); c.x.len().div_ceil(BLOCK)];
            cross_pass(c.neighbors, cross, (fx, fy), items, team, |_, _, _, ()| 0.0)
        }
    };
    (totals, sums.into_iter().fold(0.0, |t, s| t + s))
}

/// `v = F / b` on one block; returns the block's sum of `v^2`.
#[inline(always)]
pub fn velocities_of(inv_b: f64, f: (&[f64], &[f64]), v: (&mut [f64], &mut [f64])) -> f64 {
    match Width::of_this_cpu() {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Width::of_this_cpu` found AVX2.
        Width::Avx2 | Width::Avx512 => unsafe { velocities_avx2(inv_b, f, v) },
        _ => velocities_in(inv_b, f, v),
    }
}

/// [`velocities_in`] compiled for AVX2 (the same operations, the same bits).
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn velocities_avx2(inv_b: f64, f: (&[f64], &[f64]), v: (&mut [f64], &mut [f64])) -> f64 {
    velocities_in(inv_b, f, v)
}

#[inline(always)]
fn velocities_in(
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
    team: Option<&Team>,
) -> Totals {
    let n = c.x.len();
    let nl = c.neighbors;
    let blocks = n.div_ceil(BLOCK);
    cross.resize(nl.scratch(blocks - 1).end, [0.0; 2]);
    let team = team.filter(|_| n > BLOCK);
    let mut slots = Vec::with_capacity(blocks);
    let mut rest = &mut cross[..];
    for b in 0..blocks {
        let (head, tail) = std::mem::take(&mut rest).split_at_mut(nl.scratch(b).len());
        slots.push(head);
        rest = tail;
    }
    let items: Vec<_> = fx
        .chunks_mut(BLOCK)
        .zip(fy.chunks_mut(BLOCK))
        .zip(slots)
        .collect();
    let width = Width::of_this_cpu();
    let totals = run_blocks(team, items, |b, (f, slots)| {
        let start = b * BLOCK;
        match (c.law, width) {
            #[cfg(target_arch = "x86_64")]
            (ContactLaw::Harmonic, Width::Avx2 | Width::Avx512) => {
                // SAFETY: `Width::of_this_cpu` found AVX2 (and AVX-512F for
                // `Width::Avx512`) on this CPU.
                unsafe { block_pairs_avx2::<HARMONIC>(c, start, f, slots, width) }
            }
            #[cfg(target_arch = "x86_64")]
            (ContactLaw::Hertz, Width::Avx2 | Width::Avx512) => {
                // SAFETY: as above.
                unsafe { block_pairs_avx2::<HERTZ>(c, start, f, slots, width) }
            }
            (ContactLaw::Harmonic, _) => block_pairs::<HARMONIC>(c, start, f, slots, width),
            (ContactLaw::Hertz, _) => block_pairs::<HERTZ>(c, start, f, slots, width),
        }
    });
    totals.into_iter().fold(Totals::default(), Totals::add)
}

/// The second pass: adds the cross entries' slots (minus the force on the
/// lower member) to their higher members,
/// then runs `then` on each block's finished forces and its item (drag laws
/// finish their step there, in the same pass). Results in block order.
pub fn cross_pass<T: Send, R: Send>(
    nl: &Neighbors,
    cross: &[[f64; 2]],
    (fx, fy): (&mut [f64], &mut [f64]),
    items: Vec<T>,
    team: Option<&Team>,
    then: impl Fn(usize, &mut [f64], &mut [f64], T) -> R + Sync + Send,
) -> Vec<R> {
    let n = fx.len();
    let team = team.filter(|_| n > BLOCK);
    let work: Vec<_> = fx
        .chunks_mut(BLOCK)
        .zip(fy.chunks_mut(BLOCK))
        .zip(items)
        .collect();
    run_blocks(team, work, |b, ((fxb, fyb), item)| {
        let start = b * BLOCK;
        for &(j, place) in nl.cross_into_block(b) {
            let [x, y] = cross[place as usize];
            fxb[j as usize - start] += x;
            fyb[j as usize - start] += y;
        }
        then(b, fxb, fyb, item)
    })
}

/// [`block_pairs`] compiled for AVX2.
///
/// # Safety
/// The CPU must have what `width` names.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn block_pairs_avx2<const LAW: u8>(
    c: &Config,
    start: usize,
    f: (&mut [f64], &mut [f64]),
    slots: &mut [[f64; 2]],
    width: Width,
) -> Totals {
    block_pairs::<LAW>(c, start, f, slots, width)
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
    /// The lower member, counted from the block's first particle.
    row: [u32; CAP],
    /// [`Neighbors::target`].
    target: [u32; CAP],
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
///
/// A particle's force is the sum of its pairs with lower members of the
/// block (by rising i, scattered into `scratch`) plus the sum of its own
/// row (by rising j, kept in registers while the row lasts), added at the
/// end: a fixed order, whatever the list holds besides the touching pairs.
/// `scratch` is the block's part of the buffer ([`Neighbors::scratch`]);
/// its cross slots end up holding minus the force on the lower member.
#[inline(always)]
fn block_pairs<const LAW: u8>(
    c: &Config,
    start: usize,
    (fxb, fyb): (&mut [f64], &mut [f64]),
    scratch: &mut [[f64; 2]],
    width: Width,
) -> Totals {
    let nl = c.neighbors;
    let end = start + fxb.len();
    scratch.fill([0.0; 2]);
    let (first, last) = (nl.offsets[start] as usize, nl.offsets[end] as usize);
    let mut sums = LaneSums::default();
    let mut t = Touching {
        count: 0,
        row: [0; CAP],
        target: [0; CAP],
        dx: [0.0; CAP],
        dy: [0.0; CAP],
        r2: [0.0; CAP],
        reach: [0.0; CAP],
        fx: [0.0; CAP],
        fy: [0.0; CAP],
    };
    let mut rows = Rows {
        done: [[0.0; 2]; BLOCK],
        row: u32::MAX,
        sum: [0.0; 2],
    };
    for from in (first..last).step_by(CHUNK) {
        let to = (from + CHUNK).min(last);
        match width {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Width::Avx512` is only made where the CPU has it.
            Width::Avx512 => unsafe { find_touching_avx512(c, start, from, to, &mut t) },
            _ => find_touching(c, start, from, to, &mut t),
        }
        // Whole lanes only, but at the block's end: a contact's lane is its
        // place among the block's contacts, whatever the chunks (which
        // follow the list, and so the rebuilds).
        let ready = if to == last {
            t.count
        } else {
            t.count / LANES * LANES
        };
        match (LAW, width) {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Width::Avx2` and `Width::Avx512` are only made where
            // the CPU has AVX2.
            (HARMONIC, Width::Avx2 | Width::Avx512) => unsafe {
                harmonic_avx2(c.k, &mut t, ready, &mut sums)
            },
            _ => contact_law::<LAW>(c.k, &mut t, ready, &mut sums),
        }
        scatter(&t, ready, scratch, &mut rows);
        t.hold_over(ready);
    }
    for (k, (fx, fy)) in fxb.iter_mut().zip(fyb.iter_mut()).enumerate() {
        *fx = scratch[k][0] + rows.done[k][0];
        *fy = scratch[k][1] + rows.done[k][1];
    }
    debug_assert!(end - start <= BLOCK);
    sums.totals()
}

/// The instruction sets the step's loops may use (the force loop here, the
/// move in [`crate::drag`]), found at run time (the build targets baseline
/// x86-64). Every width computes the same IEEE operations
/// on the same values in the same order (Rust never fuses a multiply and an
/// add), so all give the same bits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum Width {
    Baseline,
    /// AVX2 for the contact law, `v = F / b` and the move.
    Avx2,
    /// AVX-512F for the contact search as well.
    Avx512,
}

impl Width {
    pub(crate) fn of_this_cpu() -> Width {
        #[cfg(target_arch = "x86_64")]
        {
            if !std::is_x86_feature_detected!("avx2") {
                Width::Baseline
            } else if std::is_x86_feature_detected!("avx512f") {
                Width::Avx512
            } else {
                Width::Avx2
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            Width::Baseline
        }
    }
}

/// Each row's running sum, while the row lasts, and the finished ones.
struct Rows {
    done: [[f64; 2]; BLOCK],
    row: u32,
    sum: [f64; 2],
}

/// Adds the first `ready` contacts' forces: to the lower member's row sum,
/// and from the higher member's place in `scratch` (its force, or its cross
/// slot). No branch on the data: a row's sum is stored after each of its
/// contacts (the last store holds it all).
#[inline(always)]
fn scatter(t: &Touching, ready: usize, scratch: &mut [[f64; 2]], rows: &mut Rows) {
    let (mut row, [mut sx, mut sy]) = (rows.row, rows.sum);
    for m in 0..ready.min(CAP) {
        let (i, at) = (t.row[m], t.target[m] as usize);
        let (gx, gy) = (t.fx[m], t.fy[m]);
        // The running sum where the row goes on, else +0 (a bit mask, not a
        // branch: rows end at random).
        let keep = u64::from(i == row).wrapping_neg();
        sx = f64::from_bits(sx.to_bits() & keep) + gx;
        sy = f64::from_bits(sy.to_bits() & keep) + gy;
        row = i;
        rows.done[i as usize] = [sx, sy];
        let f = &mut scratch[at];
        f[0] -= gx;
        f[1] -= gy;
    }
    rows.row = row;
    rows.sum = [sx, sy];
}

/// [`find_touching`] eight entries at a time: gathered positions, the
/// minimum image in vectors, and the touching pairs compressed into place.
/// The same operations on the same values, so the same bits.
///
/// # Safety
/// The CPU must have AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn find_touching_avx512(c: &Config, start: usize, from: usize, to: usize, t: &mut Touching) {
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
        let (i, j, s, target) = unsafe {
            let i = _mm512_maskz_loadu_epi32(lanes16, nl.owner.as_ptr().add(q).cast());
            let j = _mm512_maskz_loadu_epi32(lanes16, nl.list.as_ptr().add(q).cast());
            let s = _mm512_maskz_loadu_pd(lanes, nl.reach.as_ptr().add(q));
            let target = _mm512_maskz_loadu_epi32(lanes16, nl.target.as_ptr().add(q).cast());
            (
                _mm512_castsi512_si256(i),
                _mm512_castsi512_si256(j),
                s,
                target,
            )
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
        let row = _mm512_sub_epi32(_mm512_castsi256_si512(i), _mm512_set1_epi32(start as i32));
        // SAFETY: m < LANES + (q - from) <= LANES + CHUNK - 8, and the
        // arrays hold CAP = LANES + CHUNK + 8 for the whole-vector stores.
        unsafe {
            let touching16 = __mmask16::from(touching);
            for (v, out) in [(row, t.row.as_mut_ptr()), (target, t.target.as_mut_ptr())] {
                let v = _mm512_maskz_compress_epi32(touching16, v);
                _mm256_storeu_si256(out.add(m).cast(), _mm512_castsi512_si256(v));
            }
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
fn find_touching(c: &Config, start: usize, from: usize, to: usize, t: &mut Touching) {
    let (x, y, cell, nl) = (c.x, c.y, c.cell, c.neighbors);
    let owner = &nl.owner[from..to];
    let list = &nl.list[from..to];
    let reach = &nl.reach[from..to];
    let target = &nl.target[from..to];
    let mut m = t.count;
    for k in 0..to - from {
        let (i, j) = (owner[k] as usize, list[k] as usize);
        let (dx, dy, _) = cell.minimum_image(x[j] - x[i], y[j] - y[i]);
        let r2 = dx * dx + dy * dy;
        let s = reach[k];
        // Written always, kept only if the pair touches (m < LANES + k).
        let w = m.min(CAP - 1);
        t.row[w] = (i - start) as u32;
        t.target[w] = target[k];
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
        // Fewer than LANES are left (none at a block's end, where `done` is
        // the count): a fixed copy of LANES, no call to memmove.
        debug_assert!(self.count - done < LANES || self.count == done);
        let from = done.min(CAP - LANES);
        for k in 0..LANES {
            self.row[k] = self.row[from + k];
            self.target[k] = self.target[from + k];
            self.dx[k] = self.dx[from + k];
            self.dy[k] = self.dy[from + k];
            self.r2[k] = self.r2[from + k];
            self.reach[k] = self.reach[from + k];
        }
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
    let padded = pad_to_lanes(t, ready, sums);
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

/// Counts the `ready` contacts and pads them to whole lanes with pairs at
/// zero overlap; returns the padded count.
#[inline(always)]
fn pad_to_lanes(t: &mut Touching, ready: usize, sums: &mut LaneSums) -> usize {
    sums.contacts += ready as u64;
    let padded = (ready.div_ceil(LANES) * LANES).min(CAP);
    for m in ready..padded {
        t.dx[m] = 0.0;
        t.dy[m] = 0.0;
        t.r2[m] = 1.0;
        t.reach[m] = 1.0;
    }
    padded
}

/// [`contact_law`] for the harmonic law in AVX2 vectors of `LANES`: the
/// operations of [`ContactLaw::pair`], in its order, on four pairs at once.
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn harmonic_avx2(k: f64, t: &mut Touching, ready: usize, sums: &mut LaneSums) {
    use std::arch::x86_64::*;
    const _: () = assert!(LANES == 4);
    let padded = pad_to_lanes(t, ready, sums);
    let (one, kk, k2) = (
        _mm256_set1_pd(1.0),
        _mm256_set1_pd(k),
        _mm256_set1_pd(-2.0 * k),
    );
    // SAFETY (all loads and stores): q + LANES <= padded <= CAP.
    unsafe {
        let load = |a: &[f64; CAP], q: usize| _mm256_loadu_pd(a.as_ptr().add(q));
        let mut energy = _mm256_loadu_pd(sums.energy.as_ptr());
        let mut xx = _mm256_loadu_pd(sums.xx.as_ptr());
        let mut xy = _mm256_loadu_pd(sums.xy.as_ptr());
        let mut yy = _mm256_loadu_pd(sums.yy.as_ptr());
        let mut most = _mm256_loadu_pd(sums.max_overlap.as_ptr());
        for q in (0..padded).step_by(LANES) {
            let (dx, dy) = (load(&t.dx, q), load(&t.dy, q));
            let (r2, s) = (load(&t.r2, q), load(&t.reach, q));
            let d = _mm256_sqrt_pd(r2);
            let inv = _mm256_div_pd(one, _mm256_mul_pd(s, d));
            let overlap = _mm256_sub_pd(one, _mm256_mul_pd(_mm256_mul_pd(d, d), inv));
            let u = _mm256_mul_pd(_mm256_mul_pd(kk, overlap), overlap);
            let g = _mm256_mul_pd(_mm256_mul_pd(k2, overlap), inv);
            let (gx, gy) = (_mm256_mul_pd(g, dx), _mm256_mul_pd(g, dy));
            _mm256_storeu_pd(t.fx.as_mut_ptr().add(q), gx);
            _mm256_storeu_pd(t.fy.as_mut_ptr().add(q), gy);
            energy = _mm256_add_pd(energy, u);
            xx = _mm256_add_pd(xx, _mm256_mul_pd(gx, dx));
            xy = _mm256_add_pd(xy, _mm256_mul_pd(gx, dy));
            yy = _mm256_add_pd(yy, _mm256_mul_pd(gy, dy));
            // `if overlap > most { most = overlap }`, lane by lane.
            most = _mm256_max_pd(overlap, most);
        }
        _mm256_storeu_pd(sums.energy.as_mut_ptr(), energy);
        _mm256_storeu_pd(sums.xx.as_mut_ptr(), xx);
        _mm256_storeu_pd(sums.xy.as_mut_ptr(), xy);
        _mm256_storeu_pd(sums.yy.as_mut_ptr(), yy);
        _mm256_storeu_pd(sums.max_overlap.as_mut_ptr(), most);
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
    team: Option<&Team>,
) -> (Totals, f64) {
    one_pass(c, &mut buffers.cross, (fx, fy), Some(v), team)
}

/// Runs `work` on every block (in parallel with a team) and returns the
/// results in block order.
pub fn run_blocks<T: Send, R: Send>(
    team: Option<&Team>,
    items: Vec<T>,
    work: impl Fn(usize, T) -> R + Sync + Send,
) -> Vec<R> {
    match team {
        Some(team) => team.run_blocks(items, work),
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
            let run = |variant: Width| {
                let mut fx = vec![0.0; n];
                let mut fy = vec![0.0; n];
                let mut slots = vec![[0.0; 2]; nl.scratch(n.div_ceil(BLOCK) - 1).end];
                let mut totals = Vec::new();
                for (b, ((fxb, fyb), _)) in fx
                    .chunks_mut(BLOCK)
                    .zip(fy.chunks_mut(BLOCK))
                    .zip(0..)
                    .enumerate()
                {
                    let s = &mut slots[nl.scratch(b)];
                    let start = b * BLOCK;
                    let t = match (variant, law) {
                        (Width::Baseline, ContactLaw::Harmonic) => {
                            block_pairs::<HARMONIC>(&c, start, (fxb, fyb), s, Width::Baseline)
                        }
                        (Width::Baseline, ContactLaw::Hertz) => {
                            block_pairs::<HERTZ>(&c, start, (fxb, fyb), s, Width::Baseline)
                        }
                        #[cfg(target_arch = "x86_64")]
                        (w, ContactLaw::Harmonic) => unsafe {
                            block_pairs_avx2::<HARMONIC>(&c, start, (fxb, fyb), s, w)
                        },
                        #[cfg(target_arch = "x86_64")]
                        (w, ContactLaw::Hertz) => unsafe {
                            block_pairs_avx2::<HERTZ>(&c, start, (fxb, fyb), s, w)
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
            let baseline = run(Width::Baseline);
            let cross = nl.cross_start[n.div_ceil(BLOCK)];
            assert!(cross > 10, "too few cross entries to test");
            let variants: Vec<Width> = [Width::Avx2, Width::Avx512]
                .into_iter()
                .filter(|&w| w <= Width::of_this_cpu())
                .collect();
            if variants.is_empty() {
                eprintln!("this CPU has no AVX2: only the baseline loop was run");
            }
            for v in variants {
                assert!(
                    run(v) == baseline,
                    "{law:?}: {v:?} differs from the baseline"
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
