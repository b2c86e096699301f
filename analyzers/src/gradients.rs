//! Gradients of a field on the oblique grid (thesis appendix B): central
//! differences along the grid directions with periodic wrap, mapped to
//! Cartesian derivatives. With `r = s1 d1 + s2 d2`, `d1 = (L, 0)`,
//! `d2 = (tilt, L)`: `df/ds1 = L df/dx` and `df/ds2 = tilt df/dx + L df/dy`,
//! i.e. `d/dx = d/dd1` and `d/dy = sec(theta) d/dd2 - tan(theta) d/dd1` with
//! `tan(theta) = tilt / L`, the thesis's form. Layout as in
//! [`crate::spectra`]: `values[j * ng + i]`.

/// `(df/dx, df/dy)` at every node.
pub fn gradient(values: &[f64], ng: usize, l: f64, tilt: f64) -> (Vec<f64>, Vec<f64>) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2.
        return unsafe { gradient_avx2(values, ng, l, tilt) };
    }
    gradient_in(values, ng, l, tilt)
}

/// [`gradient`] compiled for AVX2: the same operations in the same order,
/// so the same bits, four nodes at a time.
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn gradient_avx2(values: &[f64], ng: usize, l: f64, tilt: f64) -> (Vec<f64>, Vec<f64>) {
    gradient_in(values, ng, l, tilt)
}

#[inline(always)]
fn gradient_in(values: &[f64], ng: usize, l: f64, tilt: f64) -> (Vec<f64>, Vec<f64>) {
    assert_eq!(values.len(), ng * ng, "an ng x ng field");
    assert!(ng >= 2, "a grid of 2 x 2 or more");
    let h = 2.0 / ng as f64; // the central-difference span in s
    let next = |i: usize| if i + 1 == ng { 0 } else { i + 1 };
    let prev = |i: usize| if i == 0 { ng - 1 } else { i - 1 };
    let mut dx = vec![0.0; ng * ng];
    let mut dy = vec![0.0; ng * ng];
    for j in 0..ng {
        let (row, up, down) = (
            &values[j * ng..][..ng],
            &values[next(j) * ng..][..ng],
            &values[prev(j) * ng..][..ng],
        );
        let (dx, dy) = (&mut dx[j * ng..][..ng], &mut dy[j * ng..][..ng]);
        let node = |right: f64, left: f64, up: f64, down: f64| {
            let ds1 = (right - left) / h;
            let ds2 = (up - down) / h;
            let fx = ds1 / l;
            (fx, (ds2 - tilt * fx) / l)
        };
        // The row's inner nodes have both neighbours in the row (a loop that
        // vectorises); its two ends wrap around.
        for i in [0, ng - 1] {
            (dx[i], dy[i]) = node(row[next(i)], row[prev(i)], up[i], down[i]);
        }
        let inner = 1..ng - 1;
        for ((((x, y), w), (u, d)), e) in dx[inner.clone()]
            .iter_mut()
            .zip(&mut dy[inner.clone()])
            .zip(&row[..ng - 2])
            .zip(up[inner.clone()].iter().zip(&down[inner]))
            .zip(&row[2..])
        {
            (*x, *y) = node(*e, *w, *u, *d);
        }
    }
    (dx, dy)
}

/// The strain(-rate) fields of a displacement (or velocity) field `(ux, uy)`:
/// `eps = (dx uy + dy ux)/2`, `psi = (dx ux - dy uy)/2`, `omega = (dy ux - dx uy)/2`.
pub fn strain_fields(ux: &[f64], uy: &[f64], ng: usize, l: f64, tilt: f64) -> [Vec<f64>; 3] {
    let (xx, xy) = gradient(ux, ng, l, tilt); // d/dx ux, d/dy ux
    let (yx, yy) = gradient(uy, ng, l, tilt); // d/dx uy, d/dy uy
    let n = ng * ng;
    let eps = (0..n).map(|k| 0.5 * (yx[k] + xy[k])).collect();
    let psi = (0..n).map(|k| 0.5 * (xx[k] - yy[k])).collect();
    let omega = (0..n).map(|k| 0.5 * (xy[k] - yx[k])).collect();
    [eps, psi, omega]
}

