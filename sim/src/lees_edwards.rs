//! The sheared periodic cell (Lees-Edwards boundaries in their oblique-cell form).
//!
//! Bravais vectors `d1 = (lx, 0)`, `d2 = (tilt, ly)`, with
//! `tilt = lx * frac(strain)` kept in `(-lx/2, lx/2]`: the flip (the
//! T-transformation of LAMMPS) at strain fractions of +-1/2 replaces `d2` by
//! `d2 - d1`, which describes the same lattice of images. Nothing is stored
//! that depends on the representative chosen, so a flip needs no work at all:
//! positions are kept wrapped in the rectangle `[-lx/2, lx/2) x [-ly/2, ly/2)`
//! and minimum images use the tilt only modulo `lx`.

/// Magic constant for round-to-nearest-even on |v| < 2^51, branch-free and
/// without a libm call (baseline x86-64 has no `roundsd`). Odd under
/// negation, so the minimum image of `-d` is exactly minus that of `d`.
const ROUND: f64 = 6_755_399_441_055_744.0;

#[inline(always)]
pub fn round(v: f64) -> f64 {
    (v + ROUND) - ROUND
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cell {
    pub lx: f64,
    pub ly: f64,
    /// Total accumulated strain (never wrapped).
    pub strain: f64,
    /// `lx * frac(strain)` in `(-lx/2, lx/2]`.
    pub tilt: f64,
    inv_lx: f64,
    inv_ly: f64,
}

impl Cell {
    pub fn new(lx: f64, ly: f64, strain: f64) -> Self {
        let mut cell = Cell {
            lx,
            ly,
            strain,
            tilt: 0.0,
            inv_lx: 1.0 / lx,
            inv_ly: 1.0 / ly,
        };
        cell.set_strain(strain);
        cell
    }

    pub fn set_strain(&mut self, strain: f64) {
        self.strain = strain;
        self.tilt = self.lx * strain_fraction(strain);
    }

    pub fn area(&self) -> f64 {
        self.lx * self.ly
    }

    /// Minimum image of the separation `(dx, dy) = r_j - r_i`: the image of j
    /// nearest to i. Returns the separation and the number `k` of `d2`
    /// vectors taken off it (+1: j lies about a cell height above i, so its
    /// nearest image is the one in the cell below).
    #[inline(always)]
    pub fn minimum_image(&self, dx: f64, dy: f64) -> (f64, f64, f64) {
        let k = round(dy * self.inv_ly);
        let dy = dy - k * self.ly;
        let dx = dx - k * self.tilt;
        let dx = dx - self.lx * round(dx * self.inv_lx);
        (dx, dy, k)
    }

    /// [`Cell::minimum_image`] of eight separations at once (AVX-512), by
    /// the same IEEE operations in the same order, so with the same bits.
    ///
    /// # Safety
    /// The CPU must have AVX-512F.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    #[inline]
    pub unsafe fn minimum_image8(
        &self,
        dx: std::arch::x86_64::__m512d,
        dy: std::arch::x86_64::__m512d,
    ) -> (std::arch::x86_64::__m512d, std::arch::x86_64::__m512d) {
        use std::arch::x86_64::*;
        let magic = _mm512_set1_pd(ROUND);
        let round = |v: __m512d| _mm512_sub_pd(_mm512_add_pd(v, magic), magic);
        let k = round(_mm512_mul_pd(dy, _mm512_set1_pd(self.inv_ly)));
        let dy = _mm512_sub_pd(dy, _mm512_mul_pd(k, _mm512_set1_pd(self.ly)));
        let dx = _mm512_sub_pd(dx, _mm512_mul_pd(k, _mm512_set1_pd(self.tilt)));
        let n1 = round(_mm512_mul_pd(dx, _mm512_set1_pd(self.inv_lx)));
        let dx = _mm512_sub_pd(dx, _mm512_mul_pd(_mm512_set1_pd(self.lx), n1));
        (dx, dy)
    }

    /// [`Cell::minimum_image`] of four separations at once (AVX2), by the
    /// same IEEE operations in the same order, so with the same bits.
    ///
    /// # Safety
    /// The CPU must have AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    pub unsafe fn minimum_image4(
        &self,
        dx: std::arch::x86_64::__m256d,
        dy: std::arch::x86_64::__m256d,
    ) -> (std::arch::x86_64::__m256d, std::arch::x86_64::__m256d) {
        use std::arch::x86_64::*;
        let magic = _mm256_set1_pd(ROUND);
        let round = |v: __m256d| _mm256_sub_pd(_mm256_add_pd(v, magic), magic);
        let k = round(_mm256_mul_pd(dy, _mm256_set1_pd(self.inv_ly)));
        let dy = _mm256_sub_pd(dy, _mm256_mul_pd(k, _mm256_set1_pd(self.ly)));
        let dx = _mm256_sub_pd(dx, _mm256_mul_pd(k, _mm256_set1_pd(self.tilt)));
        let n1 = round(_mm256_mul_pd(dx, _mm256_set1_pd(self.inv_lx)));
        let dx = _mm256_sub_pd(dx, _mm256_mul_pd(_mm256_set1_pd(self.lx), n1));
        (dx, dy)
    }

    /// Wraps a position into `[-lx/2, lx/2) x [-ly/2, ly/2)`, moving it by
    /// whole Bravais vectors of the current cell.
    #[inline(always)]
    pub fn wrap(&self, x: f64, y: f64) -> (f64, f64) {
        // Almost every particle is still inside after a step.
        if self.contains(x, y) {
            return (x, y);
        }
        self.wrap_far(x, y)
    }

    /// [`Cell::contains`] without short cuts, for vectorised scans.
    #[inline(always)]
    pub fn contains_branchless(&self, x: f64, y: f64) -> bool {
        let (hx, hy) = (0.5 * self.lx, 0.5 * self.ly);
        (y >= -hy) & (y < hy) & (x >= -hx) & (x < hx)
    }

    /// True for a position inside `[-lx/2, lx/2) x [-ly/2, ly/2)`.
    #[inline(always)]
    pub fn contains(&self, x: f64, y: f64) -> bool {
        let (hx, hy) = (0.5 * self.lx, 0.5 * self.ly);
        (-hy..hy).contains(&y) && (-hx..hx).contains(&x)
    }

    #[inline(never)]
    fn wrap_far(&self, x: f64, y: f64) -> (f64, f64) {
        let k = (y / self.ly + 0.5).floor();
        let y = y - k * self.ly;
        let x = x - k * self.tilt;
        let x = x - self.lx * (x / self.lx + 0.5).floor();
        // Rounding can leave exactly +l/2; fold it down.
        let x = if x >= 0.5 * self.lx { x - self.lx } else { x };
        let y = if y >= 0.5 * self.ly { y - self.ly } else { y };
        (x, y)
    }

    /// Position in the oblique cell: fractional coordinates in `[-1/2, 1/2)^2`
    /// mapped back with the current Bravais vectors (the Frame convention).
    pub fn to_oblique(&self, x: f64, y: f64) -> (f64, f64) {
        let s2 = y * self.inv_ly;
        let mut s1 = (x - s2 * self.tilt) * self.inv_lx;
        // |s1| < 1 for a wrapped position; fold into [-1/2, 1/2).
        if s1 >= 0.5 {
            s1 -= 1.0;
        } else if s1 < -0.5 {
            s1 += 1.0;
        }
        (s1 * self.lx + s2 * self.tilt, y)
    }

    /// Fractional coordinates `(s1, s2)` of a (wrapped) position, each in `[0, 1)`.
    pub fn fractional(&self, x: f64, y: f64) -> (f64, f64) {
        let s2 = y / self.ly + 0.5;
        let s1 = (x - (s2 - 0.5) * self.tilt) / self.lx + 0.5;
        (s1 - s1.floor(), s2 - s2.floor())
    }
}

