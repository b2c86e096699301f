//! The run: set-up, the step loop, and what it emits.
//!
//! Each step evaluates the state (forces, non-affine velocities,
//! dissipation), emits observables and frames when they are due, and then
//! advances. Emission goes to [`Sink`]s (the MCAP log, the live bus), so the
//! physics does not know where its output goes.

use crate::checkpoint::{self, Checkpoint};
use crate::drag::{DragLaw, Evaluation, Instability};
use crate::human;
use crate::lees_edwards::Cell;
use crate::mean_drag::{Integrator, MeanDrag};
use crate::packing;
use crate::pair_drag::PairDrag;
use crate::params::{Drag, Resolved, SimParams};
use crate::rkc::{DT_BINS, StepStats, dt_bin_edge};
use crate::system::System;
use durian_schema::mcap_log::{LogMessage, LogReader, LogWriter};
use durian_schema::v1::{Frame, Observables, RunEnd, RunInfo};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

pub type SinkError = Box<dyn std::error::Error + Send + Sync>;

/// Where a run's output goes.
/// `Send`, so that a simulation and its sinks can run on a thread of
/// their own.
pub trait Sink: Send {
    fn run_info(&mut self, info: &RunInfo) -> Result<(), SinkError>;
    fn observables(&mut self, o: &Observables) -> Result<(), SinkError>;
    fn frame(&mut self, f: &Frame) -> Result<(), SinkError>;
    fn end(&mut self, e: &RunEnd) -> Result<(), SinkError>;
    /// A checkpoint of the current step is about to be written: everything
    /// emitted so far must be durable first (the log syncs).
    fn checkpoint(&mut self) -> Result<(), SinkError> {
        Ok(())
    }
}

/// Several sinks as one: `first`, then each of `rest`.
pub struct Tee<'a, 'b, 'c> {
    pub first: &'a mut dyn Sink,
    pub rest: &'b mut [&'c mut dyn Sink],
}

impl Sink for Tee<'_, '_, '_> {
    fn run_info(&mut self, info: &RunInfo) -> Result<(), SinkError> {
        self.first.run_info(info)?;
        self.rest.iter_mut().try_for_each(|s| s.run_info(info))
    }
    fn observables(&mut self, o: &Observables) -> Result<(), SinkError> {
        self.first.observables(o)?;
        self.rest.iter_mut().try_for_each(|s| s.observables(o))
    }
    fn frame(&mut self, f: &Frame) -> Result<(), SinkError> {
        self.first.frame(f)?;
        self.rest.iter_mut().try_for_each(|s| s.frame(f))
    }
    fn end(&mut self, e: &RunEnd) -> Result<(), SinkError> {
        self.first.end(e)?;
        self.rest.iter_mut().try_for_each(|s| s.end(e))
    }
    fn checkpoint(&mut self) -> Result<(), SinkError> {
        self.first.checkpoint()?;
        self.rest.iter_mut().try_for_each(|s| s.checkpoint())
    }
}

/// A sink that keeps nothing (benchmarks, live-only runs).
pub struct Discard;

impl Sink for Discard {
    fn run_info(&mut self, _: &RunInfo) -> Result<(), SinkError> {
        Ok(())
    }
    fn observables(&mut self, _: &Observables) -> Result<(), SinkError> {
        Ok(())
    }
    fn frame(&mut self, _: &Frame) -> Result<(), SinkError> {
        Ok(())
    }
    fn end(&mut self, _: &RunEnd) -> Result<(), SinkError> {
        Ok(())
    }
}

/// The MCAP log as a sink.
pub struct LogSink {
    pub writer: LogWriter,
}

