//! The physics of the simulator, each test able to fail: forces against
//! the energy, Newton's third law, Lees-Edwards across the flip, affine
//! advection, relaxation, the dissipation sum rule, pair-drag force balance,
//! determinism.

use durian_schema::choices::Drag;
use durian_schema::v1::{Frame, Observables, RunEnd, RunInfo};
use durian_sim::contacts::ContactLaw;
use durian_sim::drag::DragLaw;
use durian_sim::lees_edwards::Cell;
use durian_sim::mean_drag::{Integrator, MeanDrag};
use durian_sim::pair_drag::PairDrag;
use durian_sim::rkc::{ErrorNorm, Rkc};
use durian_sim::run::{Control, Sink, SinkError};
use durian_sim::system::{Model, System};
use durian_sim::{SimParams, Simulation, packing};

/// A dense random (unrelaxed) configuration: many overlaps of all sizes.
fn dense(n: usize, strain: f64, law: ContactLaw, seed: u64) -> System {
    let radii = packing::bidisperse_radii(n, 0.5, 0.7, 0.5);
    let l = packing::side_for(&radii, 0.9);
    let model = Model {
        law,
        k: 1.0,
        b: 1.0,
        skin: 0.3,
    };
    let mut sys = packing::random_system(radii, l, seed, model);
    sys.cell.set_strain(strain);
    sys.wrap_all();
    sys
}

/// The strains of the tilts -0.49, 0, 0.3 and 0.5 (of L), and just after the flip.
const STRAINS: [f64; 5] = [-0.49, 0.0, 0.3, 0.5, 0.5 + 1e-7];

#[test]
fn forces_are_minus_the_energy_gradient() {
    for law in [ContactLaw::Harmonic, ContactLaw::Hertz] {
        for strain in STRAINS {
            let mut sys = dense(150, strain, law, 3);
            sys.forces();
            let (fx, fy) = (sys.fx.clone(), sys.fy.clone());
            let h = 1e-6;
            let mut checked = 0;
            for i in (0..sys.n()).step_by(7) {
                for axis in 0..2 {
                    fn coord(s: &mut System, axis: usize) -> &mut Vec<f64> {
                        if axis == 0 { &mut s.x } else { &mut s.y }
                    }
                    coord(&mut sys, axis)[i] += h;
                    let up = sys.energy();
                    coord(&mut sys, axis)[i] -= 2.0 * h;
                    let down = sys.energy();
                    coord(&mut sys, axis)[i] += h;
                    let numeric = -(up - down) / (2.0 * h);
                    let analytic = if axis == 0 { fx[i] } else { fy[i] };
                    assert!(
                        (numeric - analytic).abs() < 1e-6 * analytic.abs().max(1e-2),
                        "{law:?} strain {strain} particle {i} axis {axis}: {numeric} vs {analytic}"
                    );
                    checked += (analytic != 0.0) as usize;
                }
            }
            assert!(checked > 20, "the configuration has contacts");
        }
    }
}

#[test]
fn newtons_third_law() {
    for law in [ContactLaw::Harmonic, ContactLaw::Hertz] {
        for strain in STRAINS {
            let mut sys = dense(400, strain, law, 5);
            let t = sys.forces();
            assert!(t.contacts > 400);
            let sx: f64 = sys.fx.iter().sum();
            let sy: f64 = sys.fy.iter().sum();
            let scale: f64 = sys.fx.iter().map(|f| f.abs()).sum();
            assert!(
                sx.abs() < 1e-13 * scale && sy.abs() < 1e-13 * scale,
                "{sx} {sy} of {scale}"
            );
        }
    }
}

#[test]
fn a_flip_changes_nothing_physical() {
    for law in [ContactLaw::Harmonic, ContactLaw::Hertz] {
        let mut before = dense(400, 0.5, law, 9);
        assert_eq!(before.cell.tilt, before.cell.lx / 2.0);
        let tb = before.forces();
        // The same lattice of images, described with the flipped Bravais vector.
        let mut after = before.clone();
        after.cell.tilt = -after.cell.lx / 2.0;
        after.wrap_all();
        after.neighbors = durian_sim::neighbors::Neighbors::new(0.3);
        let ta = after.forces();
        assert_eq!(ta.contacts, tb.contacts);
        assert!((ta.energy - tb.energy).abs() < 1e-12 * tb.energy);
        for (a, b) in [
            (ta.virial_xx, tb.virial_xx),
            (ta.virial_xy, tb.virial_xy),
            (ta.virial_yy, tb.virial_yy),
        ] {
            assert!((a - b).abs() < 1e-12 * tb.virial_xx.abs(), "{a} {b}");
        }
        for i in 0..before.n() {
            assert!((before.fx[i] - after.fx[i]).abs() < 1e-12);
            assert!((before.fy[i] - after.fy[i]).abs() < 1e-12);
        }
    }
}

/// Frames and observables collected in memory.
#[derive(Default)]
struct Collect {
    info: Option<RunInfo>,
    observables: Vec<Observables>,
    frames: Vec<Frame>,
    end: Option<RunEnd>,
}

impl Sink for Collect {
    fn run_info(&mut self, info: &RunInfo) -> Result<(), SinkError> {
        self.info = Some(info.clone());
        Ok(())
    }
    fn observables(&mut self, o: &Observables) -> Result<(), SinkError> {
        self.observables.push(*o);
        Ok(())
    }
    fn frame(&mut self, f: &Frame) -> Result<(), SinkError> {
        self.frames.push(f.clone());
        Ok(())
    }
    fn end(&mut self, e: &RunEnd) -> Result<(), SinkError> {
        self.end = Some(e.clone());
        Ok(())
    }
}

