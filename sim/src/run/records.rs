//! The records a run emits, made from its state: `RunInfo` once, the
//! observables and frames of a step, and `RunEnd`.

use super::Simulation;
use crate::drag::DragLaw;
use crate::evaluation::Evaluation;
use crate::lees_edwards::Cell;
use crate::params::Resolved;
use crate::rkc::{DT_BINS, dt_bin_edge};
use crate::system::System;
use durian_schema::v1::{EndReason, Observables, RunEnd, RunInfo};

impl Simulation {
    pub(super) fn end_record(&self, reason: EndReason, message: String) -> RunEnd {
        let mut end = RunEnd {
            step: self.step,
            time: self.res.dt * self.step as f64,
            strain: self.strain_at(self.step),
            message,
            ..RunEnd::with_reason(reason)
        };
        if let Some(st) = self.law.step_stats() {
            end.steps_taken = st.taken;
            end.steps_rejected = st.rejected;
            end.force_evaluations = st.force_evaluations;
            end.velocity_solves = st.velocity_solves;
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
    pub(super) fn observables_at(&self, e: &Evaluation, cell: &Cell, step: u64) -> Observables {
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
                velocity_solves: st.velocity_solves,
                step_dt: st.dt_last,
                ..Default::default()
            },
            None => Observables::default(),
        }
    }

    /// The frame of the current step into `self.frame`, whose buffers are
    /// reused from frame to frame.
    pub(super) fn fill_frame(&mut self, e: &Evaluation) {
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
}

pub(super) fn run_info(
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
            law.drag(),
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
        drag: law.drag().as_str().into(),
        contact: p.contact.as_str().into(),
        k: p.k,
        b: p.b,
        mass: p.mass,
        dt: res.dt,
        integrator: law.integrator().as_str().into(),
        shear_rate: p.shear_rate,
        target_strain: initial_strain + p.shear_rate * res.dt * res.steps as f64,
        seed: p.seed,
        frame_strain: p.shear_rate * res.dt * res.frame_interval as f64,
        frame_interval: res.frame_interval,
        observable_interval: p.observable_interval,
        threads: res.threads as u32,
        software_version: durian_schema::software_version().into(),
        start_time_unix_ns: start,
        radius_small: p.radius_small,
        radius_large: p.radius_large,
        fraction_large: p.fraction_large,
        radii: sys.radius.clone(),
        initial_strain,
        packing,
        skin: p.skin,
        config: toml::to_string(p).unwrap_or_default(),
        step_tolerance: if res.adaptive() {
            p.step_tolerance
        } else {
            0.0
        },
        particle_ids: Vec::new(),
    }
}
