//! Colour maps for particles and fields: a diverging blue-white-red map for
//! signed quantities (velocities, strains) and viridis for magnitudes
//! (spectra, on a log scale). Piecewise linear between published control
//! points: close enough to the originals for reading a plot.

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

#[cfg(test)]
mod tests {
    use super::*;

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
