//! A weighted power law `y = c x^a` fitted by least squares on `ln y`
//! against `ln x` (errors of y propagated as err/y), with the slope's error.

#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Fit {
    pub exponent: f64,
    pub exponent_error: f64,
    pub prefactor: f64,
    pub chi2: f64,
    pub points: usize,
}

/// `points` are `(x, y, y_error)` with x, y > 0 (at least 2; errors > 0).
pub fn fit(points: &[(f64, f64, f64)]) -> Result<Fit, String> {
    if points.len() < 2 {
        return Err(format!(
            "a power law needs at least 2 points, got {}",
            points.len()
        ));
    }
    let (mut sw, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for &(x, y, e) in points {
        if !(x > 0.0 && y > 0.0 && e > 0.0) {
            return Err(format!(
                "point ({x}, {y} +- {e}): needs x, y and its error positive"
            ));
        }
        let (lx, ly, w) = (x.ln(), y.ln(), (y / e).powi(2));
        (sw, sx, sy, sxx, sxy) = (
            sw + w,
            sx + w * lx,
            sy + w * ly,
            sxx + w * lx * lx,
            sxy + w * lx * ly,
        );
    }
    let det = sw * sxx - sx * sx;
    if det <= 0.0 {
        return Err("all points at one x".into());
    }
    let a = (sw * sxy - sx * sy) / det;
    let b = (sy - a * sx) / sw;
    let chi2 = points
        .iter()
        .map(|&(x, y, e)| ((y.ln() - b - a * x.ln()) * y / e).powi(2))
        .sum();
    Ok(Fit {
        exponent: a,
        exponent_error: (sw / det).sqrt(),
        prefactor: b.exp(),
        chi2,
        points: points.len(),
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn an_exact_power_law_is_recovered() {
        let pts: Vec<_> = [1e-5, 1e-4, 1e-3, 1e-2]
            .iter()
            .map(|&g: &f64| (g, 2.0 * g.powf(-1.0 / 3.0), 0.01))
            .collect();
        let f = super::fit(&pts).unwrap();
        assert!(
            (f.exponent + 1.0 / 3.0).abs() < 1e-12 && (f.prefactor - 2.0).abs() < 1e-10,
            "{f:?}"
        );
        assert!(f.chi2 < 1e-20 && f.exponent_error > 0.0);
    }
}