#[test]
fn a_dilute_gas_is_carried_by_the_affine_flow() {
    for (drag, law) in [
        (
            Drag::Mean,
            Box::new(MeanDrag::new(Integrator::Heun)) as Box<dyn DragLaw>,
        ),
        (Drag::Mean, Box::new(MeanDrag::new(Integrator::Euler))),
        (Drag::Pair, Box::new(PairDrag::new(0.0, 0.1, 1e-4, 1e-8))),
    ] {
        let l = 30.0;
        let n = 25;
        let (x0, y0): (Vec<f64>, Vec<f64>) = (0..n)
            .map(|i| (-14.0 + 5.9 * (i % 5) as f64, -14.0 + 5.9 * (i / 5) as f64))
            .unzip();
        let mut sys = System::new(
            Cell::new(l, l, 0.0),
            x0.clone(),
            y0.clone(),
            vec![0.5; n],
            Model {
                law: ContactLaw::Harmonic,
                k: 1.0,
                b: 1.0,
                skin: 0.3,
            },
        );
        let mut law = law;
        let (gdot, dt) = (1e-2, 0.1);
        // Strain 2.3: four flips.
        for step in 0..2300u64 {
            let e = law.evaluate(&mut sys, gdot, step).unwrap();
            assert_eq!(e.totals.contacts, 0);
            law.advance(&mut sys, gdot, dt, gdot * dt * (step + 1) as f64);
        }
        let strain = sys.cell.strain;
        assert!((strain - 2.3).abs() < 1e-12);
        for i in 0..n {
            assert_eq!((sys.ux[i], sys.uy[i]), (0.0, 0.0), "{drag:?}");
            assert_eq!(sys.y[i], y0[i]);
            // x advanced by strain * y, modulo the cell.
            let expected = x0[i] + strain * y0[i];
            let d = sys.x[i] - expected;
            assert!(
                (d - l * (d / l).round()).abs() < 1e-9,
                "{drag:?} particle {i}: {d}"
            );
        }
    }
}

#[test]
fn relaxation_lowers_the_energy_to_a_force_free_packing() {
    let mut sys = dense(300, 0.0, ContactLaw::Harmonic, 11);
    let e0 = sys.forces().energy;
    let r = packing::relax(&mut sys, 1e-11, 1_000_000, true);
    assert!(r.energies.len() > 100);
    assert!(r.energies[0] < e0);
    for w in r.energies.windows(2) {
        assert!(w[1] <= w[0] * (1.0 + 1e-13), "{} -> {}", w[0], w[1]);
    }
    assert!(r.max_force <= 1e-11, "{}", r.max_force);
    sys.forces();
    let worst = sys
        .fx
        .iter()
        .chain(&sys.fy)
        .fold(0.0f64, |m, f| m.max(f.abs()));
    assert!(worst <= 1e-11);
    // Jammed (phi = 0.9 > 0.84): a packing with contacts and stored energy, not a gas.
    assert!(r.energy > 0.0 && sys.forces().contacts > 300);
}

fn params(drag: Drag, n: u64, gdot: f64, strain: f64) -> SimParams {
    SimParams {
        n: Some(n),
        drag,
        shear_rate: gdot,
        strain,
        threads: Some(1),
        checkpoint_strain: 0.0,
        run_id: Some("test".into()),
        ..Default::default()
    }
}

fn run(p: &SimParams) -> Collect {
    let mut sim = Simulation::prepare(p).unwrap();
    let mut c = Collect::default();
    let out = sim.run(&mut c, &Control::default()).unwrap();
    assert_eq!(out.end.reason, "completed", "{}", out.end.message);
    c
}

/// Power balance per run: sum Q dt = sum gdot L^2 sigma_tot dt - (U_end - U_0)
/// (trapezoid), and the steady-state sum rule <Gamma> = L^2 <sigma_tot>, with
/// sigma_tot = sigma_xy + sigma_drag_xy (the drag part is zero for mean drag).
fn sum_rule(c: &Collect, from_strain: f64) -> (f64, f64, f64) {
    let info = c.info.as_ref().unwrap();
    let area = info.lx * info.ly;
    let obs = &c.observables;
    let mut q = 0.0;
    let mut w = 0.0;
    for pair in obs.windows(2) {
        // (Observables need not come every step.)
        let dt = pair[1].time - pair[0].time;
        q += 0.5 * (pair[0].dissipation + pair[1].dissipation) * dt;
        let total = |o: &Observables| o.sigma_xy + o.sigma_drag_xy;
        w += 0.5 * (total(&pair[0]) + total(&pair[1])) * area * info.shear_rate * dt;
    }
    let du = obs.last().unwrap().energy - obs[0].energy;
    let balance = (q - (w - du)) / q;
    let steady: Vec<&Observables> = obs.iter().filter(|o| o.strain >= from_strain).collect();
    let gamma = steady.iter().map(|o| o.gamma).sum::<f64>() / steady.len() as f64;
    let virial = steady
        .iter()
        .map(|o| (o.sigma_xy + o.sigma_drag_xy) * area)
        .sum::<f64>()
        / steady.len() as f64;
    (balance, gamma, virial)
}

#[test]
fn mean_drag_dissipation_sum_rule() {
    let c = run(&params(Drag::Mean, 600, 1e-2, 1.5));
    let (balance, gamma, virial) = sum_rule(&c, 0.5);
    assert!(balance.abs() < 5e-3, "power balance off by {balance}");
    let rel = (gamma - virial) / virial;
    assert!(
        rel.abs() < 0.02,
        "<Gamma> = {gamma}, L^2 <sigma_xy> = {virial}: {rel}"
    );
}

#[test]
fn pair_drag_dissipation_sum_rule() {
    for integrator in [Integrator::Euler, Integrator::Rkc] {
        let mut p = params(Drag::Pair, 600, 1e-2, 1.5);
        p.integrator = Some(integrator);
        pair_drag_sum_rule(&run(&p), integrator);
    }
}

