//! Correlations and power spectra of a field on the oblique grid (thesis
//! appendix C). The grid has `ng x ng` nodes along the sheared cell's
//! Bravais vectors `d1 = (L, 0)`, `d2 = (tilt, L)`: node (i, j) sits at
//! `(i d1 + j d2) / ng`, and `values[j * ng + i]` is the field there.
//!
//! A plane wave `exp(i k.r)` that is periodic on the cell has
//! `k.d1 = 2 pi p`, `k.d2 = 2 pi q`, so FFT index (p, q) maps to
//! `kx = 2 pi p / L`, `ky = 2 pi (q - p tilt / L) / L`.

use rustfft::FftPlanner;
use rustfft::num_complex::Complex;

/// A planned 2D FFT of `ng x ng` fields (plans are reused across frames).
pub struct Fft2 {
    ng: usize,
    forward: std::sync::Arc<dyn rustfft::Fft<f64>>,
    inverse: std::sync::Arc<dyn rustfft::Fft<f64>>,
}

/// `to[i * ng + j] = from[j * ng + i]`.
fn transpose<T: Copy>(
    from: &[Complex<f64>],
    to: &mut [T],
    ng: usize,
    put: impl Fn(Complex<f64>) -> T,
) {
    // In tiles, so that the strided side stays in the cache.
    const TILE: usize = 16;
    assert!(from.len() == ng * ng && to.len() == ng * ng, "ng x ng");
    for j0 in (0..ng).step_by(TILE) {
        for i0 in (0..ng).step_by(TILE) {
            for j in j0..(j0 + TILE).min(ng) {
                let row = &from[j * ng..][..ng];
                for i in i0..(i0 + TILE).min(ng) {
                    to[i * ng + j] = put(row[i]);
                }
            }
        }
    }
}

impl Fft2 {
    pub fn new(ng: usize) -> Self {
        let mut planner = FftPlanner::new();
        Self {
            ng,
            forward: planner.plan_fft_forward(ng),
            inverse: planner.plan_fft_inverse(ng),
        }
    }

    /// `F(p, q) = sum f(i, j) e^{-2 pi i (p i + q j)/ng}` at `[q * ng + p]`.
    pub fn forward(&self, values: &[f64]) -> Vec<Complex<f64>> {
        assert_eq!(values.len(), self.ng * self.ng, "an ng x ng field");
        let mut data: Vec<Complex<f64>> = values.iter().map(|&v| Complex::new(v, 0.0)).collect();
        self.transform(&mut data, &*self.forward);
        data
    }

    /// The transforms of two real fields by one complex FFT, as
    /// [`Fft2::forward`] of each: with `z = a + i b`, `A(k) = (Z(k) +
    /// conj Z(-k)) / 2` and `B(k) = (Z(k) - conj Z(-k)) / 2i`. Equal to the
    /// single transforms up to rounding (a few ulp of the largest `|F|`).
    pub fn forward_pair(&self, a: &[f64], b: &[f64]) -> (Vec<Complex<f64>>, Vec<Complex<f64>>) {
        let ng = self.ng;
        assert!(
            a.len() == ng * ng && b.len() == ng * ng,
            "two ng x ng fields"
        );
        let mut z: Vec<Complex<f64>> = a.iter().zip(b).map(|(&x, &y)| Complex::new(x, y)).collect();
        self.transform(&mut z, &*self.forward);
        let minus = |i: usize| if i == 0 { 0 } else { ng - i };
        let half_over_i = Complex::new(0.0, -0.5);
        let mut fa = Vec::with_capacity(ng * ng);
        let mut fb = Vec::with_capacity(ng * ng);
        for q in 0..ng {
            let mirror = &z[minus(q) * ng..][..ng];
            for (p, &zk) in z[q * ng..][..ng].iter().enumerate() {
                let zm = mirror[minus(p)].conj();
                fa.push((zk + zm) * 0.5);
                fb.push((zk - zm) * half_over_i);
            }
        }
        (fa, fb)
    }

    /// The inverses (unnormalised, as [`Fft2::inverse`]) of two transforms
    /// of real fields (`X(-k) = conj X(k)`) by one complex FFT: the inverse
    /// of `X + i Y` is `x + i y` with `x`, `y` real.
    pub fn inverse_real_pair(
        &self,
        x: &[Complex<f64>],
        y: &[Complex<f64>],
    ) -> (Vec<f64>, Vec<f64>) {
        let i = Complex::new(0.0, 1.0);
        let mut z: Vec<Complex<f64>> = x.iter().zip(y).map(|(&a, &b)| a + i * b).collect();
        self.inverse(&mut z);
        z.iter().map(|c| (c.re, c.im)).unzip()
    }