impl Sink for LogSink {
    fn run_info(&mut self, info: &RunInfo) -> Result<(), SinkError> {
        Ok(self.writer.send(LogMessage::Run(info.clone()))?)
    }
    fn observables(&mut self, o: &Observables) -> Result<(), SinkError> {
        Ok(self.writer.send(LogMessage::Observables(*o))?)
    }
    fn frame(&mut self, f: &Frame) -> Result<(), SinkError> {
        let mut copy = self.writer.spare_frame();
        copy_frame(&mut copy, f);
        Ok(self.writer.send(LogMessage::Frame(copy))?)
    }
    fn end(&mut self, e: &RunEnd) -> Result<(), SinkError> {
        Ok(self.writer.send(LogMessage::End(e.clone()))?)
    }
    fn checkpoint(&mut self) -> Result<(), SinkError> {
        Ok(self.writer.sync()?)
    }
}

/// The live bus as a sink (`durian sim --publish`).
pub struct BusSink {
    pub publisher: durian_schema::bus::BusPublisher,
    /// Subscribers to wait for before the first frame.
    pub wait_for: durian_schema::bus::Awaited,
    pub wait_timeout: Duration,
}

impl Sink for BusSink {
    fn run_info(&mut self, info: &RunInfo) -> Result<(), SinkError> {
        self.publisher.run_info(info)?;
        if self.wait_for.any()
            && !self
                .publisher
                .wait_for_subscribers(&self.wait_for, self.wait_timeout)?
        {
            eprintln!(
                "durian: warning: fewer than {} after {:?}; starting anyway",
                self.wait_for, self.wait_timeout
            );
        }
        Ok(())
    }
    fn observables(&mut self, o: &Observables) -> Result<(), SinkError> {
        Ok(self.publisher.observables(o)?)
    }
    fn frame(&mut self, f: &Frame) -> Result<(), SinkError> {
        Ok(self.publisher.frame(f)?)
    }
    fn end(&mut self, e: &RunEnd) -> Result<(), SinkError> {
        self.publisher.end(e)?;
        let s = self.publisher.stats();
        if s.gave_up > 0 {
            eprintln!(
                "durian: {} deliveries to stuck or dead subscribers were given up after the wait limit",
                s.gave_up
            );
        }
        Ok(())
    }
}

/// `dst = src`, reusing `dst`'s buffers.
pub fn copy_frame(dst: &mut Frame, src: &Frame) {
    let Frame {
        run_id,
        step,
        time,
        strain,
        tilt,
        lx,
        ly,
        shear_rate,
        drag,
        sigma_xx,
        sigma_xy,
        sigma_yy,
        energy,
        dissipation,
        x,
        y,
        vx,
        vy,
        ux,
        uy,
        radius,
    } = src;
    dst.run_id.clone_from(run_id);
    dst.drag.clone_from(drag);
    (
        dst.step,
        dst.time,
        dst.strain,
        dst.tilt,
        dst.lx,
        dst.ly,
        dst.shear_rate,
    ) = (*step, *time, *strain, *tilt, *lx, *ly, *shear_rate);
    (
        dst.sigma_xx,
        dst.sigma_xy,
        dst.sigma_yy,
        dst.energy,
        dst.dissipation,
    ) = (*sigma_xx, *sigma_xy, *sigma_yy, *energy, *dissipation);
    dst.x.clone_from(x);
    dst.y.clone_from(y);
    dst.vx.clone_from(vx);
    dst.vy.clone_from(vy);
    dst.ux.clone_from(ux);
    dst.uy.clone_from(uy);
    dst.radius.clone_from(radius);
}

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
    /// Print a progress line to stderr about once a second.
    pub progress: bool,
    /// Where checkpoints go (none: no checkpoints).
    pub checkpoint: Option<PathBuf>,
}