fn pair_drag_sum_rule(c: &Collect, integrator: Integrator) {
    // Every step's solve is in the observables: converged, and not trivially.
    let worst = c
        .observables
        .iter()
        .map(|o| o.solver_residual)
        .fold(0.0, f64::max);
    assert!(
        worst > 0.0 && worst < 1e-7,
        "{integrator}: largest residual {worst}"
    );
    assert!(c.observables.iter().any(|o| o.solver_iterations > 0));
    let (balance, gamma, virial) = sum_rule(c, 0.5);
    let elastic: f64 = c
        .observables
        .iter()
        .filter(|o| o.strain >= 0.5)
        .map(|o| o.sigma_xy)
        .sum::<f64>()
        / c.observables.iter().filter(|o| o.strain >= 0.5).count() as f64;
    eprintln!(
        "PD {integrator}: balance {balance}, <Gamma> {gamma}, L^2<sigma_tot> {virial}, L^2<sigma_xy> elastic only {}",
        elastic * c.info.as_ref().unwrap().lx.powi(2)
    );
    assert!(
        balance.abs() < 5e-3,
        "{integrator}: power balance off by {balance}"
    );
    let rel = (gamma - virial) / virial;
    assert!(
        rel.abs() < 0.02,
        "{integrator}: <Gamma> = {gamma}, L^2 <sigma_xy> = {virial}: {rel}"
    );
}

#[test]
fn the_displacement_integrated_is_the_appendix_a_rule_step_by_step() {
    // The non-affine displacement is defined (the thesis's appendix A) from
    // positions: u_x = dx - gdot dt (y1 + dy / 2), dx taken to the nearest
    // image. Every integrator must integrate that u, so that u rebuilt from
    // frames taken every step (a LAMMPS dump) is the simulator's. Across
    // the flip at strain 1/2, through contacts opening and closing.
    let mut start = dense(200, 0.45, ContactLaw::Harmonic, 29);
    packing::relax(&mut start, 1e-8, 100_000, false);
    let rkc = || {
        let mut law = MeanDrag::adaptive(Rkc::new(1e-3, ErrorNorm::Max));
        law.rkc_mut().unwrap().fixed_step = Some(0.1);
        law
    };
    let laws: [(&str, Box<dyn DragLaw>, f64); 5] = [
        ("heun", Box::new(MeanDrag::new(Integrator::Heun)), 0.1),
        ("euler", Box::new(MeanDrag::new(Integrator::Euler)), 0.1),
        ("rkc", Box::new(rkc()), 0.1),
        (
            "pair",
            Box::new(PairDrag::new(0.0, 0.05, 1e-4, 1e-12)),
            0.05,
        ),
        (
            "pair, mass",
            Box::new(PairDrag::new(0.05, 0.05, 1e-4, 1e-12)),
            0.05,
        ),
    ];
    let gdot = 1e-2;
    for (name, mut law, dt) in laws {
        let mut sys = start.clone();
        let steps = (0.1 / (gdot * dt)).round() as u64;
        let (mut worst, mut largest_u) = (0f64, 0f64);
        for step in 0..steps {
            let before = sys.clone();
            law.evaluate(&mut sys, gdot, step).unwrap();
            law.advance(&mut sys, gdot, dt, 0.45 + gdot * dt * (step + 1) as f64);
            for i in 0..sys.n() {
                let (dx, dy, _) = sys
                    .cell
                    .minimum_image(sys.x[i] - before.x[i], sys.y[i] - before.y[i]);
                let rule_x = dx - gdot * dt * (before.y[i] + 0.5 * dy);
                let (dux, duy) = (sys.ux[i] - before.ux[i], sys.uy[i] - before.uy[i]);
                worst = worst.max((rule_x - dux).abs()).max((dy - duy).abs());
                largest_u = largest_u.max(dux.hypot(duy));
            }
        }
        assert!(sys.cell.strain > 0.5, "{name}: the run must cross the flip");
        assert!(largest_u > 1e-5, "{name}: nothing moved ({largest_u})");
        assert!(
            worst < 1e-12,
            "{name}: step displacement and rule differ by {worst:e} (steps up to {largest_u:e})"
        );
    }
}

#[test]
fn pair_drag_velocities_balance_the_forces() {
    for mass in [0.0, 0.05] {
        let mut sys = dense(400, 0.3, ContactLaw::Harmonic, 13);
        packing::relax(&mut sys, 1e-6, 100_000, false);
        let mut law = PairDrag::new(mass, 0.05, 1e-4, 1e-12);
        for step in 0..30 {
            let e = law.evaluate(&mut sys, 1e-3, step).unwrap();
            let residual = law.force_balance_residual(&sys, 1e-3);
            assert!(
                residual <= 1e-11,
                "mass {mass} step {step}: residual {residual}"
            );
            assert!(e.iterations > 0 || step > 0);
            law.advance(&mut sys, 1e-3, 0.05, 0.3 + 1e-3 * 0.05 * (step + 1) as f64);
        }
    }
}

