//! Maps on one rectangular grid, so that frames of different tilt average
//! together (thesis appendix C). Correlations and spectra come off the FFT
//! indexed along the sheared cell's grid; here they are resampled onto
//! physical `(x, y)` (or `(kx, ky)`) nodes.
//!
//! Both resamplings are a shear along one axis: at fixed offset row `b`
//! the oblique correlation sits at `x = (a L + b tilt) / ng`, and at fixed
//! `p` the spectrum sits at `ky = 2 pi (q - p tilt / L) / L`. So each row is
//! interpolated linearly along one index only, and the other axis stays
//! exact: `C(x, y = 0)` and `S(kx = 0, ky)` need no interpolation at all,
//! while the kx cut `S(kx, ky = 0)` is interpolated between rows wherever
//! `p tilt / L` is not a whole number.
//!
//! Layout: centred, `values[(my + h) * ng + (mx + h)]` with `h = ng / 2`
//! and `mx, my` in `-h .. ng - h`; a node no frame covered is NaN.

use rustfft::num_complex::Complex;

/// The mean square `<f.f>` of a field on the grid, which normalises its
/// spectrum.
pub fn mean_square(values: &[f64]) -> f64 {
    values.iter().map(|v| v * v).sum::<f64>() / values.len() as f64
}

/// The centring offset of a grid of `ng` nodes per side.
pub fn half(ng: usize) -> i64 {
    (ng / 2) as i64
}

/// The FFT index of the signed index `v` (`v mod ng`).
fn wrap(v: i64, ng: usize) -> usize {
    v.rem_euclid(ng as i64) as usize
}

/// `C(R)` of one frame on the rectangular grid of spacing `l / ng`, from
/// the oblique-grid correlation `c[b * ng + a]` of a cell with `tilt`.
/// The correlation is periodic along `d1`, so every node is covered.
pub fn correlation_map(c: &[f64], ng: usize, l: f64, tilt: f64) -> Vec<f64> {
    let mut out = vec![0.0; ng * ng];
    correlation_rows(c, ng, l, tilt, |start, row| {
        out[start..start + row.len()].copy_from_slice(row)
    });
    out
}

/// [`correlation_map`] row by row: `put(first node, C of the row's nodes)`
/// for each row in turn, so that an average takes a frame in without a map
/// made first.
fn correlation_rows(c: &[f64], ng: usize, l: f64, tilt: f64, mut put: impl FnMut(usize, &[f64])) {
    let h = half(ng);
    // The row from node a0 on, wrapped, and its first node again at the end:
    // node mx then reads ext[mx] and ext[mx + 1], and the loop vectorises.
    let mut ext = vec![0.0; ng + 1];
    let mut out = vec![0.0; ng];
    for my in -h..ng as i64 - h {
        let row = &c[wrap(my, ng) * ng..][..ng];
        // Node mx reads a = mx - my tilt / L: one offset and weight per row.
        let shift = -(my as f64) * tilt / l;
        let (off, w) = (shift.floor() as i64, shift - shift.floor());
        let a0 = wrap(-h + off, ng);
        ext[..ng - a0].copy_from_slice(&row[a0..]);
        ext[ng - a0..ng].copy_from_slice(&row[..a0]);
        ext[ng] = ext[0];
        for (d, pair) in out.iter_mut().zip(ext.windows(2)) {
            *d = (1.0 - w) * pair[0] + w * pair[1];
        }
        put(((my + h) as usize) * ng, &out);
    }
}

/// The mean over frames of spectrum maps `S = |F|^2 / (ng^2 <f.f>)` on
/// the rectangular k grid of spacing `2 pi / l`, node by node over the
/// frames that cover it, and beside it the mean of the power `S <f.f>`
/// (which covers the same nodes, so it shares the counts).
///
/// The spectrum is not periodic in `q` (aliases are other wave vectors),
/// so a node whose `q` falls outside the FFT's range is not covered by that
/// frame. Column `p` of the map reads `q = my + p tilt / L`: one offset and
/// weight per column, so each column's covered nodes are one contiguous
/// run. The sums are kept column by column (transposed) so that this run
/// is contiguous in memory as well; `mean` and `power` give the centred
/// row-major layout of the module.
#[derive(Clone, Debug)]
pub struct SpectrumMean {
    ng: usize,
    /// `[(mx + h) * ng + (my + h)]`: transposed.
    sum: Vec<f64>,
    power: Vec<f64>,
    count: Vec<u32>,
    frames: u64,
}