/// `eps = (dx uy + dy ux)/2` by spectral derivatives: `eps(k) = i (kx
/// uy(k) + ky ux(k)) / 2` on the cell's wave vectors, the Nyquist rows
/// dropped. Its spectrum has no finite-difference filter: the central
/// differences of [`strain_fields`] multiply each derivative by
/// `sin(k.a) / (k.a)` along the grid step `a`, which steepens S_eps by
/// about -0.3 in slope over 0.5 <= k <= 2.5 at the default spacing.
/// From the transforms `fx`, `fy` of `ux`, `uy` (`fft.forward`), which the
/// displacement's own spectra need too. Returns eps and its transform.
pub fn spectral_eps(
    fft: &crate::spectra::Fft2,
    fx: &[rustfft::num_complex::Complex<f64>],
    fy: &[rustfft::num_complex::Complex<f64>],
    ng: usize,
    l: f64,
    tilt: f64,
) -> (Vec<f64>, Vec<rustfft::num_complex::Complex<f64>>) {
    use crate::spectra::{signed, wavevector};
    use rustfft::num_complex::Complex;
    let nyquist = |k: usize| ng.is_multiple_of(2) && k == ng / 2;
    let mut e = vec![Complex::new(0.0, 0.0); ng * ng];
    for q in 0..ng {
        for p in 0..ng {
            if nyquist(p) || nyquist(q) {
                continue;
            }
            let (kx, ky) = wavevector(signed(p, ng), signed(q, ng), l, tilt);
            let k = q * ng + p;
            e[k] = Complex::new(0.0, 0.5) * (fy[k] * kx + fx[k] * ky);
        }
    }
    let transform = e.clone();
    fft.inverse(&mut e);
    let n = (ng * ng) as f64;
    (e.iter().map(|c| c.re / n).collect(), transform)
}

