//! Synthetic runs for tests and benchmarks: frames with the statistics of a
//! real packing (bidisperse radii at phi = 0.9, positions filling the cell,
//! small non-affine velocities, random-walk displacements), made without the
//! simulator so that the schema can be tested on its own.

pub mod fuzz;

use crate::mcap_log::LogMessage;
use crate::rng::Rng;
use crate::v1::{Frame, Observables, RunEnd, RunInfo};

/// The parameters of a synthetic run of `n` particles at phi = 0.9.
pub fn run_info(run_id: &str, n: usize, shear_rate: f64) -> RunInfo {
    let radii: Vec<f64> = (0..n).map(|i| if i % 2 == 0 { 0.5 } else { 0.7 }).collect();
    let area: f64 = radii.iter().map(|r| std::f64::consts::PI * r * r).sum();
    let l = (area / 0.9).sqrt();
    RunInfo {
        run_id: run_id.into(),
        n: n as u64,
        lx: l,
        ly: l,
        phi: 0.9,
        drag: "mean".into(),
        contact: "harmonic".into(),
        k: 1.0,
        b: 1.0,
        dt: 0.1,
        integrator: "heun".into(),
        shear_rate,
        target_strain: 1.0,
        seed: 1,
        frame_strain: 1e-3,
        frame_interval: (1e-3 / (shear_rate * 0.1)).round().max(1.0) as u64,
        observable_interval: 1,
        threads: 1,
        software_version: crate::software_version().into(),
        radius_small: 0.5,
        radius_large: 0.7,
        fraction_large: 0.5,
        radii,
        packing: "synthetic (durian_schema::testing)".into(),
        ..Default::default()
    }
}

/// A generator of successive frames of a synthetic run.
pub struct SyntheticRun {
    pub info: RunInfo,
    rng: Rng,
    frame: Frame,
    step: u64,
}

impl SyntheticRun {
    pub fn new(run_id: &str, n: usize, shear_rate: f64, seed: u64) -> Self {
        let info = run_info(run_id, n, shear_rate);
        let mut rng = Rng::new(seed);
        let l = info.lx;
        let side = (n as f64).sqrt().ceil() as usize;
        let spacing = l / side as f64;
        let mut frame = Frame {
            run_id: run_id.into(),
            lx: l,
            ly: l,
            shear_rate,
            drag: info.drag.clone(),
            radius: info.radii.clone(),
            ..Default::default()
        };
        for i in 0..n {
            let (a, b) = ((i % side) as f64, (i / side) as f64);
            frame
                .x
                .push(-l / 2.0 + (a + 0.5 + 0.2 * rng.normal()) * spacing);
            frame
                .y
                .push(-l / 2.0 + (b + 0.5 + 0.2 * rng.normal()) * spacing);
        }
        frame.vx = vec![0.0; n];
        frame.vy = vec![0.0; n];
        frame.ux = vec![0.0; n];
        frame.uy = vec![0.0; n];
        Self {
            info,
            rng,
            frame,
            step: 0,
        }
    }

    /// Advances by one frame interval and returns the frame.
    pub fn next_frame(&mut self) -> &Frame {
        let steps = self.info.frame_interval.max(1);
        let dt = self.info.dt * steps as f64;
        let gdot = self.info.shear_rate;
        let f = &mut self.frame;
        f.step = self.step;
        f.time = self.step as f64 * self.info.dt;
        f.strain = gdot * f.time;
        let frac = f.strain - f.strain.round();
        f.tilt = frac * f.lx;
        f.sigma_xy = 1e-3 * (1.0 + 0.2 * self.rng.normal());
        f.sigma_xx = 5e-2 * (1.0 + 0.01 * self.rng.normal());
        f.sigma_yy = f.sigma_xx;
        f.energy = 1e-2 * (1.0 + 0.1 * self.rng.normal());
        f.dissipation = f.sigma_xy * f.lx * f.ly * gdot;
        let scale = 3.0 * gdot.powf(2.0 / 3.0);
        for i in 0..f.x.len() {
            f.vx[i] = scale * self.rng.normal();
            f.vy[i] = scale * self.rng.normal();
            f.ux[i] += f.vx[i] * dt;
            f.uy[i] += f.vy[i] * dt;
            f.x[i] = wrap(f.x[i] + (gdot * f.y[i] + f.vx[i]) * dt, f.lx);
            f.y[i] = wrap(f.y[i] + f.vy[i] * dt, f.ly);
        }
        self.step += steps;
        &self.frame
    }

    /// Observables matching the last frame.
    pub fn observables(&self) -> Observables {
        let f = &self.frame;
        Observables {
            step: f.step,
            time: f.time,
            strain: f.strain,
            tilt: f.tilt,
            sigma_xx: f.sigma_xx,
            sigma_xy: f.sigma_xy,
            sigma_yy: f.sigma_yy,
            energy: f.energy,
            dissipation: f.dissipation,
            gamma: f.dissipation / f.shear_rate,
            contacts: 2 * f.x.len() as u64,
            max_overlap: 0.05,
            ..Default::default()
        }
    }

    /// A whole run as log messages: run info, `frames` frames each with its
    /// observables, and the end record.
    pub fn messages(&mut self, frames: usize) -> Vec<LogMessage> {
        let mut out = vec![LogMessage::Run(self.info.clone())];
        for _ in 0..frames {
            let frame = self.next_frame().clone();
            out.push(LogMessage::Observables(self.observables()));
            out.push(LogMessage::Frame(frame));
        }
        let f = &self.frame;
        out.push(LogMessage::End(RunEnd {
            step: f.step,
            time: f.time,
            strain: f.strain,
            message: String::new(),
            ..RunEnd::with_reason(crate::v1::EndReason::Completed)
        }));
        out
    }
}

fn wrap(v: f64, l: f64) -> f64 {
    v - l * (v / l).round()
}
