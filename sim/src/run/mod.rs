//! The run: the step loop and how it is steered.
//!
//! Each step evaluates the state (forces, non-affine velocities,
//! dissipation), emits observables and frames when they are due, and then
//! advances. Emission goes to [`Sink`]s (the MCAP log, the live bus), so the
//! physics does not know where its output goes. A run is set up in
//! [`setup`]; what it emits is made in [`records`].

mod records;
mod setup;
mod sinks;

pub use sinks::{BusSink, Discard, LogSink, Sink, SinkError, Tee, copy_frame};

use crate::checkpoint;
use crate::drag::DragLaw;
use crate::evaluation::{Evaluation, Instability};
use crate::params::Resolved;
use crate::rkc::StepStats;
use crate::system::System;
use durian_schema::v1::{EndReason, Frame, RunEnd, RunInfo};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Params(#[from] crate::params::ParamError),
    #[error("{0}")]
    Setup(String),
    #[error("output failed: {0}")]
    Sink(SinkError),
    #[error(transparent)]
    Checkpoint(#[from] checkpoint::CheckpointError),
    #[error(transparent)]
    Log(#[from] durian_schema::mcap_log::LogError),
}

/// How a run is steered from outside.
pub struct Control<'a> {
    /// Polled every few steps; true asks the run to stop cleanly.
    pub stop: &'a (dyn Fn() -> bool + Sync),
    /// Where checkpoints go (none: no checkpoints).
    pub checkpoint: Option<PathBuf>,
}

impl Default for Control<'_> {
    fn default() -> Self {
        Control {
            stop: &|| false,
            checkpoint: None,
        }
    }
}

/// How the run ended, and what it cost.
#[derive(Clone, Debug)]
pub struct Outcome {
    pub end: RunEnd,
    pub steps: u64,
    pub wall: Duration,
    /// Particle-steps per second of wall time (set-up excluded).
    pub rate: f64,
    pub neighbor_builds: u64,
    /// Pair drag: velocity-solver iterations, factorisations and the
    /// factor's rank-one updates in all.
    pub solver_iterations: u64,
    pub factorizations: u64,
    pub factor_updates: u64,
    /// The adaptive integrator's counts (none for a fixed step).
    pub step_stats: Option<StepStats>,
}

pub struct Simulation {
    pub res: Resolved,
    pub sys: System,
    pub law: Box<dyn DragLaw>,
    pub info: RunInfo,
    /// Step the loop starts from (0, or a checkpoint's step).
    pub step: u64,
    frame: Frame,
}

impl Simulation {
    pub fn strain_at(&self, step: u64) -> f64 {
        self.info.initial_strain + self.res.params.shear_rate * self.res.dt * step as f64
    }