impl SpectrumMean {
    pub fn new(len: usize) -> Self {
        let ng = len.isqrt();
        assert_eq!(ng * ng, len, "a square grid");
        Self {
            ng,
            sum: vec![0.0; len],
            power: vec![0.0; len],
            count: vec![0; len],
            frames: 0,
        }
    }

    /// Adds the frame of transform `f[q * ng + p]` and mean square `<f.f>`.
    pub fn add(&mut self, f: &[Complex<f64>], mean_square: f64, ng: usize, l: f64, tilt: f64) {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2.
            return unsafe { self.add_avx2(f, mean_square, ng, l, tilt) };
        }
        self.add_in(f, mean_square, ng, l, tilt)
    }

    /// [`Self::add`] compiled for AVX2: the same operations in the same
    /// order (Rust fuses no multiply-add unasked), so the same bits, with
    /// twice the lanes for the division and the sums.
    ///
    /// # Safety
    /// The CPU must have AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn add_avx2(&mut self, f: &[Complex<f64>], ms: f64, ng: usize, l: f64, tilt: f64) {
        self.add_in(f, ms, ng, l, tilt)
    }

    #[inline(always)]
    fn add_in(&mut self, f: &[Complex<f64>], mean_square: f64, ng: usize, l: f64, tilt: f64) {
        assert_eq!(self.ng, ng, "one grid size");
        assert_eq!(f.len(), ng * ng, "an ng x ng transform");
        let h = half(ng);
        let norm = (ng * ng) as f64 * mean_square;
        // S in the FFT's order in one contiguous pass (it vectorises), then
        // transposed and centred: column c holds p = c - h, and its q = -h ..
        // ng - h are the FFT's rows ng - h .. ng, then 0 .. ng - h.
        // (Scratch made per frame: the allocator hands back memory still in
        // the cache, where buffers kept per field would not be.)
        let fft_order: Vec<f64> = f.iter().map(|c| c.norm_sqr() / norm).collect();
        let mut st = vec![0.0; ng * ng];
        let split = (ng as i64 - h) as usize;
        for (c, column) in st.chunks_exact_mut(ng).enumerate() {
            let p = wrap(c as i64 - h, ng);
            let (top, bottom) = column.split_at_mut(ng - split);
            for (s, q) in top.iter_mut().zip(split..ng) {
                *s = fft_order[q * ng + p];
            }
            for (s, q) in bottom.iter_mut().zip(0..split) {
                *s = fft_order[q * ng + p];
            }
        }
        for (c, column) in st.chunks_exact(ng).enumerate() {
            let shift = (c as i64 - h) as f64 * tilt / l;
            let off = shift.floor();
            let w = shift - off;
            let off = off as i64;
            // Node my reads q0 = my + off (and q0 + 1 if w > 0), which must
            // lie in the FFT's range: a contiguous run of my.
            let reach = if w == 0.0 { 0 } else { 1 };
            let first = (-off).max(0);
            let last = (ng as i64 - 1 - off - reach).min(ng as i64 - 1);
            if first > last {
                continue;
            }
            let (first, last) = (first as usize, last as usize);
            let src = &column[(first as i64 + off) as usize..][..last - first + 1 + reach as usize];
            let at = c * ng + first..c * ng + last + 1;
            let sum = &mut self.sum[at.clone()];
            let power = &mut self.power[at.clone()];
            let count = &mut self.count[at];
            if w == 0.0 {
                for (((s, p), n), &v) in sum
                    .iter_mut()
                    .zip(power.iter_mut())
                    .zip(count.iter_mut())
                    .zip(src)
                {
                    *s += v;
                    *n += 1;
                    *p += v * mean_square;
                }
            } else {
                for (((s, p), n), pair) in sum
                    .iter_mut()
                    .zip(power.iter_mut())
                    .zip(count.iter_mut())
                    .zip(src.windows(2))
                {
                    let v = (1.0 - w) * pair[0] + w * pair[1];
                    *s += v;
                    *n += 1;
                    *p += v * mean_square;
                }
            }
        }
        self.frames += 1;
    }

    /// The frames added.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// The mean spectrum (NaN where no frame covered the node).
    pub fn mean(&self) -> Vec<f64> {
        self.row_major(mean_of(&self.sum, &self.count))
    }

    /// The mean power `S <f.f>`.
    pub fn power(&self) -> Vec<f64> {
        self.row_major(mean_of(&self.power, &self.count))
    }

    fn row_major(&self, transposed: Vec<f64>) -> Vec<f64> {
        let ng = self.ng;
        (0..ng * ng)
            .map(|k| transposed[(k % ng) * ng + k / ng])
            .collect()
    }
}

