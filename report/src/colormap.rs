//! Colour maps for particles and fields (the viewer's and the report's): a
//! diverging blue-white-red map for signed quantities (velocities, strains)
//! and viridis for magnitudes (spectra, on a log scale). Piecewise linear
//! between published control points: close enough to the originals for
//! reading a plot.

pub type Rgba = [u8; 4];

const DIVERGING: [[u8; 3]; 5] = [
    [33, 102, 172],
    [103, 169, 207],
    [247, 247, 247],
    [239, 138, 98],
    [178, 24, 43],
];

const VIRIDIS: [[u8; 3]; 9] = [
    [68, 1, 84],
    [71, 44, 122],
    [59, 81, 139],
    [44, 113, 142],
    [33, 144, 141],
    [39, 173, 129],
    [92, 200, 99],
    [170, 220, 50],
    [253, 231, 37],
];

fn lookup(table: &[[u8; 3]], t: f64) -> Rgba {
    if t.is_nan() {
        return [0, 0, 0, 0];
    }
    let x = t.clamp(0.0, 1.0) * (table.len() - 1) as f64;
    let i = (x.floor() as usize).min(table.len() - 2);
    let w = x - i as f64;
    let mix =
        |k: usize| (table[i][k] as f64 * (1.0 - w) + table[i + 1][k] as f64 * w).round() as u8;
    [mix(0), mix(1), mix(2), 255]
}

/// `v` in `[-scale, scale]` on the diverging map (transparent for NaN).
pub fn diverging(v: f64, scale: f64) -> Rgba {
    lookup(&DIVERGING, 0.5 + 0.5 * v / scale.max(f64::MIN_POSITIVE))
}

/// `v` in `[lo, hi]` on viridis (transparent for NaN).
pub fn viridis(v: f64, lo: f64, hi: f64) -> Rgba {
    lookup(&VIRIDIS, (v - lo) / (hi - lo).max(f64::MIN_POSITIVE))
}

/// The `q`-quantile of the finite values (0 if none).
pub fn quantile(values: impl Iterator<Item = f64>, q: f64) -> f64 {
    let mut v: Vec<f64> = values.filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return 0.0;
    }
    let k = ((v.len() - 1) as f64 * q).round() as usize;
    *v.select_nth_unstable_by(k, f64::total_cmp).1
}

/// How a field's values become colours, chosen from the values themselves:
/// a field that is nowhere negative (a spectrum) spans decades, so log10 on
/// viridis between its 1st and 99th percentiles; a signed one (a velocity,
/// a correlation) on the diverging map, symmetric about 0 at the 99th
/// percentile of |v|, so that white always means zero.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ColourScale {
    Diverging {
        limit: f64,
    },
    /// `lo` and `hi` are values, not their logarithms.
    LogViridis {
        lo: f64,
        hi: f64,
    },
}

impl ColourScale {
    pub fn of(values: &[f64]) -> Self {
        let finite = || values.iter().copied().filter(|v| v.is_finite());
        if finite().all(|v| v >= 0.0) {
            let logs = || finite().filter(|v| *v > 0.0).map(f64::log10);
            let (lo, hi) = (quantile(logs(), 0.01), quantile(logs(), 0.99));
            let hi = if hi > lo { hi } else { lo + 1.0 };
            Self::LogViridis {
                lo: 10f64.powf(lo),
                hi: 10f64.powf(hi),
            }
        } else {
            let limit = quantile(finite().map(f64::abs), 0.99);
            Self::Diverging {
                limit: if limit > 0.0 { limit } else { 1.0 },
            }
        }
    }

    /// Transparent for NaN and for values a log scale cannot show.
    pub fn colour(&self, v: f64) -> Rgba {
        match *self {
            Self::Diverging { limit } => diverging(v, limit),
            Self::LogViridis { lo, hi } if v > 0.0 => viridis(v.log10(), lo.log10(), hi.log10()),
            Self::LogViridis { .. } => [0, 0, 0, 0],
        }
    }

    /// The ends of the colour bar.
    pub fn range(&self) -> (f64, f64) {
        match *self {
            Self::Diverging { limit } => (-limit, limit),
            Self::LogViridis { lo, hi } => (lo, hi),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_field_picks_its_scale_from_its_signs() {
        let signed = ColourScale::of(&[-2.0, 1.0, f64::NAN, 0.0]);
        assert!(
            matches!(signed, ColourScale::Diverging { .. }),
            "{signed:?}"
        );
        assert_eq!(signed.colour(0.0), [247, 247, 247, 255]);
        assert_eq!(signed.colour(f64::NAN)[3], 0);
        let (lo, hi) = signed.range();
        assert_eq!(lo, -hi);
        // A spectrum over six decades: log colours, its ends at the extremes.
        let spectrum: Vec<f64> = (0..=6).map(|e| 10f64.powi(-e)).collect();
        let s = ColourScale::of(&spectrum);
        let (lo, hi) = s.range();
        assert!(
            (lo.log10() + 6.0).abs() < 1e-9 && hi.log10().abs() < 1e-9,
            "{s:?}"
        );
        assert_eq!(s.colour(1.0), [253, 231, 37, 255]);
        assert_eq!(s.colour(1e-6), [68, 1, 84, 255]);
        assert_eq!(s.colour(0.0)[3], 0);
    }

    #[test]
    fn maps_hit_their_end_points_and_centre() {
        assert_eq!(diverging(-1.0, 1.0), [33, 102, 172, 255]);
        assert_eq!(diverging(0.0, 1.0), [247, 247, 247, 255]);
        assert_eq!(diverging(5.0, 1.0), [178, 24, 43, 255]);
        assert_eq!(viridis(0.0, 0.0, 1.0), [68, 1, 84, 255]);
        assert_eq!(viridis(1.0, 0.0, 1.0), [253, 231, 37, 255]);
        assert_eq!(viridis(f64::NAN, 0.0, 1.0)[3], 0);
        assert_eq!(quantile([3.0, f64::NAN, 1.0, 2.0].into_iter(), 0.5), 2.0);
    }
}
