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

use crate::blocks::{BLOCK, block_sum};
use crate::contacts::ContactLaw;
use crate::lees_edwards::Cell;
use crate::neighbors::Neighbors;
use crate::team::Team;

mod block_pairs;
use block_pairs::{block_pairs, block_pairs_avx2};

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

/// The instruction sets the step's loops may use (the force loop here, the
/// move in [`crate::drag`]), found at run time (the build targets baseline
/// x86-64). Every width computes the same IEEE operations
/// on the same values in the same order (Rust never fuses a multiply and an
/// add), so all give the same bits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum Width {
    Baseline,
    /// AVX2 for the contact search, the contact law, `v = F / b` and the move.
    Avx2,
    /// AVX-512F for the contact search (compressed stores), AVX2 for the rest.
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

/// Mean drag's non-affine velocities `v = F / b`, made by the force loop's
/// last pass.
pub struct Velocities<'a> {
    pub inv_b: f64,
    pub vx: &'a mut [f64],
    pub vy: &'a mut [f64],
}

/// [`compute`] without the contact geometry, also setting `v.vx`, `v.vy` to
/// `F / b`; returns the totals and the sum of `v^2` (in the order of
/// [`crate::blocks::ordered_sum`]).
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
