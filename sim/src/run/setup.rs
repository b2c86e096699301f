//! Setting a run up: its packing (random and relaxed, read from a log or a
//! checkpoint), its drag law, and the check of the time step against the
//! packing's stable bound. Every constructor ends in one that takes
//! [`Resolved`] parameters; those that take raw [`SimParams`] resolve them
//! once and hand on.

use super::{RunError, Simulation, records};
use crate::checkpoint::{self, Checkpoint};
use crate::drag::DragLaw;
use crate::lees_edwards::Cell;
use crate::mean_drag::MeanDrag;
use crate::packing;
use crate::pair_drag::PairDrag;
use crate::params::{Resolved, SimParams};
use crate::rkc::Rkc;
use crate::system::System;
use crate::terminal_numbers;
use durian_schema::choices::Drag;
use durian_schema::mcap_log::{LogMessage, LogReader};
use durian_schema::v1::{Frame, RunInfo};
use std::path::Path;

impl Simulation {
    /// A new run: a random packing relaxed by FIRE, or the given packing.
    pub fn prepare(params: &SimParams) -> Result<Self, RunError> {
        Self::prepare_resolved(params.resolve()?)
    }

    /// [`Simulation::prepare`] with the parameters already resolved.
    pub fn prepare_resolved(res: Resolved) -> Result<Self, RunError> {
        let p = &res.params;
        let (sys, initial_strain, packing_note) = match &p.packing {
            Some(path) => load_packing(path, p)?,
            None => {
                let radii = packing::bidisperse_radii(
                    res.n,
                    p.radius_small,
                    p.radius_large,
                    p.fraction_large,
                );
                let mut sys = packing::random_system(radii, res.l, p.seed, p.model());
                sys.set_threads(res.threads);
                let relax = packing::relax(&mut sys, p.relax_tolerance, 2_000_000, false);
                if relax.max_force > p.relax_tolerance {
                    return Err(RunError::Setup(format!(
                        "FIRE did not relax the packing: largest force {:.2e} > {:.2e} after {} iterations",
                        relax.max_force, p.relax_tolerance, relax.iterations
                    )));
                }
                let note = format!(
                    "random, seed {}, FIRE to |F|max = {:.1e} in {} iterations (U = {})",
                    p.seed,
                    relax.max_force,
                    relax.iterations,
                    terminal_numbers::num(relax.energy)
                );
                (sys, 0.0, note)
            }
        };
        Self::with_resolved_system(res, sys, initial_strain, packing_note)
    }

    /// A run from a packing already made (`note` says how, for `RunInfo.packing`).
    pub fn with_system(
        params: &SimParams,
        sys: System,
        initial_strain: f64,
        note: String,
    ) -> Result<Self, RunError> {
        Self::with_resolved_system(params.resolve()?, sys, initial_strain, note)
    }

    /// [`Simulation::with_system`] with the parameters already resolved.
    pub fn with_resolved_system(
        mut res: Resolved,
        mut sys: System,
        initial_strain: f64,
        note: String,
    ) -> Result<Self, RunError> {
        // The packing, not the parameters, says how many particles in what cell.
        res.n = sys.n();
        res.l = sys.cell.lx;
        sys.set_threads(res.threads);
        sys.cell.set_strain(initial_strain);
        // An adaptive integrator's dt is the sampling interval, not a step.
        if !res.adaptive() {
            check_time_step(&res, &sys)?;
        }
        let strain_per_step = res.params.shear_rate * res.dt;
        if strain_per_step > 1e-4 && !res.adaptive() {
            eprintln!(
                "durian: warning: {} strain per step; the thesis kept gdot dt <= 1e-4 (dt = 0.1 up to gdot = 1e-3, smaller above)",
                terminal_numbers::num(strain_per_step)
            );
        }
        let law = drag_law(&res);
        let info = records::run_info(&res, &sys, law.as_ref(), initial_strain, note);
        Ok(Self {
            res,
            sys,
            law,
            info,
            step: 0,
            frame: Frame::default(),
        })
    }