/// The rotated shear `tau(theta) = -psi sin 2 theta + eps cos 2 theta`, of
/// the fields or (it is linear) of their transforms.
pub fn rotated_shear<T>(eps: &[T], psi: &[T], theta: f64) -> Vec<T>
where
    T: Copy
        + std::ops::Neg<Output = T>
        + std::ops::Mul<f64, Output = T>
        + std::ops::Add<Output = T>,
{
    let (s, c) = (2.0 * theta).sin_cos();
    eps.iter().zip(psi).map(|(&e, &p)| -p * s + e * c).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::spectra::sample;

    #[test]
    fn linear_fields_are_differentiated_exactly_inside_the_cell() {
        let (ng, l) = (16, 10.0);
        for tilt in [0.0, 0.25 * l, -0.5 * l] {
            let f = sample(ng, l, tilt, |x, y| 0.7 * x - 1.3 * y + 2.0);
            let (dx, dy) = gradient(&f, ng, l, tilt);
            for j in 1..ng - 1 {
                for i in 1..ng - 1 {
                    assert!((dx[j * ng + i] - 0.7).abs() < 1e-12, "tilt {tilt}");
                    assert!((dy[j * ng + i] + 1.3).abs() < 1e-12, "tilt {tilt}");
                }
            }
        }
    }

    #[test]
    fn periodic_fields_converge_at_second_order_across_the_boundary() {
        let l = 10.0;
        for tilt in [0.0, 0.25 * l, -0.5 * l] {
            // A wave periodic on the sheared cell (see spectra::wavevector).
            let (kx, ky) = crate::spectra::wavevector(2, 1, l, tilt);
            let error = |ng: usize| {
                let f = sample(ng, l, tilt, |x, y| (kx * x + ky * y).sin());
                let gx = sample(ng, l, tilt, |x, y| kx * (kx * x + ky * y).cos());
                let gy = sample(ng, l, tilt, |x, y| ky * (kx * x + ky * y).cos());
                let (dx, dy) = gradient(&f, ng, l, tilt);
                (0..ng * ng)
                    .map(|k| (dx[k] - gx[k]).abs().max((dy[k] - gy[k]).abs()))
                    .fold(0.0, f64::max)
            };
            let (e1, e2) = (error(32), error(64));
            let order = (e1 / e2).log2();
            assert!(
                (order - 2.0).abs() < 0.1,
                "tilt {tilt}: order {order} ({e1} -> {e2})"
            );
        }
    }

    #[test]
    fn spectral_eps_is_exact_where_central_differences_filter_by_sinc_squared() {
        let (ng, l) = (32, 16.0);
        let fft = crate::spectra::Fft2::new(ng);
        // Two waves periodic on a tilted cell: eps is exact at every node.
        for tilt in [0.0, 0.25 * l, -0.5 * l] {
            let (a, b) = (
                crate::spectra::wavevector(3, 1, l, tilt),
                crate::spectra::wavevector(-2, 5, l, tilt),
            );
            let ux = sample(ng, l, tilt, |x, y| (a.0 * x + a.1 * y).sin());
            let uy = sample(ng, l, tilt, |x, y| 0.5 * (b.0 * x + b.1 * y).cos());
            let want = sample(ng, l, tilt, |x, y| {
                0.5 * (a.1 * (a.0 * x + a.1 * y).cos() - 0.5 * b.0 * (b.0 * x + b.1 * y).sin())
            });
            let (eps, _) = spectral_eps(&fft, &fft.forward(&ux), &fft.forward(&uy), ng, l, tilt);
            let worst = eps
                .iter()
                .zip(&want)
                .map(|(e, w)| (e - w).abs())
                .fold(0.0, f64::max);
            assert!(worst < 1e-12, "tilt {tilt}: {worst}");
        }
        // A transverse wave uy = sin(kx x): the central difference's power
        // is (sin(kx h) / (kx h))^2 of the exact one, h = l / ng.
        let h = l / ng as f64;
        for p in [2i64, 5, 9, 14] {
            let kx = std::f64::consts::TAU * p as f64 / l;
            let uy = sample(ng, l, 0.0, |x, _| (kx * x).sin());
            let ux = vec![0.0; ng * ng];
            let power = |f: &[f64]| f.iter().map(|v| v * v).sum::<f64>();
            let fd = power(&strain_fields(&ux, &uy, ng, l, 0.0)[0]);
            let exact =
                power(&spectral_eps(&fft, &fft.forward(&ux), &fft.forward(&uy), ng, l, 0.0).0);
            let filter = ((kx * h).sin() / (kx * h)).powi(2);
            assert!(
                (fd / exact - filter).abs() < 1e-9,
                "p {p}: {} against {filter}",
                fd / exact
            );
        }
    }

    #[test]
    fn a_pure_shear_displacement_has_only_eps() {
        // u = (gamma y, 0) minus its mean gradient is not periodic; use a
        // periodic shear wave u = (sin(k y), 0): eps = omega = k cos(k y)/2.
        let (ng, l) = (64, 10.0);
        let k = std::f64::consts::TAU / l;
        let ux = sample(ng, l, 0.0, |_, y| (k * y).sin());
        let uy = vec![0.0; ng * ng];
        let [eps, psi, omega] = strain_fields(&ux, &uy, ng, l, 0.0);
        for j in 0..ng {
            let y = j as f64 / ng as f64 * l;
            let want = 0.5 * k * (k * y).cos();
            assert!((eps[j * ng] - want).abs() < 2e-3 * k, "{}", eps[j * ng]);
            assert!((omega[j * ng] - want).abs() < 2e-3 * k);
            assert!(psi[j * ng].abs() < 1e-12);
        }
        // At theta = pi/4 the rotated shear is -psi: zero here.
        let t = rotated_shear(&eps, &psi, std::f64::consts::FRAC_PI_4);
        assert!(t.iter().all(|v| v.abs() < 1e-12));
    }
}
