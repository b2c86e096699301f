//! The one-pass loop's work on one block of rows, a chunk of entries at a
//! time: find the touching pairs without a branch (AVX-512 or AVX2 where
//! the CPU has it), apply the contact law to all of them side by side (AVX2 for
//! the harmonic law), then add each force to both members in entry order.

use super::{BLOCK, Config, HARMONIC, Totals, Width};
use crate::contacts::ContactLaw;

/// [`block_pairs`] compiled for AVX2.
///
/// # Safety
/// The CPU must have what `width` names.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(super) unsafe fn block_pairs_avx2<const LAW: u8>(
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
pub(super) fn block_pairs<const LAW: u8>(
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
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Width::Avx2` is only made where the CPU has it.
            Width::Avx2 => unsafe { find_touching_avx2(c, start, from, to, &mut t) },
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

/// For each 4-bit mask of touching lanes, the 32-bit lanes that pack the
/// touching ones of four 64-bit lanes to the front (AVX2 has no compress).
const PACK_F64: [[u32; 8]; 16] = pack_table(2);
/// The same for four 32-bit lanes (the row and the target).
const PACK_U32: [[u32; 8]; 16] = pack_table(1);

const fn pack_table(words: u32) -> [[u32; 8]; 16] {
    let mut table = [[0u32; 8]; 16];
    let mut mask = 0;
    while mask < 16 {
        let (mut lane, mut at) = (0, 0);
        while lane < 4 {
            if mask & (1 << lane) != 0 {
                let mut w = 0;
                while w < words {
                    table[mask][at] = lane as u32 * words + w;
                    at += 1;
                    w += 1;
                }
            }
            lane += 1;
        }
        mask += 1;
    }
    table
}

/// [`find_touching`] four entries at a time under AVX2: gathered
/// positions, the minimum image in vectors, and the touching pairs packed
/// to the front by a permutation from [`PACK_F64`], [`PACK_U32`]; the last
/// entries of the chunk one by one. The same operations on the same values,
/// so the same bits.
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn find_touching_avx2(c: &Config, start: usize, from: usize, to: usize, t: &mut Touching) {
    use std::arch::x86_64::*;
    let nl = c.neighbors;
    assert!(to <= nl.list.len() && to - from <= CHUNK && t.count < LANES);
    let (x, y) = (c.x.as_ptr(), c.y.as_ptr());
    let whole = from + (to - from) / 4 * 4;
    let mut m = t.count;
    for q in (from..whole).step_by(4) {
        // SAFETY: the loads read entries q..q + 4 <= to only; the gathers
        // read particle indices from the list, all below N.
        let (i, j, s, target) = unsafe {
            (
                _mm_loadu_si128(nl.owner.as_ptr().add(q).cast()),
                _mm_loadu_si128(nl.list.as_ptr().add(q).cast()),
                _mm256_loadu_pd(nl.reach.as_ptr().add(q)),
                _mm_loadu_si128(nl.target.as_ptr().add(q).cast()),
            )
        };
        let (dx, dy) = unsafe {
            let xi = _mm256_i32gather_pd::<8>(x, i);
            let xj = _mm256_i32gather_pd::<8>(x, j);
            let yi = _mm256_i32gather_pd::<8>(y, i);
            let yj = _mm256_i32gather_pd::<8>(y, j);
            (_mm256_sub_pd(xj, xi), _mm256_sub_pd(yj, yi))
        };
        let (dx, dy) = unsafe { c.cell.minimum_image4(dx, dy) };
        let r2 = _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy));
        let touching =
            _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(r2, _mm256_mul_pd(s, s))) as usize;
        let row = _mm_sub_epi32(i, _mm_set1_epi32(start as i32));
        // SAFETY: m < LANES + (q - from) <= LANES + CHUNK - 4, and the
        // arrays hold CAP = LANES + CHUNK + 8 for the whole-vector stores.
        unsafe {
            let pack = _mm256_loadu_si256(PACK_U32[touching].as_ptr().cast());
            for (v, out) in [(row, t.row.as_mut_ptr()), (target, t.target.as_mut_ptr())] {
                let v = _mm256_permutevar8x32_epi32(_mm256_castsi128_si256(v), pack);
                _mm_storeu_si128(out.add(m).cast(), _mm256_castsi256_si128(v));
            }
            let pack = _mm256_loadu_si256(PACK_F64[touching].as_ptr().cast());
            for (v, out) in [
                (dx, t.dx.as_mut_ptr()),
                (dy, t.dy.as_mut_ptr()),
                (r2, t.r2.as_mut_ptr()),
                (s, t.reach.as_mut_ptr()),
            ] {
                let v = _mm256_permutevar8x32_ps(_mm256_castpd_ps(v), pack);
                _mm256_storeu_pd(out.add(m), _mm256_castps_pd(v));
            }
        }
        m += touching.count_ones() as usize;
    }
    finish_touching(t, m);
    find_touching(c, start, whole, to, t);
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
