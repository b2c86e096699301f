//! What the benches share: the relaxed packing they start from.

use durian_schema::choices::Drag;
use durian_sim::checkpoint::{self, Header};
use durian_sim::lees_edwards::Cell;
use durian_sim::mean_drag::Integrator;
use durian_sim::run::{Control, Discard, Outcome};
use durian_sim::system::System;
use durian_sim::{SimParams, Simulation, packing};

/// The FIRE packing of seed 1, kept between runs of the bench (relaxing
/// 19840 disks takes a minute; profiles should see the shear, not that).
pub fn relaxed_packing(base: &SimParams, n: usize, l: f64) -> System {
    let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("bench-packing-{}-{n}.ck", packing::PACKING_VERSION));
    if let Ok(ck) = checkpoint::read(&path) {
        return System::new(
            Cell::new(ck.header.lx, ck.header.ly, 0.0),
            ck.x,
            ck.y,
            ck.radius,
            base.model(),
        );
    }
    let radii = packing::bidisperse_radii(n, 0.5, 0.7, 0.5);
    let mut sys = packing::random_system(radii, l, 1, base.model());
    sys.set_threads(2);
    packing::relax(&mut sys, 1e-9, 1_000_000, false);
    let header = Header {
        step: 0,
        strain: 0.0,
        n,
        lx: sys.cell.lx,
        ly: sys.cell.ly,
        params: serde_json::Value::Null,
        run_id: "bench".into(),
        start_time_unix_ns: 0,
        step_stats: None,
    };
    checkpoint::write(&path, &header, &sys).expect("cache the bench packing");
    sys
}

// (Each bench uses what it needs of this module.)
#[allow(dead_code)]
/// The parameters of a bench run at `n` particles and `gdot` on one thread
/// (no checkpoints, RKC at `tolerance`), and the relaxed packing of seed 1.
pub fn one_thread(n: u64, gdot: f64, tolerance: f64) -> (SimParams, System) {
    let base = SimParams {
        n: Some(n),
        shear_rate: gdot,
        threads: Some(1),
        checkpoint_strain: 0.0,
        step_tolerance: tolerance,
        ..Default::default()
    };
    let res = base.resolve().unwrap();
    let start = relaxed_packing(&base, res.n, res.l);
    (base, start)
}

/// Shears `sys` from `strain0` by `window` with the drag law and integrator
/// (frames as a run records them, into no sink): the state reached, its
/// strain, and what the run loop counted (its wall time excludes set-up).
// (Each bench uses what it needs of this module.)
#[allow(dead_code)]
pub fn shear(
    base: &SimParams,
    (drag, integrator): (Drag, Integrator),
    sys: System,
    strain0: f64,
    window: f64,
) -> (System, f64, Outcome) {
    let mut p = base.clone();
    p.drag = drag;
    p.integrator = Some(integrator);
    p.strain = window;
    let mut sim = Simulation::with_system(&p, sys, strain0, "bench".into()).unwrap();
    let out = sim.run(&mut Discard, &Control::default()).unwrap();
    assert_eq!(out.end.reason, "completed", "{}", out.end.message);
    let strain = sim.sys.cell.strain;
    (sim.sys, strain, out)
}
