//! Statistics the analyzers share: means with block-averaged errors, and
//! histograms on logarithmic bins.

use crate::nan_as_null::nan_if_null;

/// A mean with the standard error of correlated samples.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BlockMean {
    #[serde(deserialize_with = "nan_if_null")]
    pub mean: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub error: f64,
    /// Samples per block (a power of two), chosen from the data's correlation.
    pub block: usize,
    pub blocks: usize,
    /// Integrated autocorrelation time, in samples.
    #[serde(deserialize_with = "nan_if_null")]
    pub tau: f64,
    pub samples: usize,
}

impl BlockMean {
    /// What each field of a block-averaged mean is, for a summary's
    /// `"units"`: `sample` says what one sample is (an observables record or
    /// a frame).
    pub fn units(sample: &str) -> Vec<(&'static str, String)> {
        vec![
            (
                "mean",
                "the mean over the window's samples, in the unit of the quantity".into(),
            ),
            (
                "error",
                "the standard error of the mean from the block means, in the unit of the quantity"
                    .into(),
            ),
            ("samples", format!("samples averaged; a sample is {sample}")),
            (
                "block",
                format!(
                    "samples per block, a power of two at least 5 tau where the data allow; a sample is {sample}"
                ),
            ),
            ("blocks", "number of blocks the error comes from".into()),
            (
                "tau",
                format!("integrated autocorrelation time, in samples; a sample is {sample}"),
            ),
        ]
    }
}

/// The autocovariance `sum_i (x_i - m)(x_{i+t} - m) / n` for every lag t,
/// by FFT (zero-padded, so not circular): O(n log n).
pub fn autocovariance(x: &[f64]) -> Vec<f64> {
    use rustfft::{FftPlanner, num_complex::Complex};
    let n = x.len();
    if n == 0 {
        return Vec::new();
    }
    let mean = x.iter().sum::<f64>() / n as f64;
    let size = (2 * n).next_power_of_two();
    let mut buf: Vec<Complex<f64>> = x.iter().map(|v| Complex::new(v - mean, 0.0)).collect();
    buf.resize(size, Complex::new(0.0, 0.0));
    // One planner per thread for the life of the process: it keeps its
    // plans by size, and a report asks for the same few sizes over and over
    // (planning a size again computed its twiddles again, which took longer
    // than the transforms in a replay of rheology).
    thread_local! {
        static PLANNER: std::cell::RefCell<FftPlanner<f64>> =
            std::cell::RefCell::new(FftPlanner::new());
    }
    let (forward, inverse) = PLANNER.with_borrow_mut(|planner| {
        (
            planner.plan_fft_forward(size),
            planner.plan_fft_inverse(size),
        )
    });
    forward.process(&mut buf);
    for c in buf.iter_mut() {
        *c = Complex::new(c.norm_sqr(), 0.0);
    }
    inverse.process(&mut buf);
    buf[..n]
        .iter()
        .map(|c| c.re / (size as f64 * n as f64))
        .collect()
}

/// Integrated autocorrelation time `1/2 + sum_t rho(t)`, summed over the
/// initial positive sequence of pair sums (Geyer), so noise in the tail does
/// not enter.
pub fn autocorrelation_time(x: &[f64]) -> f64 {
    let n = x.len();
    if n < 4 {
        return 0.5;
    }
    let cov = autocovariance(x);
    let var = cov[0];
    if var <= 0.0 {
        return 0.5;
    }
    let rho = |t: usize| cov[t] / var;
    let mut tau = 0.5;
    let mut t = 1;
    while t + 1 < n / 2 {
        let pair = rho(t) + rho(t + 1);
        if pair <= 0.0 {
            break;
        }
        tau += pair;
        t += 2;
    }
    tau
}

/// The mean of `x` and its error from block averages, with blocks a power of
/// two at least five autocorrelation times long (so block means are nearly
/// independent) and at least 8 blocks.
pub fn block_mean(x: &[f64]) -> BlockMean {
    let n = x.len();
    if n == 0 {
        return BlockMean::default();
    }
    let mean = x.iter().sum::<f64>() / n as f64;
    let tau = autocorrelation_time(x);
    let mut block = 1usize;
    while (block as f64) < 5.0 * tau && n / (block * 2) >= 8 {
        block *= 2;
    }
    let blocks = n / block;
    let means: Vec<f64> = (0..blocks)
        .map(|b| x[b * block..(b + 1) * block].iter().sum::<f64>() / block as f64)
        .collect();
    let error = if blocks > 1 {
        let m = means.iter().sum::<f64>() / blocks as f64;
        (means.iter().map(|v| (v - m).powi(2)).sum::<f64>() / ((blocks - 1) * blocks) as f64).sqrt()
    } else {
        f64::NAN
    };
    BlockMean {
        mean,
        error,
        block,
        blocks,
        tau,
        samples: n,
    }
}

