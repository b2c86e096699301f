//! The adaptive integrator against fixed-step Heun at slow rates: force
//! evaluations and wall time per unit strain, in one run of the bench.
//!
//!     cargo bench --profile release -p durian-sim --bench adaptive [-- N ...] [rate=GDOT ...] [tol=TOL] [norm=max|rms] [window=STRAIN]
//!
//! For each size (default 1240) and rate (default 1e-4, 1e-5, 1e-6) the
//! packing (FIRE, seed 1) is first sheared by RKC to strain 0.3, past the
//! start-up transient, and both integrators then shear that state over the
//! same strain window: Heun at dt = 0.1 (2 force evaluations a step) and RKC
//! at the default tolerance (or `tol=`) in the default error norm (or
//! `norm=`), sampling every 1e-4 strain. The window is chosen so that Heun
//! takes about 1e5 steps of 1240 disks, or is `window=`: RKC's count over a
//! short window at a large N is a few hundred steps.

use durian_schema::choices::Drag;
use durian_sim::SimParams;
use durian_sim::mean_drag::Integrator;
use durian_sim::rkc::ErrorNorm;
use durian_sim::system::System;

mod common;
use common::one_thread;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut sizes: Vec<u64> = args.iter().filter_map(|a| a.parse().ok()).collect();
    if sizes.is_empty() {
        sizes = vec![1240];
    }
    let mut rates: Vec<f64> = args
        .iter()
        .filter_map(|a| {
            a.strip_prefix("rate=")
                .map(|v| v.parse().expect("rate=NUMBER"))
        })
        .collect();
    if rates.is_empty() {
        rates = vec![1e-4, 1e-5, 1e-6];
    }
    let tolerance = args
        .iter()
        .find_map(|a| {
            a.strip_prefix("tol=")
                .map(|v| v.parse().expect("tol=NUMBER"))
        })
        .unwrap_or(durian_sim::params::DEFAULT_STEP_TOLERANCE);
    let norm = args
        .iter()
        .find_map(|a| a.strip_prefix("norm="))
        .map(|v| <ErrorNorm as clap::ValueEnum>::from_str(v, false).expect("norm=max or norm=rms"));
    let window_given: Option<f64> = args.iter().find_map(|a| {
        a.strip_prefix("window=")
            .map(|v| v.parse().expect("window=STRAIN"))
    });
    println!(
        "{:>6} {:>8} {:>8} {:>14} {:>14} {:>10} {:>10} {:>8} {:>8}",
        "N",
        "gdot",
        "window",
        "Heun eval/str",
        "RKC eval/str",
        "Heun s/str",
        "RKC s/str",
        "evals x",
        "wall x"
    );
    for &n in &sizes {
        for &gdot in &rates {
            let (mut base, start) = one_thread(n, gdot, tolerance);
            if let Some(norm) = norm {
                base.step_norm = norm;
            }
            // Past the transient of the first shear.
            let (sheared, strain0) = shear(&base, Integrator::Rkc, start, 0.0, 0.3).0;
            let window = window_given.unwrap_or(1e5 * 0.1 * gdot * 1240.0 / n as f64);
            let ((_, _), heun) = shear(&base, Integrator::Heun, sheared.clone(), strain0, window);
            let ((_, _), rkc) = shear(&base, Integrator::Rkc, sheared, strain0, window);
            println!(
                "{n:>6} {gdot:>8.0e} {window:>8.0e} {:>14.4e} {:>14.4e} {:>10.1} {:>10.1} {:>8.1} {:>8.1}",
                heun.0 / window,
                rkc.0 / window,
                heun.1 / window,
                rkc.1 / window,
                heun.0 / rkc.0,
                heun.1 / rkc.1
            );
        }
    }
}

/// Shears `sys` from `strain0` by `window` with mean drag's `integrator`:
/// the state reached and its strain, and (force evaluations, wall seconds).
fn shear(
    base: &SimParams,
    integrator: Integrator,
    sys: System,
    strain0: f64,
    window: f64,
) -> ((System, f64), (f64, f64)) {
    let (sys, strain, out) = common::shear(base, (Drag::Mean, integrator), sys, strain0, window);
    let evals = match &out.step_stats {
        Some(st) => st.force_evaluations as f64,
        None => (integrator.evaluations_per_step() * out.steps) as f64,
    };
    ((sys, strain), (evals, out.wall.as_secs_f64()))
}
