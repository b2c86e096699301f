//! What a unit of strain costs: wall time (the run loop's, one thread),
//! force evaluations and velocity solves per unit strain, for pair drag's
//! two integrators beside mean drag's default, in one run of the bench.
//!
//!     cargo bench --profile release -p durian-sim --bench per_strain [-- N ...] [rate=GDOT ...] [tol=TOL] [mean-rkc]
//!
//! For each size (default 1240 4960 19840) and rate (default 1e-2 1e-3
//! 1e-4) the FIRE packing of seed 1 is sheared by mean drag (RKC) to strain
//! 0.2; from there each candidate shears 0.05 of its own (its start-up
//! transient, not timed) and then the timed window (0.2 strain at 1e-2,
//! 0.1 at 1e-3, 0.02 at 1e-4; below 3e-5 0.005 of each). Candidates: pair drag at the fixed step
//! (Euler, dt = 0.05 scaled down above 1e-3: the default before the adaptive
//! integrator), pair drag under RKC (`tol=`, default 1e-3, samples as the
//! default), and mean drag's default (Heun, dt = 0.1 likewise scaled);
//! `mean-rkc` adds mean drag under RKC.

use durian_schema::choices::Drag;
use durian_sim::SimParams;
use durian_sim::mean_drag::Integrator;
use durian_sim::system::System;

mod common;
use common::one_thread;

/// One candidate's cost over the window: per unit strain.
struct Cost {
    wall: f64,
    evaluations: f64,
    solves: f64,
    /// The factor's rank-one updates (contacts opened or closed in it).
    updates: f64,
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut sizes: Vec<u64> = args.iter().filter_map(|a| a.parse().ok()).collect();
    if sizes.is_empty() {
        sizes = vec![1240, 4960, 19840];
    }
    let value = |key: &str| {
        args.iter()
            .filter_map(|a| a.strip_prefix(key).map(|v| v.parse::<f64>().expect(key)))
            .collect::<Vec<f64>>()
    };
    let mut rates = value("rate=");
    if rates.is_empty() {
        rates = vec![1e-2, 1e-3, 1e-4];
    }
    let tolerance = value("tol=")
        .first()
        .copied()
        .unwrap_or(durian_sim::params::DEFAULT_STEP_TOLERANCE);
    let mut candidates = vec![
        ("pair euler", Drag::Pair, Integrator::Euler),
        ("pair rkc", Drag::Pair, Integrator::Rkc),
        ("mean heun", Drag::Mean, Integrator::Heun),
    ];
    if args.iter().any(|a| a == "mean-rkc") {
        candidates.push(("mean rkc", Drag::Mean, Integrator::Rkc));
    }
    println!(
        "{:>6} {:>6} {:>11} {:>10} {:>12} {:>12} {:>12}",
        "N", "gdot", "candidate", "s/strain", "evals/strain", "solves/strain", "updates/strain"
    );
    for &n in &sizes {
        for &gdot in &rates {
            let (base, start) = one_thread(n, gdot, tolerance);
            let (sheared, strain0) = shear(&base, (Drag::Mean, Integrator::Rkc), start, 0.0, 0.2).0;
            // (Its own transient, then the timed window.)
            let (settle, window) = if gdot > 3e-3 {
                (0.05, 0.2)
            } else if gdot > 3e-4 {
                (0.05, 0.1)
            } else if gdot > 3e-5 {
                (0.05, 0.02)
            } else {
                (0.005, 0.005)
            };
            let mut walls = Vec::new();
            for &(name, drag, integrator) in &candidates {
                let law = (drag, integrator);
                let (own, strain1) = shear(&base, law, sheared.clone(), strain0, settle).0;
                let (_, c) = shear(&base, law, own, strain1, window);
                println!(
                    "{n:>6} {gdot:>6.0e} {name:>11} {:>10.2} {:>12.4e} {:>12.4e} {:>12.4e}",
                    c.wall, c.evaluations, c.solves, c.updates
                );
                walls.push((name, c.wall));
            }
            let of = |name: &str| walls.iter().find(|w| w.0 == name).map(|w| w.1).unwrap();
            println!(
                "{n:>6} {gdot:>6.0e} {:>11} pair rkc / mean heun = {:.2}, pair rkc / pair euler = {:.2}",
                "ratios",
                of("pair rkc") / of("mean heun"),
                of("pair rkc") / of("pair euler"),
            );
        }
    }
}

/// Shears `sys` from `strain0` by `window` with the drag law and
/// integrator: the state reached and its strain, and the cost per unit
/// strain.
fn shear(
    base: &SimParams,
    law: (Drag, Integrator),
    sys: System,
    strain0: f64,
    window: f64,
) -> ((System, f64), Cost) {
    let (sys, strain, out) = common::shear(base, law, sys, strain0, window);
    let steps = out.steps as f64;
    let (evaluations, solves) = match (&out.step_stats, law.0) {
        (Some(st), _) => (st.force_evaluations as f64, st.velocity_solves as f64),
        // A fixed step: pair drag's Euler solves once a step.
        (None, drag) => (
            law.1.evaluations_per_step() as f64 * steps,
            if drag == Drag::Pair { steps } else { 0.0 },
        ),
    };
    let cost = Cost {
        wall: out.wall.as_secs_f64() / window,
        evaluations: evaluations / window,
        solves: solves / window,
        updates: out.factor_updates as f64 / window,
    };
    ((sys, strain), cost)
}