/// `frac(strain)` in `(-1/2, 1/2]`.
pub fn strain_fraction(strain: f64) -> f64 {
    let f = strain - strain.floor();
    if f > 0.5 { f - 1.0 } else { f }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tilt_stays_in_half_open_range_and_flips() {
        let c = Cell::new(10.0, 10.0, 0.5);
        assert_eq!(c.tilt, 5.0);
        let c = Cell::new(10.0, 10.0, 0.5 + 1e-12);
        assert!((c.tilt + 5.0).abs() < 1e-9);
        let c = Cell::new(10.0, 10.0, -0.5);
        assert_eq!(c.tilt, 5.0);
        let c = Cell::new(10.0, 10.0, 2.3);
        assert!((c.tilt - 3.0).abs() < 1e-9);
    }

    #[test]
    fn minimum_image_is_the_nearest_lattice_image() {
        // Brute force over images n1 d1 + n2 d2 at many tilts, through the flip.
        let mut state = 12345u64;
        let mut uniform = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for strain in [-0.49, -0.2, 0.0, 0.3, 0.5, 0.5 + 1e-9, 0.77, 1.5] {
            let c = Cell::new(8.0, 8.0, strain);
            for _ in 0..2000 {
                let (xi, yi) = c.wrap(16.0 * uniform() - 8.0, 16.0 * uniform() - 8.0);
                let (xj, yj) = c.wrap(16.0 * uniform() - 8.0, 16.0 * uniform() - 8.0);
                let (dx, dy, _) = c.minimum_image(xj - xi, yj - yi);
                let mut best = f64::INFINITY;
                for n1 in -3..=3 {
                    for n2 in -3..=3 {
                        let ex = xj - xi + n1 as f64 * c.lx + n2 as f64 * c.tilt;
                        let ey = yj - yi + n2 as f64 * c.ly;
                        best = best.min(ex * ex + ey * ey);
                    }
                }
                let d2 = dx * dx + dy * dy;
                // Within range of the interactions (< ly/2) the image is the nearest.
                if best.sqrt() < 3.5 {
                    assert!((d2 - best).abs() < 1e-9, "strain {strain}: {d2} vs {best}");
                }
                let (mx, my, _) = c.minimum_image(xi - xj, yi - yj);
                assert_eq!((mx, my), (-dx, -dy));
            }
        }
    }

    #[test]
    fn wrapping_moves_by_lattice_vectors_only() {
        let c = Cell::new(10.0, 12.0, 0.3);
        for (x, y) in [
            (4.9, 6.1),
            (-5.1, -6.2),
            (14.0, 30.0),
            (0.0, -6.0),
            (5.0, 0.0),
        ] {
            let (wx, wy) = c.wrap(x, y);
            assert!(
                (-5.0..5.0).contains(&wx) && (-6.0..6.0).contains(&wy),
                "{wx} {wy}"
            );
            let n2 = ((y - wy) / c.ly).round();
            let n1 = ((x - wx - n2 * c.tilt) / c.lx).round();
            assert!((x - wx - n1 * c.lx - n2 * c.tilt).abs() < 1e-12);
            assert!((y - wy - n2 * c.ly).abs() < 1e-12);
        }
    }
}