/// A field on the oblique grid read at nodes fixed in the lab, every
/// `every`-th node of each axis: node `(i, j)` at `x = (i / ng - 1/2) L`,
/// `y = (j / ng - 1/2) L` whatever the tilt, so that maps of successive
/// frames compare the same points of space (an Eulerian average). Oblique
/// node `(a, j)` sits at `x = (a / ng - 1/2) L + s2 tilt` on row `j`, and
/// rows are periodic along `d1`: one shift and weight per row.
pub fn lab_nodes(values: &[f64], ng: usize, l: f64, tilt: f64, every: usize) -> Vec<f64> {
    assert_eq!(values.len(), ng * ng, "an ng x ng field");
    let mut out = Vec::with_capacity(ng.div_ceil(every).pow(2));
    for j in (0..ng).step_by(every) {
        let row = &values[j * ng..][..ng];
        let s2 = j as f64 / ng as f64 - 0.5;
        let shift = -s2 * tilt / l * ng as f64;
        let (off, w) = (shift.floor() as i64, shift - shift.floor());
        for i in (0..ng).step_by(every) {
            let a0 = wrap(i as i64 + off, ng);
            let a1 = if a0 + 1 == ng { 0 } else { a0 + 1 };
            out.push((1.0 - w) * row[a0] + w * row[a1]);
        }
    }
    out
}

/// The mean of maps over frames, node by node, skipping NaN.
#[derive(Clone, Debug)]
pub struct MapMean {
    sum: Vec<f64>,
    count: Vec<u32>,
    pub frames: u64,
}

impl MapMean {
    pub fn new(len: usize) -> Self {
        Self {
            sum: vec![0.0; len],
            count: vec![0; len],
            frames: 0,
        }
    }

    /// Adds one frame's map (see [`take`]).
    pub fn add(&mut self, map: &[f64]) {
        take(&mut self.sum, &mut self.count, map);
        self.frames += 1;
    }

    /// Adds one frame's correlation `c` on the oblique grid (see
    /// [`correlation_map`]): the same sums as adding its map.
    pub fn add_correlation(&mut self, c: &[f64], ng: usize, l: f64, tilt: f64) {
        assert_eq!(self.sum.len(), ng * ng, "one grid size");
        let (sum, count) = (&mut self.sum, &mut self.count);
        correlation_rows(c, ng, l, tilt, |start, row| {
            let at = start..start + row.len();
            take(&mut sum[at.clone()], &mut count[at], row);
        });
        self.frames += 1;
    }

    pub fn mean(&self) -> Vec<f64> {
        mean_of(&self.sum, &self.count)
    }
}

/// Adds `values` into `sum` and counts them, node by node, skipping NaN.
/// Branch-free: a NaN node adds +0, which leaves every sum as it was to the
/// bit (a sum that starts at +0 is never -0).
fn take(sum: &mut [f64], count: &mut [u32], values: &[f64]) {
    for ((s, c), &v) in sum.iter_mut().zip(count).zip(values) {
        let covered = !v.is_nan();
        *s += if covered { v } else { 0.0 };
        *c += covered as u32;
    }
}

/// `sum / count` node by node, NaN where nothing was counted.
fn mean_of(sum: &[f64], count: &[u32]) -> Vec<f64> {
    sum.iter()
        .zip(count)
        .map(|(s, &c)| if c > 0 { s / c as f64 } else { f64::NAN })
        .collect()
}

