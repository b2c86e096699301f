//! Simulator throughput in particle-steps per second, stress every step.
//!
//!     cargo bench -p durian-sim --bench sim [-- QUICK]
//!
//! For N = 1240, 4960, 19840 (the thesis's sizes at phi = 0.9): mean drag
//! with Euler and Heun, pair drag (massless); 1 and 2 threads; with the MCAP
//! log (frames every 1e-3 strain at gdot = 1e-3) and without. Each packing is
//! made once (FIRE) and every configuration starts from it.

use durian_schema::mcap_log::{LogWriter, WriterOptions};
use durian_sim::mean_drag::Integrator;
use durian_sim::params::Drag;
use durian_sim::run::{Control, Discard, LogSink};
use durian_sim::{SimParams, Simulation, packing};
use std::time::Instant;

fn main() {
    let quick = std::env::args().any(|a| a == "QUICK");
    let sizes: &[u64] = if quick { &[1240] } else { &[1240, 4960, 19840] };
    let dir = std::env::temp_dir().join(format!("durian-sim-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    println!(
        "{:>6} {:>10} {:>7} {:>5} {:>8} {:>14}",
        "N", "law", "threads", "log", "steps", "particle-steps/s"
    );
    for &n in sizes {
        let base = SimParams {
            n: Some(n),
            shear_rate: 1e-3,
            threads: Some(1),
            checkpoint_strain: 0.0,
            ..Default::default()
        };
        let res = base.resolve().unwrap();
        let radii = packing::bidisperse_radii(res.n, 0.5, 0.7, 0.5);
        let mut sys = packing::random_system(radii, res.l, 1, base.model());
        sys.set_threads(2);
        packing::relax(&mut sys, 1e-9, 1_000_000, false);
        // About two seconds per configuration for mean drag on one core.
        let budget = 4e7_f64;
        for (label, drag, integrator) in [
            ("MD-Euler", Drag::Mean, Some(Integrator::Euler)),
            ("MD-Heun", Drag::Mean, Some(Integrator::Heun)),
            ("PD", Drag::Pair, None),
        ] {
            for threads in [1usize, 2] {
                for log in [false, true] {
                    let cost = if drag == Drag::Pair {
                        20.0
                    } else if integrator == Some(Integrator::Heun) {
                        2.0
                    } else {
                        1.0
                    };
                    let steps = ((budget / cost / n as f64) as u64).max(50);
                    let mut p = base.clone();
                    p.drag = drag;
                    p.integrator = integrator;
                    p.threads = Some(threads);
                    p.steps = Some(steps);
                    let mut sim =
                        Simulation::with_system(&p, sys.clone(), 0.0, "bench".into()).unwrap();
                    let t = Instant::now();
                    let outcome = if log {
                        let writer =
                            LogWriter::create(dir.join("bench.mcap"), WriterOptions::default())
                                .unwrap();
                        let mut sink = LogSink { writer };
                        let o = sim.run(&mut sink, &Control::default()).unwrap();
                        sink.writer.finish().unwrap();
                        o
                    } else {
                        sim.run(&mut Discard, &Control::default()).unwrap()
                    };
                    let rate = outcome.steps as f64 * n as f64 / t.elapsed().as_secs_f64();
                    println!(
                        "{n:>6} {label:>10} {threads:>7} {:>5} {steps:>8} {rate:>14.3e}",
                        if log { "on" } else { "off" }
                    );
                }
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