    /// Continues from a checkpoint, with the run info of the original run.
    pub fn from_checkpoint(ck: Checkpoint, info: RunInfo) -> Result<Self, RunError> {
        let params: SimParams = serde_json::from_value(ck.header.params.clone())
            .map_err(|e| RunError::Setup(format!("checkpoint parameters: {e}")))?;
        Self::from_resolved_checkpoint(params.resolve()?, ck, info)
    }

    /// [`Simulation::from_checkpoint`] with the checkpoint's parameters
    /// already resolved.
    pub fn from_resolved_checkpoint(
        mut res: Resolved,
        ck: Checkpoint,
        info: RunInfo,
    ) -> Result<Self, RunError> {
        res.n = ck.header.n;
        res.l = ck.header.lx;
        let mut sys = System::new(
            Cell::new(ck.header.lx, ck.header.ly, ck.header.strain),
            ck.x,
            ck.y,
            ck.radius,
            res.params.model(),
        );
        sys.ux = ck.ux;
        sys.uy = ck.uy;
        sys.vx = ck.vx;
        sys.vy = ck.vy;
        sys.set_threads(res.threads);
        let mut law = drag_law(&res);
        if let (Some(stats), Some(kept)) = (law.step_stats_mut(), ck.header.step_stats) {
            *stats = kept;
        }
        Ok(Self {
            res,
            sys,
            law,
            info,
            step: ck.header.step,
            frame: Frame::default(),
        })
    }
}

fn drag_law(res: &Resolved) -> Box<dyn DragLaw> {
    let p = &res.params;
    let rkc = || Rkc::new(p.step_tolerance, p.step_norm);
    match p.drag {
        Drag::Mean if res.adaptive() => Box::new(MeanDrag::adaptive(rkc())),
        Drag::Mean => Box::new(MeanDrag::new(res.integrator)),
        Drag::Pair if res.adaptive() => {
            Box::new(PairDrag::adaptive(p.regularization, p.tolerance, rkc()))
        }
        Drag::Pair => Box::new(PairDrag::new(p.mass, res.dt, p.regularization, p.tolerance)),
    }
}

/// A fixed step above the stable bound of this packing is refused; one
/// close to it is warned about, since contacts stiffen under shear.
fn check_time_step(res: &Resolved, sys: &System) -> Result<(), RunError> {
    let p = &res.params;
    let (bound, formula, law) = match p.drag {
        Drag::Mean => (
            crate::stability::mean_drag_dt_bound(sys),
            "2 b / lambda_max(H)",
            "mean drag",
        ),
        Drag::Pair if p.mass == 0.0 => (
            crate::stability::pair_drag_dt_bound(sys, 0.0, p.regularization),
            "2 / lambda_max(M^-1 H)",
            "massless pair drag",
        ),
        Drag::Pair => (
            crate::stability::pair_drag_dt_bound(sys, p.mass, p.regularization),
            "(1 + sqrt(1 + 4 lambda m / c)) / lambda",
            "pair drag with mass",
        ),
    };
    if res.dt > bound {
        return Err(RunError::Setup(format!(
            "sim.dt = {}: above the stable bound {formula} = {} of this packing for {law} (use dt <= {})",
            terminal_numbers::num(res.dt),
            terminal_numbers::num(bound),
            terminal_numbers::num(0.8 * bound)
        )));
    }
    if res.dt > 0.8 * bound {
        eprintln!(
            "durian: warning: dt = {} is within 20% of the stable bound {} of this packing; contacts stiffen under shear",
            terminal_numbers::num(res.dt),
            terminal_numbers::num(bound)
        );
    }
    Ok(())
}