    /// Runs to the target, emitting into `sinks`. The run info is emitted
    /// first unless the run continues a checkpoint.
    pub fn run(&mut self, sink: &mut dyn Sink, control: &Control) -> Result<Outcome, RunError> {
        let sink_err = RunError::Sink;
        if self.step == 0 {
            sink.run_info(&self.info).map_err(sink_err)?;
        }
        let gdot = self.res.params.shear_rate;
        let dt = self.res.dt;
        let (obs_every, frame_every, ck_every) = (
            self.res.params.observable_interval,
            self.res.frame_interval,
            self.res.checkpoint_interval,
        );
        let total = self.res.steps;
        let n = self.sys.n() as f64;
        self.sys.cell.set_strain(self.strain_at(self.step));
        let start = Instant::now();
        let first_step = self.step;
        let builds0 = self.sys.neighbors.builds;
        let stats0 = self.law.step_stats().cloned();
        let (mut solver_iterations, mut factorizations, mut factor_updates) = (0u64, 0u64, 0u64);
        let end = loop {
            let step = self.step;
            if let Some(path) = &control.checkpoint
                && ck_every > 0
                && step > first_step
                && step.is_multiple_of(ck_every)
            {
                sink.checkpoint().map_err(sink_err)?;
                self.checkpoint(path)?;
                self.law.forget_caches(&mut self.sys);
            }
            let last = step >= total;
            let next = self.strain_at(step + 1);
            // A step that emits no frame and polls no stop signal is one
            // call, which the drag law may do in fewer passes.
            let whole = !(last || step.is_multiple_of(frame_every) || step.is_multiple_of(16));
            let cell = self.sys.cell;
            let (eval, moved) = if whole {
                match self
                    .law
                    .evaluate_and_advance(&mut self.sys, gdot, step, dt, next)
                {
                    Ok((e, moved)) => (e, Some(moved)),
                    Err(e) => break self.end_record(EndReason::Failed, e.to_string()),
                }
            } else {
                match self.law.evaluate(&mut self.sys, gdot, step) {
                    Ok(e) => (e, None),
                    Err(e) => break self.end_record(EndReason::Failed, e.to_string()),
                }
            };
            solver_iterations += u64::from(eval.iterations);
            factorizations += u64::from(eval.factorized);
            factor_updates += u64::from(eval.updates);
            if let Some(e) = check(&eval, step) {
                break self.end_record(EndReason::Failed, e.to_string());
            }
            if step.is_multiple_of(obs_every) || last {
                sink.observables(&self.observables_at(&eval, &cell, step))
                    .map_err(sink_err)?;
            }
            if moved.is_none() && (step.is_multiple_of(frame_every) || last) {
                self.fill_frame(&eval);
                sink.frame(&self.frame).map_err(sink_err)?;
            }
            if last {
                break self.end_record(EndReason::Completed, String::new());
            }
            if moved.is_none() && step.is_multiple_of(16) && (control.stop)() {
                break self.end_record(EndReason::Interrupted, "stopped by a signal".into());
            }
            let (moved, particle) =
                moved.unwrap_or_else(|| self.law.advance(&mut self.sys, gdot, dt, next));
            self.step += 1;
            if !moved.is_finite() {
                break self.end_record(
                    EndReason::Failed,
                    Instability::NotFinite { step }.to_string(),
                );
            }
            if moved > 0.5 * self.sys.neighbors.skin {
                let e = Instability::Jump {
                    step,
                    particle,
                    moved,
                    skin: self.sys.neighbors.skin,
                };
                break self.end_record(EndReason::Failed, e.to_string());
            }
        };
        sink.end(&end).map_err(sink_err)?;
        let wall = start.elapsed();
        let steps = self.step - first_step;
        // The adaptive integrator counts its solves itself, stages included.
        if let (Some(st), Some(st0)) = (self.law.step_stats(), &stats0) {
            solver_iterations = st.solver_iterations - st0.solver_iterations;
            factorizations = st.factorizations - st0.factorizations;
            factor_updates = st.factor_updates - st0.factor_updates;
        }
        Ok(Outcome {
            end,
            steps,
            wall,
            rate: steps as f64 * n / wall.as_secs_f64().max(1e-9),
            neighbor_builds: self.sys.neighbors.builds - builds0,
            solver_iterations,
            factorizations,
            factor_updates,
            step_stats: self.law.step_stats().cloned(),
        })
    }

    /// Writes the state at the current step, before its evaluation (so the
    /// pair-drag warm start is the one an uninterrupted run uses).
    pub fn checkpoint(&self, path: &Path) -> Result<(), RunError> {
        let header = checkpoint::Header {
            step: self.step,
            strain: self.sys.cell.strain,
            n: self.sys.n(),
            lx: self.sys.cell.lx,
            ly: self.sys.cell.ly,
            params: serde_json::to_value(&self.res.params).expect("params serialise"),
            run_id: self.info.run_id.clone(),
            start_time_unix_ns: self.info.start_time_unix_ns,
            step_stats: self.law.step_stats().cloned(),
        };
        Ok(checkpoint::write(path, &header, &self.sys)?)
    }
}

fn check(e: &Evaluation, step: u64) -> Option<Instability> {
    const LIMIT: f64 = 0.5;
    let t = &e.totals;
    if !(t.energy.is_finite() && t.virial_xy.is_finite() && e.dissipation.is_finite()) {
        return Some(Instability::NotFinite { step });
    }
    if t.max_overlap > LIMIT {
        return Some(Instability::Overlap {
            step,
            overlap: t.max_overlap,
            limit: LIMIT,
        });
    }
    None
}