    /// The unnormalised inverse of [`Fft2::forward`].
    pub fn inverse(&self, data: &mut [Complex<f64>]) {
        self.transform(data, &*self.inverse);
    }

    fn transform(&self, data: &mut [Complex<f64>], fft: &dyn rustfft::Fft<f64>) {
        let ng = self.ng;
        // One scratch for the whole transform: `process` would allocate one
        // for each of the 2 ng lines. A batch runs the same line transform
        // on each line in turn, so the result is the same to the bit.
        let zero = Complex::new(0.0, 0.0);
        let mut scratch = vec![zero; fft.get_inplace_scratch_len()];
        // Rows (along i), then columns (along j), the columns as rows of
        // the transpose.
        fft.process_with_scratch(data, &mut scratch);
        // The transpose writes every element, so the columns' buffer is
        // not zeroed first.
        let mut columns: Vec<Complex<f64>> = Vec::with_capacity(ng * ng);
        transpose(
            data,
            &mut columns.spare_capacity_mut()[..ng * ng],
            ng,
            std::mem::MaybeUninit::new,
        );
        // SAFETY: the transpose wrote all ng * ng elements (a permutation
        // of the indices 0..ng * ng).
        unsafe { columns.set_len(ng * ng) };
        fft.process_with_scratch(&mut columns, &mut scratch);
        transpose(&columns, data, ng, |c| c);
    }
}

/// The 2D discrete Fourier transform (see [`Fft2::forward`]).
pub fn fft2(values: &[f64], ng: usize) -> Vec<Complex<f64>> {
    Fft2::new(ng).forward(values)
}

/// The signed FFT index of bin `k` (0, 1, ..., ng/2 - 1, -ng/2, ..., -1).
pub fn signed(k: usize, ng: usize) -> i64 {
    if k < ng.div_ceil(2) {
        k as i64
    } else {
        k as i64 - ng as i64
    }
}

/// The physical wave vector of FFT index (p, q) on a cell of side `l` and `tilt`.
pub fn wavevector(p: i64, q: i64, l: f64, tilt: f64) -> (f64, f64) {
    let two_pi = std::f64::consts::TAU;
    let kx = two_pi * p as f64 / l;
    (kx, (two_pi * q as f64 - kx * tilt) / l)
}

/// `C(R) = <f(R + r) f(r)>` averaged over the grid, for every grid offset
/// R = (a d1 + b d2)/ng, at `out[b * ng + a]`, by FFT.
pub fn correlation(values: &[f64], ng: usize) -> Vec<f64> {
    let fft = Fft2::new(ng);
    correlation_of(&fft, &fft.forward(values))
}

/// [`correlation`] from the field's transform `f` (shared with its spectrum).
pub fn correlation_of(fft: &Fft2, f: &[Complex<f64>]) -> Vec<f64> {
    let mut power = power_of(f);
    fft.inverse(&mut power);
    let norm = correlation_norm(fft.ng);
    power.iter().map(|c| c.re / norm).collect()
}

/// [`correlation_of`] two fields at once, by one inverse FFT (their
/// powers are real and even, so their inverses are real).
pub fn correlation_pair_of(
    fft: &Fft2,
    f1: &[Complex<f64>],
    f2: &[Complex<f64>],
) -> (Vec<f64>, Vec<f64>) {
    let (c1, c2) = fft.inverse_real_pair(&power_of(f1), &power_of(f2));
    let norm = correlation_norm(fft.ng);
    (
        c1.iter().map(|c| c / norm).collect(),
        c2.iter().map(|c| c / norm).collect(),
    )
}

/// `|f|^2`, as a transform to invert.
fn power_of(f: &[Complex<f64>]) -> Vec<Complex<f64>> {
    f.iter().map(|c| Complex::new(c.norm_sqr(), 0.0)).collect()
}

/// What turns the inverse of `|F|^2` into the mean `<f(r + R) f(r)>`: `ng^2`
/// for the unnormalised inverse, `ng^2` for the mean over the grid.
fn correlation_norm(ng: usize) -> f64 {
    (ng * ng * ng * ng) as f64
}

/// One point of a spectrum: the wave vector and `S = |f~|^2 / (ng^2 <f.f>)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpectralPoint {
    pub kx: f64,
    pub ky: f64,
    pub s: f64,
}

/// The power spectrum with the normalisation of docs/src/analyzers/field-numerics.md, every FFT
/// index mapped to its physical wave vector for this tilt.
pub fn power_spectrum(values: &[f64], ng: usize, l: f64, tilt: f64) -> Vec<SpectralPoint> {
    let f = fft2(values, ng);
    let mean_square = values.iter().map(|v| v * v).sum::<f64>() / values.len() as f64;
    let norm = (ng * ng) as f64 * mean_square;
    let mut out = Vec::with_capacity(ng * ng);
    for q in 0..ng {
        for p in 0..ng {
            let (kx, ky) = wavevector(signed(p, ng), signed(q, ng), l, tilt);
            out.push(SpectralPoint {
                kx,
                ky,
                s: f[q * ng + p].norm_sqr() / norm,
            });
        }
    }
    out
}