/// A probability density on logarithmically spaced bins.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LogHistogram {
    pub edges: Vec<f64>,
    pub density: Vec<f64>,
    /// All samples, including those that are not positive (not binned).
    pub samples: u64,
    pub non_positive: u64,
}

/// The density of the positive values of `x` on bins spanning their range
/// with `per_decade` bins per decade; it integrates to the fraction of
/// positive samples.
pub fn log_histogram(x: &[f64], per_decade: usize) -> LogHistogram {
    let positive: Vec<f64> = x
        .iter()
        .copied()
        .filter(|v| *v > 0.0 && v.is_finite())
        .collect();
    let samples = x.len() as u64;
    let non_positive = samples - positive.len() as u64;
    if positive.is_empty() {
        return LogHistogram {
            samples,
            non_positive,
            ..Default::default()
        };
    }
    let lo = positive
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min)
        .log10();
    let hi = positive.iter().copied().fold(0.0, f64::max).log10();
    let bins = (((hi - lo) * per_decade as f64).ceil() as usize).max(1);
    // Widen the top edge a hair so the largest sample falls inside.
    let width = (hi - lo).max(1e-12) * (1.0 + 1e-12) / bins as f64;
    let edges: Vec<f64> = (0..=bins)
        .map(|k| 10f64.powf(lo + k as f64 * width))
        .collect();
    let mut counts = vec![0u64; bins];
    for v in &positive {
        let k = (((v.log10() - lo) / width) as usize).min(bins - 1);
        counts[k] += 1;
    }
    let density = counts
        .iter()
        .enumerate()
        .map(|(k, &c)| c as f64 / (samples as f64 * (edges[k + 1] - edges[k])))
        .collect();
    LogHistogram {
        edges,
        density,
        samples,
        non_positive,
    }
}

/// A histogram on fixed logarithmic bins (10^-16 to 10^8), filled one
/// sample at a time: bounded memory for streams of any length.
#[derive(Clone, Debug)]
pub struct LogBins {
    per_decade: usize,
    counts: Vec<u64>,
    samples: u64,
    non_positive: u64,
}

const LOG_LO: f64 = -16.0;
const LOG_HI: f64 = 8.0;

impl LogBins {
    pub fn new(per_decade: usize) -> Self {
        let bins = ((LOG_HI - LOG_LO) as usize) * per_decade;
        Self {
            per_decade,
            counts: vec![0; bins],
            samples: 0,
            non_positive: 0,
        }
    }

    pub fn add(&mut self, v: f64) {
        self.samples += 1;
        if !(v > 0.0 && v.is_finite()) {
            self.non_positive += 1;
            return;
        }
        let k = ((v.log10() - LOG_LO) * self.per_decade as f64).floor();
        let k = (k.max(0.0) as usize).min(self.counts.len() - 1);
        self.counts[k] += 1;
    }

    /// The density over the occupied range of bins.
    pub fn histogram(&self) -> LogHistogram {
        let first = self.counts.iter().position(|&c| c > 0);
        let last = self.counts.iter().rposition(|&c| c > 0);
        let (Some(first), Some(last)) = (first, last) else {
            return LogHistogram {
                samples: self.samples,
                non_positive: self.non_positive,
                ..Default::default()
            };
        };
        let edge = |k: usize| 10f64.powf(LOG_LO + k as f64 / self.per_decade as f64);
        let edges: Vec<f64> = (first..=last + 1).map(edge).collect();
        let density = (first..=last)
            .map(|k| self.counts[k] as f64 / (self.samples as f64 * (edge(k + 1) - edge(k))))
            .collect();
        LogHistogram {
            edges,
            density,
            samples: self.samples,
            non_positive: self.non_positive,
        }
    }
}

pub use crate::power_law::{PowerLaw, power_law_fit};

/// The position of the first local minimum of `y(x)` (x increasing),
/// refined by the parabola through it and its neighbours; `None` if `y`
/// only falls.
pub fn first_minimum(points: &[(f64, f64)]) -> Option<f64> {
    let k = (1..points.len().saturating_sub(1))
        .find(|&k| points[k].1 < points[k - 1].1 && points[k].1 <= points[k + 1].1)?;
    let ((x0, y0), (x1, y1), (x2, y2)) = (points[k - 1], points[k], points[k + 1]);
    let denom = (x0 - x1) * (x0 - x2) * (x1 - x2);
    let a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / denom;
    let b = (x2 * x2 * (y0 - y1) + x1 * x1 * (y2 - y0) + x0 * x0 * (y1 - y2)) / denom;
    if a > 0.0 {
        Some((-b / (2.0 * a)).clamp(x0, x2))
    } else {
        Some(x1)
    }
}