/// A centred rectangular map sampled along a ray from the origin at angle
/// `theta`, every `spacing` (the grid's), bilinearly, out to the last node
/// inside the grid. Returns `(r, value)`; NaN nodes end the ray.
pub fn ray(map: &[f64], ng: usize, theta: f64, from: usize) -> Vec<(f64, f64)> {
    let h = half(ng);
    let (s, c) = theta.sin_cos();
    let (lo, hi) = (-h as f64, (ng as i64 - 1 - h) as f64);
    let mut out = Vec::new();
    for n in from.. {
        let (x, y) = (n as f64 * c, n as f64 * s);
        // Round-off at exact nodes (theta = pi/2) must not leave the grid.
        let (x, y) = (snap(x), snap(y));
        if x < lo || x > hi || y < lo || y > hi {
            break;
        }
        let (x0, y0) = (x.floor(), y.floor());
        let (wx, wy) = (x - x0, y - y0);
        let at = |ix: f64, iy: f64| {
            if ix > hi || iy > hi {
                f64::NAN
            } else {
                map[((iy as i64 + h) as usize) * ng + (ix as i64 + h) as usize]
            }
        };
        let mut v = 0.0;
        for (dx, dy, w) in [
            (0.0, 0.0, (1.0 - wx) * (1.0 - wy)),
            (1.0, 0.0, wx * (1.0 - wy)),
            (0.0, 1.0, (1.0 - wx) * wy),
            (1.0, 1.0, wx * wy),
        ] {
            if w > 0.0 {
                v += w * at(x0 + dx, y0 + dy);
            }
        }
        if v.is_nan() {
            break;
        }
        out.push((n as f64, v));
    }
    out
}