/// A packing from a durian log (its last frame) or a checkpoint file.
fn load_packing(path: &Path, p: &SimParams) -> Result<(System, f64, String), RunError> {
    let bytes =
        std::fs::read(path).map_err(|e| RunError::Setup(format!("{}: {e}", path.display())))?;
    if bytes.starts_with(b"DURIANCK") {
        let ck = checkpoint::read(path)?;
        let cell = Cell::new(ck.header.lx, ck.header.ly, ck.header.strain);
        let sys = System::new(cell, ck.x, ck.y, ck.radius, p.model());
        let note = format!("checkpoint {} (step {})", path.display(), ck.header.step);
        return Ok((sys, ck.header.strain, note));
    }
    let mut reader = LogReader::open(path)?;
    reader.only_topics(&[durian_schema::mcap_log::TOPIC_FRAMES]);
    let mut last = None;
    while let Some(entry) = reader.next_entry() {
        if let LogMessage::Frame(f) = entry?.message {
            last = Some(f);
        }
    }
    let f = last.ok_or_else(|| {
        RunError::Setup(format!(
            "{}: the log holds no frame to start from",
            path.display()
        ))
    })?;
    let cell = Cell::new(f.lx, f.ly, f.strain);
    let note = format!(
        "frame at strain {} (step {}) of {}",
        terminal_numbers::strain(f.strain),
        f.step,
        path.display()
    );
    let strain = f.strain;
    let sys = System::new(cell, f.x, f.y, f.radius, p.model());
    Ok((sys, strain, note))
}

#[cfg(test)]
mod tests {
    use super::*;
    use durian_schema::choices::Integrator;

    /// The integrator resolved from the parameters is the one the run
    /// steps with and the one its `RunInfo` names.
    #[test]
    fn the_resolved_integrator_is_the_one_the_run_uses_and_names() {
        use Integrator::*;
        for (drag, mass, asked, used) in [
            (Drag::Mean, 0.0, None, Heun),
            (Drag::Mean, 0.0, Some(Euler), Euler),
            (Drag::Mean, 0.0, Some(Rkc), Rkc),
            (Drag::Pair, 0.0, None, Rkc),
            (Drag::Pair, 0.0, Some(Euler), Euler),
            (Drag::Pair, 0.2, None, SemiImplicit),
        ] {
            let p = SimParams {
                n: Some(60),
                drag,
                mass,
                integrator: asked,
                steps: Some(1),
                ..Default::default()
            };
            let sim = Simulation::prepare(&p).unwrap();
            assert_eq!(sim.res.integrator, used, "{drag} {mass} {asked:?}");
            assert_eq!(sim.law.integrator(), used);
            assert_eq!(sim.law.drag(), drag);
            assert_eq!(sim.info.integrator, used.as_str());
            assert_eq!(sim.info.drag, drag.as_str());
        }
        let p = SimParams {
            integrator: Some(SemiImplicit),
            ..Default::default()
        };
        let e = p.resolve().unwrap_err();
        assert_eq!(e.key, "integrator");
        assert!(
            e.to_string()
                .starts_with("sim.integrator = semi-implicit: ")
        );
    }

    /// A packing FIRE cannot bring below the tolerance (here one below any
    /// force's rounding) is refused with the force reached and the
    /// tolerance, not sheared from an unrelaxed state.
    #[test]
    fn a_packing_fire_cannot_relax_is_refused_with_the_force_it_reached() {
        let p = SimParams {
            // The smallest cell the interaction range allows: 2e6 cheap iterations.
            n: Some(16),
            relax_tolerance: 1e-300,
            steps: Some(1),
            ..Default::default()
        };
        let message = match Simulation::prepare(&p) {
            Err(RunError::Setup(message)) => message,
            Err(e) => panic!("refused for another reason: {e}"),
            Ok(sim) => panic!("accepted: {}", sim.info.packing),
        };
        assert!(
            message.starts_with("FIRE did not relax the packing: largest force ")
                && message.contains(" > 1.00e-300 after 2000000 iterations"),
            "{message}"
        );
    }
}
