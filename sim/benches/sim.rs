//! Simulator throughput in particle-steps per second, stress every step.
//!
//!     cargo bench --profile release -p durian-sim --bench sim [-- QUICK] [N ...] [LAW ...] [t1|t2] [nolog] [long] [best3] [skin=S]
//!
//! Arguments narrow the table: numbers pick sizes, `MD-Euler`, `MD-Heun` or
//! `PD`, `PD-mass` pick laws, `t1`/`t2` a thread count, `nolog` the runs without a log, `long`
//! ten times the steps (for profiles), `best3` the best of three runs,
//! `skin=S` another Verlet skin.
//!
//! For N = 1240, 4960, 19840 (the thesis's sizes at phi = 0.9): mean drag
//! with Euler and Heun, pair drag (massless, and `PD-mass` with m = 0.05);
//! 1 and 2 threads; the pair-drag rows also give the velocity solver's
//! iterations and factorisations per step; with the MCAP
//! log (frames every 1e-3 strain at gdot = 1e-3) and without. Each packing is
//! made once (FIRE) and every configuration starts from it.

use durian_schema::choices::Drag;
use durian_schema::mcap_log::{LogWriter, WriterOptions};
use durian_sim::mean_drag::Integrator;
use durian_sim::run::{Control, Discard, LogSink};
use durian_sim::system::System;
use durian_sim::{SimParams, Simulation};

mod common;
use common::relaxed_packing;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let quick = args.iter().any(|a| a == "QUICK");
    // The best of three runs of each configuration (the machine is shared).
    let repeats = if args.iter().any(|a| a == "best3") {
        3
    } else {
        1
    };
    // Ten times the steps, for profiles.
    let long = args.iter().any(|a| a == "long");
    let mut sizes: Vec<u64> = args.iter().filter_map(|a| a.parse().ok()).collect();
    if sizes.is_empty() {
        sizes = if quick {
            vec![1240]
        } else {
            vec![1240, 4960, 19840]
        };
    }
    let laws: Vec<&String> = args
        .iter()
        .filter(|a| a.contains('-') || a.starts_with("PD"))
        .collect();
    let thread_counts: Vec<usize> = match args.iter().find(|a| *a == "t1" || *a == "t2") {
        Some(t) => vec![t[1..].parse().unwrap()],
        None => vec![1, 2],
    };
    let skin: Option<f64> = args.iter().find_map(|a| {
        a.strip_prefix("skin=")
            .map(|v| v.parse().expect("skin=NUMBER"))
    });
    let logs: &[bool] = if args.iter().any(|a| a == "nolog") {
        &[false]
    } else {
        &[false, true]
    };
    let dir = std::env::temp_dir().join(format!("durian-sim-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    println!(
        "{:>6} {:>10} {:>7} {:>5} {:>8} {:>7} {:>14} {:>9} {:>9}",
        "N",
        "law",
        "threads",
        "log",
        "steps",
        "builds",
        "particle-steps/s",
        "iter/step",
        "fact/step  upd/step"
    );
    for &n in &sizes {
        let base = SimParams {
            n: Some(n),
            shear_rate: 1e-3,
            threads: Some(1),
            checkpoint_strain: 0.0,
            ..Default::default()
        };
        let base = SimParams {
            skin: skin.unwrap_or(base.skin),
            ..base
        };
        let res = base.resolve().unwrap();
        let sys = relaxed_packing(&base, res.n, res.l);
        if std::env::var_os("DURIAN_BENCH_LIST").is_some() {
            let mut probe = sys.clone();
            let t = probe.forces();
            let nl = &probe.neighbors;
            eprintln!(
                "N = {n}: {:.2} entries, {:.2} contacts per particle; {:.1}% of entries cross blocks",
                nl.list.len() as f64 / n as f64,
                t.contacts as f64 / n as f64,
                100.0 * nl.cross_into.len() as f64 / nl.list.len() as f64
            );
        }
        // About two seconds per configuration for mean drag on one core.
        let budget = if long { 4e8 } else { 4e7_f64 };
        for (label, drag, integrator) in [
            ("MD-Euler", Drag::Mean, Some(Integrator::Euler)),
            ("MD-Heun", Drag::Mean, Some(Integrator::Heun)),
            ("PD", Drag::Pair, None),
            ("PD-mass", Drag::Pair, None),
        ] {
            if !laws.is_empty() && !laws.iter().any(|l| *l == label) {
                continue;
            }
            let mut runs = Vec::new();
            for &threads in &thread_counts {
                for &log in logs {
                    let cost = if drag == Drag::Pair {
                        8.0
                    } else if integrator == Some(Integrator::Heun) {
                        2.0
                    } else {
                        1.0
                    };
                    let steps = ((budget / cost / n as f64) as u64).max(50);
                    let mut p = base.clone();
                    p.drag = drag;
                    if label == "PD-mass" {
                        p.mass = PD_MASS;
                    }
                    p.integrator = integrator;
                    p.threads = Some(threads);
                    p.steps = Some(steps);
                    runs.push((p, log, Measured::default()));
                }
            }
            // Repeats go round all configurations of a law, so that a slow
            // spell of the machine does not fall on one of them only.
            for _ in 0..repeats {
                for (p, log, best) in &mut runs {
                    let m = measure(p, &sys, log.then_some(&dir));
                    if m.rate > best.rate {
                        *best = m;
                    }
                }
            }
            for (p, log, m) in &runs {
                let steps = p.steps.unwrap();
                let solver = if drag == Drag::Pair {
                    format!(
                        "{:>9.2} {:>9.4} {:>9.3}",
                        m.iterations as f64 / steps as f64,
                        m.factorizations as f64 / steps as f64,
                        m.updates as f64 / steps as f64
                    )
                } else {
                    String::new()
                };
                println!(
                    "{n:>6} {label:>10} {:>7} {:>5} {steps:>8} {:>7} {:>14.3e} {solver}",
                    p.threads.unwrap(),
                    if *log { "on" } else { "off" },
                    m.builds,
                    m.rate,
                );
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Pair drag's mass in the `PD-mass` rows (overdamped: m / b << the
/// contact time 1 / k).
const PD_MASS: f64 = 0.05;

/// What one run measured.
#[derive(Default)]
struct Measured {
    /// Particle-steps per second.
    rate: f64,
    /// Neighbour-list builds.
    builds: u64,
    /// Pair drag: velocity-solver iterations and factorisations.
    iterations: u64,
    factorizations: u64,
    updates: u64,
}

/// One run from `sys`, with a log in `log_dir`.
fn measure(p: &SimParams, sys: &System, log_dir: Option<&std::path::PathBuf>) -> Measured {
    let n = sys.n() as f64;
    let mut sim = Simulation::with_system(p, sys.clone(), 0.0, "bench".into()).unwrap();
    let t = Instant::now();
    let outcome = match log_dir {
        Some(dir) => {
            let writer =
                LogWriter::create(dir.join("bench.mcap"), WriterOptions::default()).unwrap();
            let mut sink = LogSink { writer };
            let o = sim.run(&mut sink, &Control::default()).unwrap();
            sink.writer.finish().unwrap();
            o
        }
        None => sim.run(&mut Discard, &Control::default()).unwrap(),
    };
    Measured {
        rate: outcome.steps as f64 * n / t.elapsed().as_secs_f64(),
        builds: outcome.neighbor_builds,
        iterations: outcome.solver_iterations,
        factorizations: outcome.factorizations,
        updates: outcome.factor_updates,
    }
}