/// A run of `p` that checkpoints (every `p.checkpoint_strain`), then the
/// same run resumed from its last checkpoint: the whole run, its outcome,
/// and the samples of the resumed part, after checking that they are the
/// whole run's from the checkpoint on, bit for bit.
fn run_and_resume(p: &SimParams, tag: &str) -> (Collect, durian_sim::Outcome, Collect) {
    let dir = std::env::temp_dir().join(format!("durian-resume-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let ck = dir.join("checkpoint.bin");
    let mut whole = Collect::default();
    let control = Control {
        checkpoint: Some(ck.clone()),
        ..Control::default()
    };
    let mut sim = Simulation::prepare(p).unwrap();
    let out = sim.run(&mut whole, &control).unwrap();
    assert_eq!(out.end.reason, "completed");
    let checkpoint = durian_sim::checkpoint::read(&ck).unwrap();
    let from = checkpoint.header.step;
    assert!(from > 0 && from < out.steps, "{tag}: checkpoint at {from}");
    let mut resumed = Collect::default();
    let mut sim = Simulation::from_checkpoint(checkpoint, whole.info.clone().unwrap()).unwrap();
    sim.run(&mut resumed, &Control::default()).unwrap();
    let tail: Vec<_> = whole
        .observables
        .iter()
        .filter(|o| o.step >= from)
        .collect();
    assert_eq!(tail.len(), resumed.observables.len());
    for (a, b) in tail.iter().zip(&resumed.observables) {
        assert_eq!(**a, *b, "{tag}: step {} differs after resume", a.step);
    }
    let _ = std::fs::remove_dir_all(&dir);
    (whole, out, resumed)
}

#[test]
fn a_pair_drag_run_resumed_from_a_checkpoint_goes_on_bit_for_bit() {
    // The velocity solve keeps a factor from step to step and updates it as
    // contacts change; the resumed run must make its factors at the same
    // steps, on the same Verlet lists.
    // (Massless under RKC too, the default: there the factor follows the
    // contacts of the stages.)
    for (mass, integrator) in [(0.0, Some(Integrator::Euler)), (0.0, None), (0.001, None)] {
        let mut p = params(Drag::Pair, 500, 1e-3, 0.05);
        p.mass = mass;
        p.integrator = integrator;
        p.checkpoint_strain = 0.02;
        let (_, out, _) = run_and_resume(&p, &format!("pd-{mass}-{integrator:?}"));
        assert!(out.factorizations > 2, "{}", out.factorizations);
    }
}

#[test]
fn trajectories_are_identical_across_runs_and_thread_counts() {
    for drag in [Drag::Mean, Drag::Pair] {
        let mut p = params(drag, 700, 1e-3, 0.02);
        let a = run(&p);
        let b = run(&p);
        p.threads = Some(2);
        let c = run(&p);
        assert_eq!(a.frames, b.frames, "{drag:?}: run to run");
        assert_eq!(a.frames, c.frames, "{drag:?}: 1 vs 2 threads");
        assert_eq!(a.observables, c.observables);
        assert!(a.frames.len() > 10);
    }
}

/// A small kick to a relaxed packing, then 400 unsheared steps of `law` at
/// `dt`: how much the dissipation of the kick's motion grew.
fn kick_growth(sys: &System, law: &mut dyn DragLaw, dt: f64) -> f64 {
    let mut s = sys.clone();
    for i in 0..s.n() {
        s.x[i] += 1e-6 * ((i * 37 % 11) as f64 - 5.0);
        s.y[i] += 1e-6 * ((i * 53 % 13) as f64 - 6.0);
    }
    let mut first = 0.0;
    let mut last = 0.0;
    for step in 0..400u64 {
        let e = law.evaluate(&mut s, 0.0, step).unwrap();
        if step == 0 {
            first = e.dissipation;
        }
        last = e.dissipation;
        law.advance(&mut s, 0.0, dt, 0.0);
    }
    last / first
}

#[test]
fn the_time_step_bound_is_where_mean_drag_turns_unstable() {
    let mut sys = dense(300, 0.0, ContactLaw::Harmonic, 17);
    packing::relax(&mut sys, 1e-12, 1_000_000, false);
    let bound = durian_sim::stability::mean_drag_dt_bound(&sys);
    assert!(bound > 0.1 && bound < 1.0, "{bound}");
    // Unsheared Euler after a kick: decays below the bound, grows above.
    let growth =
        |factor: f64| kick_growth(&sys, &mut MeanDrag::new(Integrator::Euler), factor * bound);
    assert!(growth(0.9) < 1.0, "stable just below the bound");
    assert!(growth(1.1) > 1e3, "unstable just above the bound");
}

#[test]
fn the_time_step_bound_is_where_pair_drag_turns_unstable() {
    let mut sys = dense(300, 0.0, ContactLaw::Harmonic, 17);
    packing::relax(&mut sys, 1e-12, 1_000_000, false);
    for mass in [0.0, 0.5] {
        let bound = durian_sim::stability::pair_drag_dt_bound(&sys, mass, 1e-4);
        assert!(bound > 0.2 && bound < 20.0, "mass {mass}: {bound}");
        let growth = |factor: f64| {
            let dt = factor * bound;
            kick_growth(&sys, &mut PairDrag::new(mass, dt, 1e-4, 1e-12), dt)
        };
        let (below, above) = (growth(0.9), growth(1.1));
        assert!(
            below < 1.0,
            "mass {mass}: grows by {below} just below the bound"
        );
        assert!(
            above > 1e3,
            "mass {mass}: grows by only {above} just above the bound"
        );
    }
}

/// The non-affine displacement after `span` of sheared mean drag from the
/// relaxed `start`, integrated by `law` in sampling intervals of `every`.
fn displacement_after(
    start: &System,
    law: &mut dyn DragLaw,
    gdot: f64,
    span: f64,
    every: f64,
) -> Vec<f64> {
    let mut sys = start.clone();
    let steps = (span / every).round() as u64;
    let strain0 = sys.cell.strain;
    for step in 0..steps {
        law.evaluate(&mut sys, gdot, step).unwrap();
        let next = strain0 + gdot * every * (step + 1) as f64;
        law.advance(&mut sys, gdot, every, next);
    }
    sys.ux.iter().chain(&sys.uy).copied().collect()
}

/// The largest difference of two displacement vectors.
fn largest_difference(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
}

/// The root mean square difference of two displacement vectors, per
/// particle (x and y interleaved).
fn rms_difference(a: &[f64], b: &[f64]) -> f64 {
    let sum: f64 = a.iter().zip(b).map(|(a, b)| (a - b) * (a - b)).sum();
    (2.0 * sum / a.len() as f64).sqrt()
}

/// RKC on either law at the local error `tol` (the largest over particles).
fn adaptive(drag: Drag, tol: f64) -> Box<dyn DragLaw> {
    adaptive_in(drag, tol, ErrorNorm::Max)
}

/// RKC on either law at the local error `tol` in the norm `norm`.
fn adaptive_in(drag: Drag, tol: f64, norm: ErrorNorm) -> Box<dyn DragLaw> {
    let rkc = Rkc::new(tol, norm);
    match drag {
        Drag::Mean => Box::new(MeanDrag::adaptive(rkc)),
        Drag::Pair => Box::new(PairDrag::adaptive(1e-4, 1e-12, rkc)),
    }
}

/// RKC with exactly steps of `tau` (no error control), on either law.
fn fixed_rkc(drag: Drag, tau: f64) -> Box<dyn DragLaw> {
    match drag {
        Drag::Mean => {
            let mut law = MeanDrag::adaptive(Rkc::new(1e-3, ErrorNorm::Max));
            law.rkc_mut().unwrap().fixed_step = Some(tau);
            Box::new(law)
        }
        Drag::Pair => {
            let mut law = PairDrag::adaptive(1e-4, 1e-12, Rkc::new(1e-3, ErrorNorm::Max));
            law.rkc_mut().unwrap().fixed_step = Some(tau);
            Box::new(law)
        }
    }
}

#[test]
fn rkc_is_second_order_and_its_error_falls_with_the_tolerance() {
    let mut start = dense(200, 0.0, ContactLaw::Harmonic, 23);
    packing::relax(&mut start, 1e-12, 1_000_000, false);
    for drag in [Drag::Mean, Drag::Pair] {
        rkc_order_and_tolerance(&start, drag);
    }
}

/// The RMS norm holds the particles' RMS error, not the largest, to the
/// tolerance: that falls with the tolerance as the largest does under the
/// max norm, within the same bound, in fewer steps than the max norm takes
/// (a rearrangement somewhere is diluted by the quieter rest of the box).
#[test]
fn under_the_rms_norm_the_rms_error_falls_with_the_tolerance() {
    let mut start = dense(200, 0.0, ContactLaw::Harmonic, 23);
    packing::relax(&mut start, 1e-12, 1_000_000, false);
    let rms = error_with_tolerance(&start, Drag::Mean, ErrorNorm::Rms);
    let max = error_with_tolerance(&start, Drag::Mean, ErrorNorm::Max);
    for (r, m) in rms.iter().zip(&max) {
        assert!(
            r.taken < m.taken,
            "tol {:e}: {} steps under the rms norm, {} under the max norm",
            r.tol,
            r.taken,
            m.taken
        );
    }
}

fn rkc_order_and_tolerance(start: &System, drag: Drag) {
    // The order, where the motion is smooth (no contact opens or closes):
    // the relaxation of a small kick, unsheared, in fixed steps of two
    // stages. Halving the step divides the error by 4. (Pair drag: the
    // kick is 10x smaller, as its relaxation is 5x slower and a contact
    // change would make its velocities jump.)
    let kick = if drag == Drag::Mean { 1e-4 } else { 1e-5 };
    let mut kicked = start.clone();
    for i in 0..kicked.n() {
        kicked.x[i] += kick * ((i * 37 % 11) as f64 - 5.0);
        kicked.y[i] += kick * ((i * 53 % 7) as f64 - 3.0);
    }
    let span = 20.0;
    // Heun at a small step, or (pair drag, whose fixed step is Euler's)
    // RKC's own at one.
    let fine = match drag {
        Drag::Mean => displacement_after(
            &kicked,
            &mut MeanDrag::new(Integrator::Heun),
            0.0,
            span,
            1e-3,
        ),
        Drag::Pair => displacement_after(&kicked, fixed_rkc(drag, 2e-3).as_mut(), 0.0, span, span),
    };
    let fixed = |tau: f64| {
        let mut law = fixed_rkc(drag, tau);
        let u = displacement_after(&kicked, law.as_mut(), 0.0, span, span);
        let st = law.step_stats().unwrap();
        assert_eq!(st.stages_last, 2, "{drag}: tau {tau}");
        assert_eq!(st.taken, (span / tau).round() as u64);
        largest_difference(&u, &fine)
    };
    let (e1, e2) = (fixed(0.1), fixed(0.05));
    let order = (e1 / e2).log2();
    assert!(
        (1.8..2.3).contains(&order),
        "{drag}: fixed-step errors {e1:e}, {e2:e}: order {order}"
    );
    error_with_tolerance(start, drag, ErrorNorm::Max);
}

/// One run under error control: its tolerance and steps.
struct Controlled {
    tol: f64,
    taken: u64,
}

/// Under error control, sheared, at tolerances 1e-3 .. 1e-6 in `norm`: the
/// error in that norm falls with the tolerance in more steps.
fn error_with_tolerance(start: &System, drag: Drag, norm: ErrorNorm) -> Vec<Controlled> {
    // Under error control, sheared (contacts open and close): the error
    // falls with the tolerance, in more steps. A second-order method held
    // at an error tol per step takes steps ~ tol^(1/3) and ends between tol
    // (errors damped) and tol^(2/3) (errors accumulated): measured here
    // ~tol^0.5 (mean drag; slopes 0.32 to 0.71), slopes 0.51 to 0.97
    // (pair drag).
    let (gdot, span) = (1e-3, 100.0);
    // (Pair drag: its own at a far tighter tolerance, as Euler would need
    // a million steps.)
    let reference = match drag {
        Drag::Mean => displacement_after(
            start,
            &mut MeanDrag::new(Integrator::Heun),
            gdot,
            span,
            5e-4,
        ),
        Drag::Pair => displacement_after(start, adaptive(drag, 1e-8).as_mut(), gdot, span, span),
    };
    let mut last: Option<(f64, u64)> = None;
    let mut runs = Vec::new();
    for tol in [1e-3, 1e-4, 1e-5, 1e-6] {
        let mut law = adaptive_in(drag, tol, norm);
        let u = displacement_after(start, law.as_mut(), gdot, span, span);
        let (rms, largest) = (
            rms_difference(&u, &reference),
            largest_difference(&u, &reference),
        );
        let err = match norm {
            ErrorNorm::Max => largest,
            ErrorNorm::Rms => rms,
        };
        let st = law.step_stats().unwrap();
        let taken = st.taken;
        eprintln!(
            "{drag}, {norm} norm: tol {tol:e}: error {err:e} (rms {rms:e}, largest {largest:e}) in {taken} steps"
        );
        runs.push(Controlled { tol, taken });
        if drag == Drag::Pair {
            // A solve per stage, and one per iteration of each estimate of
            // the spectral radius.
            assert!(st.velocity_solves >= st.force_evaluations - 1, "{st:?}");
        } else {
            assert_eq!(st.velocity_solves, 0);
        }
        if let Some((e, steps)) = last {
            let slope = (e / err).log10();
            assert!(
                (0.25..1.0).contains(&slope),
                "{drag}: tol {tol:e}: error {err:e} after {e:e} at 10x the tolerance (slope {slope})"
            );
            assert!(taken > steps, "tol {tol:e}: {taken} steps, {steps} at 10x");
        }
        assert!(err < 30.0 * tol, "{drag}: tol {tol:e}: error {err:e}");
        last = Some((err, taken));
    }
    runs
}

/// The mean of `value` over the observables from `from` on, and its
/// standard error from 8 block means.
fn steady_mean(c: &Collect, from: f64, value: impl Fn(&Observables) -> f64) -> (f64, f64) {
    let v: Vec<f64> = c
        .observables
        .iter()
        .filter(|o| o.strain >= from)
        .map(value)
        .collect();
    let block = v.len() / 8;
    let means: Vec<f64> = v
        .chunks_exact(block)
        .map(|b| b.iter().sum::<f64>() / block as f64)
        .collect();
    let m = means.iter().sum::<f64>() / means.len() as f64;
    let var = means.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (means.len() - 1) as f64;
    (m, (var / means.len() as f64).sqrt())
}

#[test]
fn a_slow_rkc_run_samples_at_exact_strains_and_agrees_with_the_fixed_step() {
    for drag in [Drag::Mean, Drag::Pair] {
        rkc_samples_and_steady_state(drag);
    }
}

/// RKC against the fixed step of `drag` (mean drag: Heun, dt = 0.1; pair
/// drag: Euler, dt = 0.05) at gdot = 1e-4, sampled at the same instants.
fn rkc_samples_and_steady_state(drag: Drag) {
    let gdot = 1e-4;
    let mut p = params(drag, 300, gdot, 0.6);
    p.frame_strain = 0.01;
    // The fixed step's observables at the instants RKC samples (every 1e-4
    // strain: 10 Heun steps, 20 Euler steps).
    let (every, evaluations_per_step, fixed) = match drag {
        Drag::Mean => (10, 2, Integrator::Heun),
        Drag::Pair => (20, 1, Integrator::Euler),
    };
    p.observable_interval = every;
    p.integrator = Some(fixed);
    let heun = run(&p);
    p.integrator = Some(Integrator::Rkc);
    p.observable_interval = 1;
    let rkc = run(&p);
    let info = rkc.info.as_ref().unwrap();
    assert_eq!(info.integrator, "rkc");
    assert!(
        (info.dt - 1.0).abs() < 1e-12,
        "sampling interval {}",
        info.dt
    );
    assert_eq!(
        info.step_tolerance,
        durian_sim::params::DEFAULT_STEP_TOLERANCE
    );
    // Samples and frames on the same instants as Heun's, to rounding.
    assert_eq!(rkc.observables.len(), heun.observables.len());
    for (a, b) in rkc.observables.iter().zip(&heun.observables) {
        assert!(
            (a.strain - b.strain).abs() < 1e-12,
            "{} vs {}",
            a.strain,
            b.strain
        );
    }
    assert_eq!(rkc.frames.len(), heun.frames.len());
    for (k, f) in rkc.frames.iter().enumerate() {
        assert!(
            (f.strain - 0.01 * k as f64).abs() < 1e-12,
            "frame {k} at {}",
            f.strain
        );
    }
    // Steps far longer than the explicit bound in the quiet stretches,
    // counted in the observables and the end record.
    let end = rkc.end.as_ref().unwrap();
    let last = rkc.observables.last().unwrap();
    assert_eq!(end.steps_taken, last.steps_taken);
    assert_eq!(end.dt_histogram.iter().sum::<u64>(), end.steps_taken);
    assert_eq!(end.dt_histogram.len(), end.dt_histogram_edges.len());
    let heun_evaluations = evaluations_per_step * heun.end.as_ref().unwrap().step;
    assert!(
        2 * end.force_evaluations < heun_evaluations,
        "{drag}: {} evaluations, the fixed step {heun_evaluations}",
        end.force_evaluations
    );
    // Pair drag: a solve per stage (and per iteration of a spectral-radius
    // estimate), counted like the steps.
    assert_eq!(end.velocity_solves, last.velocity_solves);
    match drag {
        Drag::Mean => assert_eq!(end.velocity_solves, 0),
        Drag::Pair => assert!(
            end.velocity_solves >= end.force_evaluations - 1,
            "{} solves, {} evaluations",
            end.velocity_solves,
            end.force_evaluations
        ),
    }
    // (The explicit bound here is about 0.2 for mean drag, 1.1 for pair
    // drag; steps reach the sampling interval, 1.)
    assert!(end.dt_max > 0.999 * info.dt, "longest step {}", end.dt_max);
    assert!(heun.observables.iter().all(|o| o.steps_taken == 0));
    // The same steady state: sigma_xy and <Gamma> within three combined
    // standard errors (here the trajectories stay close, so they agree to
    // far better), and the dissipation sum rule as Heun has it.
    for (name, value) in [
        (
            "sigma_xy",
            (|o: &Observables| o.sigma_xy) as fn(&Observables) -> f64,
        ),
        ("gamma", |o: &Observables| o.gamma),
    ] {
        let (a, ea) = steady_mean(&heun, 0.2, value);
        let (b, eb) = steady_mean(&rkc, 0.2, value);
        let z = (a - b) / (ea * ea + eb * eb).sqrt();
        eprintln!("{drag}: {name}: fixed step {a} +- {ea}, RKC {b} +- {eb}: z = {z}");
        assert!(
            z.abs() < 3.0,
            "{drag}: {name}: fixed step {a} +- {ea}, RKC {b} +- {eb}"
        );
    }
    let (balance, gamma, virial) = sum_rule(&rkc, 0.2);
    let (balance_heun, gamma_heun, virial_heun) = sum_rule(&heun, 0.2);
    let (rel, rel_heun) = (
        (gamma - virial) / virial,
        (gamma_heun - virial_heun) / virial_heun,
    );
    eprintln!(
        "{drag}: sum rule: RKC {rel}, fixed step {rel_heun}; power balance {balance}, {balance_heun}"
    );
    // The power balance of each run, from its samples (the trapezoid over
    // the sampling interval, which is all that is off).
    for (b, who) in [(balance, "RKC"), (balance_heun, "fixed step")] {
        assert!(b.abs() < 0.02, "{drag}: {who}: power balance off by {b}");
    }
    // The steady sum rule over a short window holds only up to the change
    // of the energy: mean drag's two trajectories stay close, so they are
    // off by the same; pair drag's part (velocities jump where contacts
    // change) and only the balance above is shared.
    if drag == Drag::Mean {
        assert!(
            (rel - rel_heun).abs() < 0.01,
            "{drag}: sum rule: RKC {rel} (<Gamma> = {gamma}, L^2 <sigma_xy> = {virial}), fixed step {rel_heun}"
        );
    }
}

#[test]
fn rkc_runs_are_identical_across_thread_counts_and_resume_bit_for_bit() {
    for drag in [Drag::Mean, Drag::Pair] {
        let mut p = params(drag, 700, 1e-4, 0.05);
        p.integrator = Some(Integrator::Rkc);
        let a = run(&p);
        p.threads = Some(2);
        let b = run(&p);
        assert_eq!(a.frames, b.frames, "{drag}: 1 vs 2 threads");
        assert_eq!(a.observables, b.observables);
        p.threads = Some(1);
        p.checkpoint_strain = 0.02;
        let (whole, _, resumed) = run_and_resume(&p, &format!("rkc-{drag}"));
        // The counts go on from the checkpoint's.
        let (whole, resumed) = (whole.end.unwrap(), resumed.end.unwrap());
        assert_eq!(whole.force_evaluations, resumed.force_evaluations);
        assert_eq!(whole.velocity_solves, resumed.velocity_solves);
    }
}

#[test]
fn the_adaptive_integrator_takes_no_fixed_step_bound_and_refuses_bad_tolerances() {
    // A sampling interval of 100 is far above the explicit bounds (~0.2
    // mean drag, ~1.1 pair drag).
    for drag in [Drag::Mean, Drag::Pair] {
        let mut p = params(drag, 300, 1e-6, 1e-3);
        p.integrator = Some(Integrator::Rkc);
        let sim = Simulation::prepare(&p).unwrap();
        assert!((sim.res.dt - 100.0).abs() < 1e-9, "{drag}: {}", sim.res.dt);
        for (tol, why) in [
            (0.0, "must be a positive number"),
            (-1e-3, "must be a positive number"),
            (0.05, "too loose"),
        ] {
            p.step_tolerance = tol;
            let e = p.resolve().unwrap_err();
            assert_eq!(e.key, "step_tolerance");
            assert!(e.to_string().contains(why), "{drag}: {e}");
        }
        // The tolerance means nothing to a fixed step.
        p.integrator = Some(Integrator::Euler);
        assert!(p.resolve().is_ok());
    }
    // Pair drag's samples are no closer than a time unit, nor further apart
    // than its frames.
    let mut p = params(Drag::Pair, 300, 1e-3, 1e-3);
    p.integrator = Some(Integrator::Rkc);
    assert!((p.resolve().unwrap().dt - 1.0).abs() < 1e-12);
    p.shear_rate = 1e-2;
    assert!((p.resolve().unwrap().dt - 0.1).abs() < 1e-12);
    // What pair drag cannot take, named.
    p.integrator = Some(Integrator::Heun);
    let e = p.resolve().unwrap_err();
    assert_eq!(e.key, "integrator");
    assert!(e.to_string().contains("euler (fixed step) or rkc"), "{e}");
    p.integrator = Some(Integrator::Rkc);
    p.mass = 0.01;
    let e = p.resolve().unwrap_err();
    assert_eq!(e.key, "integrator");
    assert!(e.to_string().contains("semi-implicit"), "{e}");
}

/// The stress convention, by dimensional analysis: times are in tau_D = b/k,
/// so a model with k/2 sheared at gdot is ours at 2 gdot with its clock run
/// twice as slowly. From one packing, with dt doubled, both pass through the
/// same configurations at the same strains, with half the energy and the
/// stress (sigma_{k/2}(gdot) = sigma_k(2 gdot) / 2) and a quarter of the
/// dissipation rate (the velocities halve). A stiffness that entered a force,
/// a stress or a step other than through k and b would break it. Both drag
/// laws (pair drag massless: a mass would need scaling too).
#[test]
fn half_the_stiffness_is_twice_the_rate_at_half_the_stress() {
    let mut stiff = dense(300, 0.0, ContactLaw::Harmonic, 29);
    packing::relax(&mut stiff, 1e-12, 1_000_000, false);
    let mut soft_start = stiff.clone();
    soft_start.k = 0.5;
    let (gdot, dt, steps) = (1e-3, 0.1, 1500u64);
    type Law = Box<dyn DragLaw>;
    let laws: [(&str, Law, Law); 2] = [
        (
            "mean drag (Heun)",
            Box::new(MeanDrag::new(Integrator::Heun)),
            Box::new(MeanDrag::new(Integrator::Heun)),
        ),
        (
            "pair drag",
            Box::new(PairDrag::new(0.0, dt / 2.0, 1e-4, 1e-12)),
            Box::new(PairDrag::new(0.0, dt, 1e-4, 1e-12)),
        ),
    ];
    for (name, mut law_k, mut law_half) in laws {
        let mut a = stiff.clone();
        let mut b = soft_start.clone();
        let strain0 = a.cell.strain;
        let mut worst = [0.0f64; 3];
        let rel = |x: f64, y: f64| (x - y).abs() / y.abs().max(1e-300);
        for step in 0..steps {
            let ea = law_k.evaluate(&mut a, 2.0 * gdot, step).unwrap();
            let eb = law_half.evaluate(&mut b, gdot, step).unwrap();
            worst[0] = worst[0].max(rel(2.0 * eb.totals.virial_xy, ea.totals.virial_xy));
            worst[1] = worst[1].max(rel(2.0 * eb.totals.energy, ea.totals.energy));
            worst[2] = worst[2].max(rel(4.0 * eb.dissipation, ea.dissipation));
            let next = strain0 + gdot * dt * (step + 1) as f64;
            law_k.advance(&mut a, 2.0 * gdot, dt / 2.0, next);
            law_half.advance(&mut b, gdot, dt, next);
        }
        // Both reached strain 0.15, and the packing moved, not only its cell.
        assert!((a.cell.strain - strain0 - 0.15).abs() < 1e-12, "{name}");
        let moved = largest_difference(&a.ux, &stiff.ux).max(largest_difference(&a.uy, &stiff.uy));
        assert!(moved > 1e-3, "{name}: the packing hardly moved ({moved})");
        let apart = largest_difference(&a.x, &b.x).max(largest_difference(&a.y, &b.y));
        assert!(
            apart < 1e-10,
            "{name}: the two runs drifted apart by {apart}"
        );
        let [sigma, energy, q] = worst;
        assert!(
            sigma < 1e-9 && energy < 1e-9 && q < 1e-9,
            "{name}: sigma {sigma:e}, energy {energy:e}, dissipation {q:e} off the scaling"
        );
    }
}

/// The damping ratio the mode analysis gives a mass is what the motion
/// does. The box's longest shear wave, set moving in a relaxed packing with
/// pair drag and a mass: an oscillator started from rest position with a
/// velocity turns back when `omega_d t = atan(sqrt(1 - zeta^2) / zeta)`
/// (0.21 of a damped period at zeta = 0.25) and rings on, its velocity
/// changing sign every half period; overdamped (zeta = 4) it turns back
/// once and creeps home.
#[test]
fn a_mass_makes_the_longest_shear_wave_ring_where_its_damping_ratio_says() {
    let mut sys = dense(400, 0.0, ContactLaw::Harmonic, 31);
    packing::relax(&mut sys, 1e-12, 1_000_000, false);
    let (stiffest, wave) = durian_sim::stability::pair_drag_modes(&sys, 1e-4);
    // The wave drags far less than the stiffest mode.
    assert!(wave.drag < 0.2 * stiffest.drag, "{wave:?} {stiffest:?}");
    let ly = sys.cell.ly;
    let pattern: Vec<f64> = (0..sys.n())
        .map(|i| (std::f64::consts::TAU * sys.y[i] / ly).sin())
        .collect();
    let norm: f64 = pattern.iter().map(|p| p * p).sum();
    for zeta in [0.25, 4.0] {
        let mass = (wave.drag / (2.0 * zeta)).powi(2) / wave.stiffness;
        assert!((wave.damping_ratio(mass) - zeta).abs() < 1e-12);
        let omega = (wave.stiffness / mass).sqrt();
        let period = std::f64::consts::TAU / (omega * (1.0 - zeta * zeta).max(0.0).sqrt());
        // Overdamped: its slow time is c / k.
        let span = if zeta < 1.0 {
            2.0 * period
        } else {
            5.0 * wave.drag / wave.stiffness
        };
        let steps = 2000u64;
        let dt = span / steps as f64;
        let mut s = sys.clone();
        for (v, p) in s.vx.iter_mut().zip(&pattern) {
            *v = 1e-6 * p;
        }
        let mut law = PairDrag::new(mass, dt, 1e-4, 1e-12);
        // (The velocity's projection: the displacement's drifts, as part of
        // the pattern is on floppy modes that nothing restores.)
        let along = |s: &System| (0..s.n()).map(|i| s.vx[i] * pattern[i]).sum::<f64>() / norm;
        let mut crossings = Vec::new();
        let (v0, mut lowest) = (along(&s), 0.0f64);
        let mut last = 0.0;
        for step in 0..steps {
            law.evaluate(&mut s, 0.0, step).unwrap();
            law.advance(&mut s, 0.0, dt, 0.0);
            let a = along(&s);
            lowest = lowest.min(a / v0);
            if step > 0 && a * last < 0.0 {
                crossings.push((step + 1) as f64 * dt);
            }
            last = a;
        }
        eprintln!(
            "zeta {zeta}: m = {mass:.3e}, damped period {period:.2}, crossings at {crossings:?}, swing back {lowest:.3} of the start"
        );
        if zeta < 1.0 {
            assert!(crossings.len() >= 3, "zeta {zeta}: {crossings:?}");
            // (The pattern is not quite a mode of the disordered packing:
            // its later turns come up to 40% later than the sine's.)
            let first = crossings[0] / period;
            assert!(
                (0.15..0.3).contains(&first),
                "first turn at {first} periods"
            );
            assert!(lowest < -0.15, "swing back {lowest}");
        } else {
            // Turned back by the slow, stiff part of the pattern, but only
            // a creep (a sine rings back at e^(-zeta omega t) of the start:
            // a quarter here at zeta = 0.25).
            assert!(lowest > -0.05, "zeta {zeta}: swing back {lowest}");
        }
    }
}