/// `f(x, y)` sampled at the nodes of the oblique grid of a cell of side `l`
/// and `tilt` (for synthetic fields and tests).
pub fn sample(ng: usize, l: f64, tilt: f64, f: impl Fn(f64, f64) -> f64) -> Vec<f64> {
    let mut v = vec![0.0; ng * ng];
    for j in 0..ng {
        for i in 0..ng {
            let (s1, s2) = (i as f64 / ng as f64, j as f64 / ng as f64);
            v[j * ng + i] = f(s1 * l + s2 * tilt, s2 * l);
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    use super::sample;

    #[test]
    fn a_plane_wave_peaks_at_its_wave_vector_for_every_tilt() {
        let (ng, l) = (32, 20.0);
        for tilt_fraction in [0.0, 0.25, -0.5] {
            let tilt = tilt_fraction * l;
            // A wave periodic on this cell: k.d1 = 2 pi p, k.d2 = 2 pi q.
            let (p, q) = (3i64, -2i64);
            let (kx, ky) = wavevector(p, q, l, tilt);
            let field = sample(ng, l, tilt, |x, y| (kx * x + ky * y).cos());
            let spectrum = power_spectrum(&field, ng, l, tilt);
            let mut sorted = spectrum.clone();
            sorted.sort_by(|a, b| b.s.total_cmp(&a.s));
            // cos = two exponentials: the two strongest points are +-k, equal.
            for top in &sorted[..2] {
                let hit = ((top.kx - kx).abs() < 1e-9 && (top.ky - ky).abs() < 1e-9)
                    || ((top.kx + kx).abs() < 1e-9 && (top.ky + ky).abs() < 1e-9);
                assert!(
                    hit,
                    "tilt {tilt}: peak at ({}, {}), wave at ({kx}, {ky})",
                    top.kx, top.ky
                );
            }
            assert!(sorted[2].s < 1e-20, "nothing else: {}", sorted[2].s);
            // All the power is in the two peaks.
            let total: f64 = spectrum.iter().map(|p| p.s).sum();
            assert!((sorted[0].s + sorted[1].s - total).abs() < 1e-12 * total);
        }
    }

    #[test]
    fn paired_transforms_and_correlations_equal_the_single_ones() {
        let ng = 20;
        let field = |seed: usize| -> Vec<f64> {
            (0..ng * ng)
                .map(|k| (((k * 37 + seed * 11) % 23) as f64 - 11.0) * 0.3)
                .collect()
        };
        let (a, b) = (field(1), field(2));
        let fft = Fft2::new(ng);
        let (fa, fb) = fft.forward_pair(&a, &b);
        let (sa, sb) = (fft.forward(&a), fft.forward(&b));
        let scale = sa.iter().chain(&sb).map(|c| c.norm()).fold(0.0, f64::max);
        for (pair, single) in [(&fa, &sa), (&fb, &sb)] {
            for (x, y) in pair.iter().zip(single) {
                assert!((x - y).norm() < 1e-13 * scale, "{x} vs {y}");
            }
        }
        let (ca, cb) = correlation_pair_of(&fft, &sa, &sb);
        for (pair, single) in [(&ca, correlation(&a, ng)), (&cb, correlation(&b, ng))] {
            let scale = single[0].abs();
            for (x, y) in pair.iter().zip(&single) {
                assert!((x - y).abs() < 1e-13 * scale, "{x} vs {y}");
            }
        }
        // Not the same field twice: b's correlation is not a's.
        assert!((ca[0] - cb[0]).abs() > 1e-3 * ca[0]);
    }

    #[test]
    fn fft_correlation_equals_the_direct_sum() {
        let ng = 8;
        let values: Vec<f64> = (0..ng * ng)
            .map(|k| ((k * 37 % 11) as f64 - 5.0) * 0.3)
            .collect();
        let c = correlation(&values, ng);
        for b in 0..ng {
            for a in 0..ng {
                let mut direct = 0.0;
                for j in 0..ng {
                    for i in 0..ng {
                        direct += values[((j + b) % ng) * ng + (i + a) % ng] * values[j * ng + i];
                    }
                }
                direct /= (ng * ng) as f64;
                assert!(
                    (c[b * ng + a] - direct).abs() < 1e-12,
                    "offset ({a}, {b}): {} vs {direct}",
                    c[b * ng + a]
                );
            }
        }
    }
}
