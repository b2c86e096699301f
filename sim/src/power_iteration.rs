//! The largest eigenvalue of a linear operator by power iteration, from a
//! start vector that is the same on every run: the time-step bounds
//! ([`crate::stability`]) and the adaptive integrator's spectral radius
//! ([`crate::rkc`]) both use it.

/// A deterministic, non-special start vector for [`power_iteration`].
pub fn power_start(n: usize) -> Vec<[f64; 2]> {
    (0..n)
        .map(|i| {
            [
                ((i * 7919) % 101) as f64 - 50.0,
                ((i * 104729) % 97) as f64 - 48.0,
            ]
        })
        .collect()
}

/// Power iteration for the largest eigenvalue of the operator `apply`
/// (real, non-negative spectrum) from `v` (its length is the operator's
/// size), with the last iterate.
pub fn power_iteration(
    mut v: Vec<[f64; 2]>,
    iterations: usize,
    mut apply: impl FnMut(&[[f64; 2]]) -> Vec<[f64; 2]>,
) -> (f64, Vec<[f64; 2]>) {
    let norm = |v: &[[f64; 2]]| {
        v.iter()
            .map(|a| a[0] * a[0] + a[1] * a[1])
            .sum::<f64>()
            .sqrt()
    };
    let mut lambda = 0.0;
    for _ in 0..iterations {
        let s = norm(&v);
        v.iter_mut().for_each(|a| *a = [a[0] / s, a[1] / s]);
        v = apply(&v);
        lambda = norm(&v);
    }
    (lambda, v)
}