impl Default for Control<'_> {
    fn default() -> Self {
        Control {
            stop: &|| false,
            progress: false,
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

fn drag_law(res: &Resolved) -> Box<dyn DragLaw> {
    let p = &res.params;
    match p.drag {
        Drag::Mean if res.integrator == Integrator::Rkc => {
            Box::new(MeanDrag::adaptive(p.step_tolerance))
        }
        Drag::Mean => Box::new(MeanDrag::new(res.integrator)),
        Drag::Pair => Box::new(PairDrag::new(p.mass, res.dt, p.regularization, p.tolerance)),
    }
}

impl Simulation {
    /// A run from a packing already made (`note` says how, for `RunInfo.packing`).
    pub fn with_system(
        params: &SimParams,
        mut sys: System,
        initial_strain: f64,
        note: String,
    ) -> Result<Self, RunError> {
        let mut res = params.resolve()?;
        res.n = sys.n();
        res.l = sys.cell.lx;
        sys.set_threads(res.threads);
        sys.cell.set_strain(initial_strain);
        // An adaptive integrator's dt is the sampling interval, not a step.
        let adaptive = res.integrator == Integrator::Rkc && res.params.drag == Drag::Mean;
        if !adaptive {
            let p = &res.params;
            let (bound, formula, law) = match p.drag {
                Drag::Mean => (
                    crate::stability::mean_drag_dt_bound(&sys),
                    "2 b / lambda_max(H)",
                    "mean drag",
                ),
                Drag::Pair if p.mass == 0.0 => (
                    crate::stability::pair_drag_dt_bound(&sys, 0.0, p.regularization),
                    "2 / lambda_max(M^-1 H)",
                    "massless pair drag",
                ),
                Drag::Pair => (
                    crate::stability::pair_drag_dt_bound(&sys, p.mass, p.regularization),
                    "(1 + sqrt(1 + 4 lambda m / c)) / lambda",
                    "pair drag with mass",
                ),
            };
            if res.dt > bound {
                return Err(RunError::Setup(format!(
                    "sim.dt = {}: above the stable bound {formula} = {} of this packing for {law} (use dt <= {})",
                    human::num(res.dt),
                    human::num(bound),
                    human::num(0.8 * bound)
                )));
            }
            if res.dt > 0.8 * bound {
                eprintln!(
                    "durian: warning: dt = {} is within 20% of the stable bound {} of this packing; contacts stiffen under shear",
                    human::num(res.dt),
                    human::num(bound)
                );
            }
        }
        let strain_per_step = res.params.shear_rate * res.dt;
        if strain_per_step > 1e-4 && !adaptive {
            eprintln!(
                "durian: warning: {} strain per step; the thesis kept gdot dt <= 1e-4 (dt = 0.1 up to gdot = 1e-3, smaller above)",
                human::num(strain_per_step)
            );
        }
        let law = drag_law(&res);
        let info = run_info(&res, &sys, law.as_ref(), initial_strain, note);
        Ok(Self {
            res,
            sys,
            law,
            info,
            step: 0,
            frame: Frame::default(),
        })
    }

    /// A new run: a random packing relaxed by FIRE, or the given packing.
    pub fn prepare(params: &SimParams) -> Result<Self, RunError> {
        let res = params.resolve()?;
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
                    human::num(relax.energy)
                );
                (sys, 0.0, note)
            }
        };
        Self::with_system(params, sys, initial_strain, packing_note)
    }

    /// Continues from a checkpoint, with the run info of the original run.
    pub fn from_checkpoint(ck: Checkpoint, info: RunInfo) -> Result<Self, RunError> {
        let params: SimParams = serde_json::from_value(ck.header.params.clone())
            .map_err(|e| RunError::Setup(format!("checkpoint parameters: {e}")))?;
        let mut res = params.resolve()?;
        res.n = ck.header.n;
        res.l = ck.header.lx;
        let p = &res.params;
        let mut sys = System::new(
            Cell::new(ck.header.lx, ck.header.ly, ck.header.strain),
            ck.x,
            ck.y,
            ck.radius,
            p.model(),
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
        let mut last_report = Instant::now();
        let builds0 = self.sys.neighbors.builds;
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
                    Err(e) => break self.end_record("failed", e.to_string()),
                }
            } else {
                match self.law.evaluate(&mut self.sys, gdot, step) {
                    Ok(e) => (e, None),
                    Err(e) => break self.end_record("failed", e.to_string()),
                }
            };
            solver_iterations += u64::from(eval.iterations);
            factorizations += u64::from(eval.factorized);
            factor_updates += u64::from(eval.updates);
            if let Some(e) = check(&eval, step) {
                break self.end_record("failed", e.to_string());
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
                break self.end_record("completed", String::new());
            }
            if moved.is_none() && step.is_multiple_of(16) && (control.stop)() {
                break self.end_record("interrupted", "stopped by a signal".into());
            }
            let (moved, particle) =
                moved.unwrap_or_else(|| self.law.advance(&mut self.sys, gdot, dt, next));
            self.step += 1;
            if !moved.is_finite() {
                break self.end_record("failed", Instability::NotFinite { step }.to_string());
            }
            if moved > 0.5 * self.sys.neighbors.skin {
                let e = Instability::Jump {
                    step,
                    particle,
                    moved,
                    skin: self.sys.neighbors.skin,
                };
                break self.end_record("failed", e.to_string());
            }
            if control.progress && last_report.elapsed() >= Duration::from_secs(1) {
                last_report = Instant::now();
                let done = (self.step - first_step) as f64;
                let rate = done * n / start.elapsed().as_secs_f64();
                let eta = (total - self.step) as f64 * n / rate;
                let steps = match self.law.step_stats() {
                    // The samples are the loop's steps; the integrator's own
                    // steps are what costs.
                    Some(st) => format!(
                        "sample {} / {}  steps {} ({} refused, dt {}..{}, last {} in {} stages)  {} force evaluations/s",
                        self.step,
                        total,
                        st.taken,
                        st.rejected,
                        human::num(st.dt_min),
                        human::num(st.dt_max),
                        human::num(st.dt_last),
                        st.stages_last,
                        human::num(st.force_evaluations as f64 / start.elapsed().as_secs_f64()),
                    ),
                    None => format!(
                        "step {} / {}  {} particle-steps/s",
                        self.step,
                        total,
                        human::num(rate)
                    ),
                };
                eprint!(
                    "\rstrain {} / {}  {steps}  ETA {:.0} s   ",
                    human::strain(self.strain_at(self.step)),
                    human::strain(self.strain_at(total)),
                    eta
                );
            }
        };
        if control.progress {
            eprintln!();
        }
        sink.end(&end).map_err(sink_err)?;
        let wall = start.elapsed();
        let steps = self.step - first_step;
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

    fn end_record(&self, reason: &str, message: String) -> RunEnd {
        let mut end = RunEnd {
            step: self.step,
            time: self.res.dt * self.step as f64,
            strain: self.strain_at(self.step),
            reason: reason.into(),
            message,
            ..Default::default()
        };
        if let Some(st) = self.law.step_stats() {
            end.steps_taken = st.taken;
            end.steps_rejected = st.rejected;
            end.force_evaluations = st.force_evaluations;
            end.dt_min = st.dt_min;
            end.dt_max = st.dt_max;
            end.dt_histogram_edges = (0..DT_BINS).map(dt_bin_edge).collect();
            end.dt_histogram = st.dt_histogram.to_vec();
        }
        end
    }

    fn observables(&self, e: &Evaluation) -> Observables {
        self.observables_at(e, &self.sys.cell, self.step)
    }

    /// The observables of `step`, evaluated in `cell` (the cell of that
    /// step, which a whole step has left behind).
    fn observables_at(&self, e: &Evaluation, cell: &Cell, step: u64) -> Observables {
        let area = cell.area();
        let gdot = self.res.params.shear_rate;
        Observables {
            step,
            time: self.res.dt * step as f64,
            strain: cell.strain,
            tilt: cell.tilt,
            sigma_xx: e.totals.virial_xx / area,
            sigma_xy: e.totals.virial_xy / area,
            sigma_yy: e.totals.virial_yy / area,
            energy: e.totals.energy,
            dissipation: e.dissipation,
            gamma: if gdot > 0.0 {
                e.dissipation / gdot
            } else {
                0.0
            },
            contacts: e.totals.contacts,
            max_overlap: e.totals.max_overlap,
            sigma_drag_xx: e.drag_virial[0] / area,
            sigma_drag_xy: e.drag_virial[1] / area,
            sigma_drag_yy: e.drag_virial[2] / area,
            solver_residual: e.residual,
            solver_iterations: u64::from(e.iterations),
            ..self.step_counts()
        }
    }

    /// The adaptive integrator's counts in Observables' fields (zero for a
    /// fixed step).
    fn step_counts(&self) -> Observables {
        match self.law.step_stats() {
            Some(st) => Observables {
                steps_taken: st.taken,
                steps_rejected: st.rejected,
                force_evaluations: st.force_evaluations,
                step_dt: st.dt_last,
                ..Default::default()
            },
            None => Observables::default(),
        }
    }

    fn fill_frame(&mut self, e: &Evaluation) {
        let o = self.observables(e);
        let sys = &self.sys;
        let f = &mut self.frame;
        f.run_id.clone_from(&self.info.run_id);
        f.drag.clone_from(&self.info.drag);
        f.step = o.step;
        f.time = o.time;
        f.strain = o.strain;
        f.tilt = o.tilt;
        f.lx = sys.cell.lx;
        f.ly = sys.cell.ly;
        f.shear_rate = self.res.params.shear_rate;
        f.sigma_xx = o.sigma_xx;
        f.sigma_xy = o.sigma_xy;
        f.sigma_yy = o.sigma_yy;
        f.energy = o.energy;
        f.dissipation = o.dissipation;
        f.x.clear();
        f.y.clear();
        for i in 0..sys.n() {
            let (x, y) = sys.cell.to_oblique(sys.x[i], sys.y[i]);
            f.x.push(x);
            f.y.push(y);
        }
        f.vx.clone_from(&sys.vx);
        f.vy.clone_from(&sys.vy);
        f.ux.clone_from(&sys.ux);
        f.uy.clone_from(&sys.uy);
        f.radius.clone_from(&sys.radius);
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

fn run_info(
    res: &Resolved,
    sys: &System,
    law: &dyn DragLaw,
    initial_strain: f64,
    packing: String,
) -> RunInfo {
    let p = &res.params;
    let start = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i64);
    let run_id = p.run_id.clone().unwrap_or_else(|| {
        format!(
            "{}-n{}-g{:e}-s{}-{}",
            law.name(),
            sys.n(),
            p.shear_rate,
            p.seed,
            start / 1_000_000
        )
    });
    RunInfo {
        run_id,
        n: sys.n() as u64,
        lx: sys.cell.lx,
        ly: sys.cell.ly,
        phi: sys.phi(),
        drag: law.name().into(),
        contact: p.contact.name().into(),
        k: p.k,
        b: p.b,
        mass: p.mass,
        dt: res.dt,
        integrator: law.integrator().into(),
        shear_rate: p.shear_rate,
        target_strain: initial_strain + p.shear_rate * res.dt * res.steps as f64,
        seed: p.seed,
        frame_strain: p.shear_rate * res.dt * res.frame_interval as f64,
        frame_interval: res.frame_interval,
        observable_interval: p.observable_interval,
        threads: res.threads as u32,
        software_version: durian_schema::SOFTWARE_VERSION.into(),
        start_time_unix_ns: start,
        radius_small: p.radius_small,
        radius_large: p.radius_large,
        fraction_large: p.fraction_large,
        radii: sys.radius.clone(),
        initial_strain,
        packing,
        skin: p.skin,
        config: toml::to_string(p).unwrap_or_default(),
        step_tolerance: if res.integrator == Integrator::Rkc && p.drag == Drag::Mean {
            p.step_tolerance
        } else {
            0.0
        },
    }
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
        human::strain(f.strain),
        f.step,
        path.display()
    );
    let strain = f.strain;
    let sys = System::new(cell, f.x, f.y, f.radius, p.model());
    Ok((sys, strain, note))
}