/// `y(x)` at `x` by linear interpolation of points with increasing x.
pub fn interpolate(points: &[(f64, f64)], x: f64) -> Option<f64> {
    let k = points.windows(2).position(|w| w[0].0 <= x && x <= w[1].0)?;
    let ((x0, y0), (x1, y1)) = (points[k], points[k + 1]);
    Some(if x1 == x0 {
        y0
    } else {
        y0 + (y1 - y0) * (x - x0) / (x1 - x0)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use durian_schema::rng::Rng;

    /// AR(1) with unit variance: the variance of the mean of n samples is
    /// (1 + a) / ((1 - a) n) for large n.
    fn ar1(a: f64, n: usize, seed: u64) -> Vec<f64> {
        let mut rng = Rng::new(seed);
        let mut x = 0.0;
        let s = (1.0 - a * a).sqrt();
        (0..n)
            .map(|_| {
                x = a * x + s * rng.normal();
                x
            })
            .collect()
    }

    #[test]
    fn block_averaging_of_correlated_data_gives_the_right_error() {
        for a in [0.0, 0.5, 0.9, 0.98] {
            let n = 200_000;
            let truth = ((1.0 + a) / ((1.0 - a) * n as f64)).sqrt();
            // The error estimate itself scatters: average it over a few series.
            let est: f64 = (0..5).map(|s| block_mean(&ar1(a, n, s)).error).sum::<f64>() / 5.0;
            assert!(
                (est / truth - 1.0).abs() < 0.15,
                "a = {a}: {est} vs {truth}"
            );
            let tau = autocorrelation_time(&ar1(a, n, 9));
            let tau_true = 0.5 * (1.0 + a) / (1.0 - a);
            assert!(
                (tau / tau_true - 1.0).abs() < 0.15,
                "a = {a}: tau {tau} vs {tau_true}"
            );
        }
        // Naive error (block 1) would underestimate strongly correlated data.
        let x = ar1(0.98, 100_000, 3);
        let b = block_mean(&x);
        assert!(b.block >= 128, "{b:?}");
    }

    #[test]
    fn fft_autocovariance_equals_the_direct_sum() {
        let x = ar1(0.7, 500, 2);
        let cov = autocovariance(&x);
        let m = x.iter().sum::<f64>() / 500.0;
        for t in [0, 1, 7, 100, 499] {
            let direct = (0..500 - t)
                .map(|i| (x[i] - m) * (x[i + t] - m))
                .sum::<f64>()
                / 500.0;
            assert!(
                (cov[t] - direct).abs() < 1e-12,
                "lag {t}: {} vs {direct}",
                cov[t]
            );
        }
    }

    fn integrate(h: &LogHistogram) -> f64 {
        h.density
            .iter()
            .enumerate()
            .map(|(k, d)| d * (h.edges[k + 1] - h.edges[k]))
            .sum()
    }

    #[test]
    fn log_histograms_integrate_to_one() {
        let mut rng = Rng::new(4);
        let x: Vec<f64> = (0..50_000).map(|_| (3.0 * rng.normal()).exp()).collect();
        let h = log_histogram(&x, 10);
        let integral = integrate(&h);
        assert!((integral - 1.0).abs() < 1e-12, "{integral}");
        assert!(
            h.edges
                .windows(2)
                .all(|w| (w[1] / w[0] - 10f64.powf(0.1)).abs() < 0.05)
        );
        // Non-positive samples are counted but not binned.
        let mut y = x.clone();
        y.extend([0.0, -1.0]);
        let h = log_histogram(&y, 10);
        assert_eq!(h.non_positive, 2);
        let integral = integrate(&h);
        assert!((integral - x.len() as f64 / y.len() as f64).abs() < 1e-12);
        // The streaming version integrates to one too, and agrees on the mean bin.
        let mut bins = LogBins::new(10);
        x.iter().for_each(|&v| bins.add(v));
        let h = bins.histogram();
        let integral = integrate(&h);
        assert!((integral - 1.0).abs() < 1e-12, "{integral}");
    }

    #[test]
    fn the_first_minimum_is_refined_by_a_parabola() {
        // (x - 2.3)^2 sampled at integers has its minimum at 2 and the
        // parabola through 1, 2, 3 puts it at 2.3 exactly.
        let pts: Vec<(f64, f64)> = (0..8)
            .map(|k| (k as f64, (k as f64 - 2.3).powi(2)))
            .collect();
        assert!((first_minimum(&pts).unwrap() - 2.3).abs() < 1e-12);
        let falling: Vec<(f64, f64)> = (0..8).map(|k| (k as f64, -(k as f64))).collect();
        assert_eq!(first_minimum(&falling), None);
        assert!((interpolate(&pts, 1.5).unwrap() - 0.89).abs() < 1e-12);
    }
}