fn snap(v: f64) -> f64 {
    let r = v.round();
    if (v - r).abs() < 1e-9 { r } else { v }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spectra::{Fft2, correlation, sample, wavevector};

    #[test]
    fn lab_nodes_read_the_same_points_of_space_at_every_tilt() {
        let (ng, l) = (64, 16.0);
        // The oblique grid's nodes, s = (i, j) / ng - 1/2.
        let oblique = |tilt: f64, f: &dyn Fn(f64, f64) -> f64| -> Vec<f64> {
            let mut v = vec![0.0; ng * ng];
            for j in 0..ng {
                for i in 0..ng {
                    let (s1, s2) = (i as f64 / ng as f64 - 0.5, j as f64 / ng as f64 - 0.5);
                    v[j * ng + i] = f(s1 * l + s2 * tilt, s2 * l);
                }
            }
            v
        };
        let lab = |i: usize, j: usize| {
            (
                (i as f64 / ng as f64 - 0.5) * l,
                (j as f64 / ng as f64 - 0.5) * l,
            )
        };
        for tilt in [0.0, 0.3 * l, -0.5 * l, l] {
            let (kx, ky) = wavevector(1, 2, l, tilt);
            let wave = |x: f64, y: f64| (kx * x + ky * y).sin();
            let got = lab_nodes(&oblique(tilt, &wave), ng, l, tilt, 2);
            let mut worst: f64 = 0.0;
            for (n, v) in got.iter().enumerate() {
                let (x, y) = lab((n % (ng / 2)) * 2, (n / (ng / 2)) * 2);
                worst = worst.max((v - wave(x, y)).abs());
            }
            // Linear interpolation along x: (kx h)^2 / 8 at most.
            let bound = (kx * l / ng as f64).powi(2) / 8.0 + 1e-12;
            assert!(worst <= bound, "tilt {tilt}: {worst} > {bound}");
            if tilt == l {
                // Whole-node shifts on every row: no interpolation at all.
                assert!(worst < 1e-12, "{worst}");
            }
        }
    }

    /// A field of noise on the grid, for sums that must match to the bit.
    fn noise(ng: usize, seed: u64) -> Vec<f64> {
        let mut rng = durian_schema::rng::Rng::new(seed);
        (0..ng * ng).map(|_| rng.uniform() - 0.5).collect()
    }

    #[test]
    fn the_spectrum_mean_is_the_node_by_node_definition_to_the_bit() {
        // The definition, row by row: node (mx, my) reads q0 = my + off(p)
        // of column p, and q0 + 1 too if the column's weight is not 0; it
        // is covered if they lie in the FFT's range.
        let reference = |frames: &[(Vec<Complex<f64>>, f64, f64)], ng: usize, l: f64| {
            let h = half(ng);
            let (lo, hi) = (-h, ng as i64 - 1 - h);
            let (mut sum, mut power, mut count) =
                (vec![0.0; ng * ng], vec![0.0; ng * ng], vec![0u32; ng * ng]);
            for (f, ms, tilt) in frames {
                let norm = (ng * ng) as f64 * ms;
                let s = |q: i64, p: i64| f[wrap(q, ng) * ng + wrap(p, ng)].norm_sqr() / norm;
                for my in lo..=hi {
                    for p in lo..=hi {
                        let shift = p as f64 * tilt / l;
                        let (off, w) = (shift.floor() as i64, shift - shift.floor());
                        let q0 = my + off;
                        if q0 < lo || q0 > hi || (w != 0.0 && q0 + 1 > hi) {
                            continue;
                        }
                        let v = if w == 0.0 {
                            s(q0, p)
                        } else {
                            (1.0 - w) * s(q0, p) + w * s(q0 + 1, p)
                        };
                        let node = ((my + h) as usize) * ng + (p + h) as usize;
                        sum[node] += v;
                        power[node] += v * ms;
                        count[node] += 1;
                    }
                }
            }
            (mean_of(&sum, &count), mean_of(&power, &count))
        };
        for ng in [16, 15] {
            let l = 8.0;
            let fft = Fft2::new(ng);
            // Whole-node, fractional, negative and beyond-half tilts.
            let frames: Vec<_> = [0.0, 0.3 * l, -0.5 * l, 0.5 * l, l, -0.77 * l]
                .iter()
                .enumerate()
                .map(|(k, &tilt)| {
                    let field = noise(ng, k as u64 + 1);
                    (fft.forward(&field), mean_square(&field), tilt)
                })
                .collect();
            let mut mean = SpectrumMean::new(ng * ng);
            for (f, ms, tilt) in &frames {
                mean.add(f, *ms, ng, l, *tilt);
            }
            let (want_mean, want_power) = reference(&frames, ng, l);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&mean.mean()), bits(&want_mean), "ng {ng}: mean");
            assert_eq!(bits(&mean.power()), bits(&want_power), "ng {ng}: power");
            // The tilted frames leave nodes out, the edge columns' top
            // nodes among them.
            assert!(mean.count.iter().any(|&c| u64::from(c) < mean.frames));
        }
    }

    #[test]
    fn a_correlation_added_in_place_sums_as_its_map_does() {
        let (ng, l) = (12, 6.0);
        let (mut direct, mut in_place) = (MapMean::new(ng * ng), MapMean::new(ng * ng));
        for (k, tilt) in [0.0, 0.41 * l, -0.5 * l].into_iter().enumerate() {
            let mut c = noise(ng, 10 + k as u64);
            if k == 1 {
                c[5] = f64::NAN;
            }
            direct.add(&correlation_map(&c, ng, l, tilt));
            in_place.add_correlation(&c, ng, l, tilt);
        }
        let bits = |m: &MapMean| m.mean().iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&direct), bits(&in_place));
        assert_eq!(direct.count, in_place.count);
    }

    #[test]
    fn spectra_of_two_tilts_average_without_smearing() {
        // p = 4 keeps the wave periodic on the cells of tilt 0, L/4 and -L/2.
        let (ng, l) = (32, 16.0);
        let (kx, ky) = wavevector(4, 3, l, 0.0);
        let fft = Fft2::new(ng);
        let mut mean = SpectrumMean::new(ng * ng);
        for tilt in [0.0, 0.25 * l, -0.5 * l] {
            let field = sample(ng, l, tilt, |x, y| (kx * x + ky * y).cos());
            mean.add(&fft.forward(&field), mean_square(&field), ng, l, tilt);
        }
        let s = mean.mean();
        let h = half(ng);
        let dk = std::f64::consts::TAU / l;
        let at = |mx: i64, my: i64| s[((my + h) as usize) * ng + (mx + h) as usize];
        let (px, py) = ((kx / dk).round() as i64, (ky / dk).round() as i64);
        // The normalisation makes the spectrum sum to ng^2 (Parseval); all
        // of it sits at +-k, half each, in every frame alike.
        let n2 = (ng * ng) as f64;
        assert!((at(px, py) / n2 - 0.5).abs() < 1e-12, "{}", at(px, py));
        assert!((at(-px, -py) / n2 - 0.5).abs() < 1e-12);
        let total: f64 = s.iter().filter(|v| !v.is_nan()).sum();
        assert!((total / n2 - 1.0).abs() < 1e-12, "smeared: total {total}");
    }

    #[test]
    fn off_grid_wave_vectors_are_interpolated_between_neighbours() {
        // At tilt L/4, p = 1 lands a quarter of the way between ky nodes.
        let (ng, l, tilt) = (16, 8.0, 2.0);
        let (kx, ky) = wavevector(1, 2, l, tilt);
        let fft = Fft2::new(ng);
        let field = sample(ng, l, tilt, |x, y| (kx * x + ky * y).cos());
        let mut one = SpectrumMean::new(ng * ng);
        one.add(&fft.forward(&field), mean_square(&field), ng, l, tilt);
        let s = one.mean();
        let h = half(ng);
        let at = |mx: i64, my: i64| s[((my + h) as usize) * ng + (mx + h) as usize];
        // ky L / 2 pi = 2 - 1/4: weights 3/4 and 1/4 of the peak's ng^2 / 2.
        let n2 = (ng * ng) as f64;
        assert!((at(1, 1) / n2 - 0.125).abs() < 1e-12, "{}", at(1, 1));
        assert!((at(1, 2) / n2 - 0.375).abs() < 1e-12, "{}", at(1, 2));
    }

    #[test]
    fn the_unsheared_correlation_is_the_physical_one() {
        // cos(k.r) has C(R) = cos(k.R)/2 whatever the grid.
        let (ng, l) = (32, 16.0);
        for tilt in [0.0, 0.25 * l, -0.5 * l] {
            let (kx, ky) = wavevector(4, 1, l, tilt);
            let field = sample(ng, l, tilt, |x, y| (kx * x + ky * y).cos());
            let map = correlation_map(&correlation(&field, ng), ng, l, tilt);
            let h = half(ng);
            let d = l / ng as f64;
            for my in -h..h {
                // Along x exact; elsewhere linear interpolation of a smooth cosine.
                for mx in -h..h {
                    let want = 0.5 * (kx * mx as f64 * d + ky * my as f64 * d).cos();
                    let got = map[((my + h) as usize) * ng + (mx + h) as usize];
                    let tol = if my == 0 || tilt == 0.0 { 1e-12 } else { 0.05 };
                    assert!(
                        (got - want).abs() < tol,
                        "tilt {tilt} ({mx},{my}): {got} vs {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn rays_follow_the_axes_and_diagonals() {
        let ng = 8;
        let h = half(ng);
        let map: Vec<f64> = (0..ng * ng)
            .map(|k| {
                let (mx, my) = ((k % ng) as i64 - h, (k / ng) as i64 - h);
                (2 * mx + 3 * my) as f64
            })
            .collect();
        let along_x = ray(&map, ng, 0.0, 0);
        assert_eq!(along_x.len(), 4); // 0, 1, 2, 3
        assert!(along_x.iter().all(|&(r, v)| (v - 2.0 * r).abs() < 1e-12));
        let along_y = ray(&map, ng, std::f64::consts::FRAC_PI_2, 1);
        assert!(along_y.iter().all(|&(r, v)| (v - 3.0 * r).abs() < 1e-12));
        // A linear map is reproduced exactly by bilinear sampling.
        let diag = ray(&map, ng, std::f64::consts::FRAC_PI_4, 1);
        let c = std::f64::consts::FRAC_1_SQRT_2;
        assert!(diag.iter().all(|&(r, v)| (v - 5.0 * c * r).abs() < 1e-12));
    }
}
