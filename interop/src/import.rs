//! A LAMMPS run as a durian log: `durian import lammps`.
//!
//! The dump says where the particles are and the box; what it cannot say
//! (radius per type, shear rate, time step, drag and contact law) the user
//! states, and the dump is checked against it: the box's tilt must advance
//! at `gdot L` per unit time, frame after frame.
//!
//! Conventions carried over (see the dump's box in [`LammpsBox`]):
//! - LAMMPS's `fix deform ... remap x` keeps fractional coordinates fixed
//!   under the affine flow, which vanishes at the bottom of its box; durian's
//!   vanishes at mid-height. Positions are mapped through fractional
//!   coordinates in the unflipped basis `(L, 0), (gamma L, L)`, centred, and
//!   wrapped into durian's oblique cell: the same physical configuration,
//!   seen from the frame that moves with the middle of the box, so nothing
//!   jumps at LAMMPS's flips.
//! - The total strain is the tilt over L, unflipped by continuity.
//! - Velocities are made non-affine by removing `gdot (y - ylo)`, LAMMPS's
//!   streaming velocity, where they include it.
//! - The cumulative non-affine displacement is rebuilt from positions
//!   ([`crate::nonaffine`]), from 0 at the first frame.
//! - Stress from a table is LAMMPS's pressure with its sign turned
//!   (`sigma = -P`); without a table every observable is computed at the
//!   frames from the stated model, as the simulator computes them.

use crate::lammps_dump::{DumpError, DumpFrame, DumpReader};
use crate::lammps_thermo::{self, StressRow, TableError};
use crate::model_observables;
use crate::nonaffine;
use durian_schema::choices::Drag;
use durian_schema::mcap_log::{LogError, LogMessage, LogWriter, WriterOptions};
use durian_schema::v1::{EndReason, Frame, Observables, RunEnd, RunInfo};
use durian_sim::contacts::ContactLaw;
use durian_sim::lees_edwards::Cell;
use durian_sim::pair_drag::PairDrag;
use durian_sim::system::{Model as SimModel, System};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Whether a dump's velocities include LAMMPS's streaming velocity.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Velocities {
    /// Decide from the first frame that has motion: velocities that follow
    /// the flow (their slope along y is more than half of gdot) are total.
    Auto,
    /// `v = gdot (y - ylo) x^ + non-affine` (e.g. `fix nvt/sllod`).
    Total,
    /// Non-affine already (e.g. `fix brownian` with the flow done by the remap).
    NonAffine,
}

/// What the dump cannot tell.
#[derive(Clone, Debug)]
pub struct Model {
    /// Radius of each atom type.
    pub radii: BTreeMap<u32, f64>,
    pub shear_rate: f64,
    /// LAMMPS's timestep, in durian's time unit `tau_D = b / k`.
    pub dt: f64,
    pub drag: Drag,
    pub contact: ContactLaw,
    pub k: f64,
    pub b: f64,
}

#[derive(Clone, Debug)]
pub struct ImportOptions {
    pub model: Model,
    pub velocities: Velocities,
    /// The stress table (`fix ave/time` file or log), if any.
    pub thermo: Option<PathBuf>,
    pub run_id: String,
    /// The command line, kept in RunInfo.config.
    pub command: String,
}

#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    #[error(transparent)]
    Dump(#[from] DumpError),
    #[error(transparent)]
    Table(#[from] TableError),
    #[error("{}{}: {message}", path.display(), crate::lammps_dump::at_line(*line))]
    At {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{0}")]
    Model(String),
    #[error("writing the log: {0}")]
    Log(#[from] LogError),
}

/// What an import wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct ImportSummary {
    pub log: PathBuf,
    pub n: usize,
    pub l: f64,
    pub frames: u64,
    pub observables: u64,
    pub strain: (f64, f64),
    /// How the velocities were read (None: the dump has none).
    pub velocities: Option<Velocities>,
    /// The flips of LAMMPS's box crossed between the first and last frame.
    pub flips: u64,
    /// The largest displacement between two frames (must stay well below L/2).
    pub largest_step: f64,
}

/// Tilt and box may differ from the expected by this much of L (LAMMPS
/// writes the box with 16 digits; this leaves room for its own rounding).
const BOX_TOLERANCE: f64 = 1e-8;

/// Imports `dump` into `out_dir/frames.mcap`. An existing log there is
/// never overwritten, and a failed import leaves no partial log behind.
pub fn import_lammps(
    dump: &Path,
    out_dir: &Path,
    opts: &ImportOptions,
) -> Result<ImportSummary, ImportError> {
    let log_path = out_dir.join("frames.mcap");
    if log_path.exists() {
        return Err(ImportError::Model(format!(
            "{} exists already: choose another --out (an import never overwrites a log)",
            log_path.display()
        )));
    }
    let imported = import_into(dump, out_dir, opts);
    if imported.is_err() {
        let _ = std::fs::remove_file(&log_path);
    }
    imported
}

fn import_into(
    dump: &Path,
    out_dir: &Path,
    opts: &ImportOptions,
) -> Result<ImportSummary, ImportError> {
    let m = &opts.model;
    check_model(m)?;
    // The run's last timestep, for its target strain in RunInfo (written
    // before the frames): a quick pass over the TIMESTEP items.
    let last_timestep = crate::lammps_dump::last_timestep(dump)?;
    let mut reader = DumpReader::open(dump)?;
    let first = reader.next_frame()?.ok_or_else(|| ImportError::At {
        path: dump.into(),
        line: 0,
        message: "no frame in this file".into(),
    })?;
    let at = |f: &DumpFrame, message: String| ImportError::At {
        path: dump.into(),
        line: f.line,
        message,
    };
    let b0 = first.cell;
    let l = b0.lx();
    if (b0.ly() - l).abs() > BOX_TOLERANCE * l {
        return Err(at(
            &first,
            format!(
                "the box is {} x {}; durian's cell is square",
                b0.lx(),
                b0.ly()
            ),
        ));
    }
    let mut radius = Vec::with_capacity(first.id.len());
    for &t in &first.kind {
        radius.push(*m.radii.get(&t).ok_or_else(|| {
            at(
                &first,
                format!("atom type {t} has no radius: give --radius {t}=R"),
            )
        })?);
    }
    let n = first.id.len();
    let (ts0, strain0) = (first.timestep, b0.xy / l);
    let velocities = first.v.as_ref().map(|_| opts.velocities);
    let stress = match &opts.thermo {
        Some(p) => Some(lammps_thermo::read(p)?),
        None => None,
    };

    std::fs::create_dir_all(out_dir)
        .map_err(|e| ImportError::Model(format!("{}: {e}", out_dir.display())))?;
    let log_path = out_dir.join("frames.mcap");
    let phi = radius
        .iter()
        .map(|r| std::f64::consts::PI * r * r)
        .sum::<f64>()
        / (l * l);
    let (r_small, r_large, frac_large) = radius_recipe(&radius);
    let mut info = RunInfo {
        run_id: opts.run_id.clone(),
        n: n as u64,
        lx: l,
        ly: l,
        phi,
        drag: m.drag.to_string(),
        contact: m.contact.to_string(),
        k: m.k,
        b: m.b,
        mass: 0.0,
        dt: m.dt,
        integrator: "lammps".into(),
        shear_rate: m.shear_rate,
        initial_strain: strain0,
        software_version: durian_schema::software_version().into(),
        start_time_unix_ns: now_ns(),
        radius_small: r_small,
        radius_large: r_large,
        fraction_large: frac_large,
        radii: radius.clone(),
        packing: format!("LAMMPS dump {} from timestep {ts0}", dump.display()),
        target_strain: strain0 + m.shear_rate * m.dt * last_timestep.saturating_sub(ts0) as f64,
        particle_ids: first.id.clone(),
        config: opts.command.clone(),
        ..Default::default()
    };

    // One pass over the dump (it may be large). RunInfo needs the frame
    // interval, which the second frame tells, so the first frame waits.
    let mut state = State {
        l,
        gdot: m.shear_rate,
        dt: m.dt,
        ts0,
        strain0,
        model: SimModel {
            law: m.contact,
            k: m.k,
            b: m.b,
            skin: 0.3,
        },
        drag: m.drag,
        radius,
        velocities,
        ux: vec![0.0; n],
        uy: vec![0.0; n],
        prev: None,
        largest: 0.0,
        flips: 0,
        pair_drag: PairDrag::new(0.0, m.dt, 0.0, 0.0),
    };
    let mut out = Output {
        writer: LogWriter::create(&log_path, WriterOptions::default())?,
        rows: stress.map(|s| s.into_iter().peekable()),
        last_row: None,
        frames: 0,
        observables: 0,
        table: opts.thermo.clone().unwrap_or_default(),
    };
    let mut waiting = Some(
        state
            .frame(&first, &opts.run_id)
            .map_err(|e| at(&first, e))?,
    );
    let mut last = (0u64, strain0);
    let ids = first.id.clone();
    let mut write_info =
        |out: &mut Output, interval: Option<(u64, f64)>| -> Result<(), ImportError> {
            if let Some((steps, strain)) = interval {
                (
                    info.frame_interval,
                    info.frame_strain,
                    info.observable_interval,
                ) = (steps, strain, steps);
            }
            out.writer.send(LogMessage::Run(info.clone()))?;
            Ok(())
        };
    while let Some(f) = reader.next_frame()? {
        if f.id != ids {
            let missing = ids.iter().find(|i| f.id.binary_search(i).is_err());
            return Err(at(
                &f,
                match missing {
                    Some(i) => format!(
                        "atom id {i} of the first frame is not in this one (atoms must stay the same)"
                    ),
                    None => format!(
                        "{} atoms where the first frame has {n}; they must stay the same",
                        f.id.len()
                    ),
                },
            ));
        }
        let before = state.prev_timestep();
        if f.timestep <= before {
            return Err(at(
                &f,
                format!(
                    "timestep {} is not after the frame before it ({before}): frames must be in time order",
                    f.timestep
                ),
            ));
        }
        let c = f.cell;
        if [c.xlo - b0.xlo, c.ylo - b0.ylo, c.lx() - l, c.ly() - l]
            .iter()
            .any(|d| d.abs() > BOX_TOLERANCE * l)
        {
            return Err(at(
                &f,
                format!(
                    "the box changes from {b0:?} to {c:?}: durian's cell is fixed, only its tilt moves"
                ),
            ));
        }
        let (frame, obs) = state.frame(&f, &opts.run_id).map_err(|e| at(&f, e))?;
        if let Some((first, first_obs)) = waiting.take() {
            write_info(&mut out, Some((frame.step, frame.strain - first.strain)))?;
            out.write(first, first_obs, &state)?;
        }
        last = (frame.step, frame.strain);
        out.write(frame, obs, &state)?;
    }
    if let Some((first, first_obs)) = waiting.take() {
        // A dump of one frame.
        write_info(&mut out, None)?;
        out.write(first, first_obs, &state)?;
    }
    out.writer.send(LogMessage::End(RunEnd {
        step: last.0,
        time: last.0 as f64 * m.dt,
        strain: last.1,
        message: format!("imported from {}", dump.display()),
        ..RunEnd::with_reason(EndReason::Completed)
    }))?;
    let (frames, observables) = (out.frames, out.observables);
    out.writer.finish()?;
    Ok(ImportSummary {
        log: log_path,
        n,
        l,
        frames,
        observables,
        strain: (strain0, last.1),
        velocities: state.velocities,
        flips: state.flips,
        largest_step: state.largest,
    })
}

/// The log being written, and the stress table's rows still to come.
struct Output {
    writer: LogWriter,
    rows: Option<std::iter::Peekable<std::vec::IntoIter<StressRow>>>,
    last_row: Option<u64>,
    frames: u64,
    observables: u64,
    table: PathBuf,
}

impl Output {
    /// A frame, after the observables up to its step: the table's rows
    /// where there is a table, else the frame's own from the model.
    fn write(&mut self, frame: Frame, own: Observables, state: &State) -> Result<(), ImportError> {
        match &mut self.rows {
            Some(rows) => {
                let upto = frame.step + state.ts0;
                while let Some(r) = rows.next_if(|r| r.timestep <= upto) {
                    if r.timestep < state.ts0 {
                        continue;
                    }
                    match self.last_row {
                        // A log repeats the last row of a run as the first of the next.
                        Some(t) if t == r.timestep => continue,
                        Some(t) if t > r.timestep => {
                            return Err(ImportError::At {
                                path: self.table.clone(),
                                line: r.line,
                                message: format!(
                                    "timestep {} comes after {t}: rows must be in time order",
                                    r.timestep
                                ),
                            });
                        }
                        _ => {}
                    }
                    self.writer
                        .send(LogMessage::Observables(state.row_observables(&r)))?;
                    self.observables += 1;
                    self.last_row = Some(r.timestep);
                }
            }
            None => {
                self.writer.send(LogMessage::Observables(own))?;
                self.observables += 1;
            }
        }
        self.writer.send(LogMessage::Frame(frame))?;
        self.frames += 1;
        Ok(())
    }
}

fn check_model(m: &Model) -> Result<(), ImportError> {
    let bad = |s: String| Err(ImportError::Model(s));
    if !(m.shear_rate.is_finite() && m.shear_rate > 0.0) {
        return bad(format!(
            "--shear-rate {}: must be positive (the dump's tilt is checked against it)",
            m.shear_rate
        ));
    }
    if !(m.dt.is_finite() && m.dt > 0.0) {
        return bad(format!("--dt {}: must be LAMMPS's positive timestep", m.dt));
    }
    if !(m.k > 0.0 && m.b > 0.0) {
        return bad(format!("--k {} --b {}: both must be positive", m.k, m.b));
    }
    if m.radii.is_empty() {
        return bad("give each atom type a radius: --radius 1=0.7 --radius 2=0.5".into());
    }
    if let Some((t, r)) = m.radii.iter().find(|(_, r)| !(r.is_finite() && **r > 0.0)) {
        return bad(format!("--radius {t}={r}: must be positive"));
    }
    Ok(())
}

/// Least-squares slope of `v` against `f`.
fn slope(f: &[f64], v: &[f64]) -> f64 {
    let n = f.len() as f64;
    let (mf, mv) = (f.iter().sum::<f64>() / n, v.iter().sum::<f64>() / n);
    let cov: f64 = f.iter().zip(v).map(|(a, b)| (a - mf) * (b - mv)).sum();
    let var: f64 = f.iter().map(|a| (a - mf) * (a - mf)).sum();
    if var > 0.0 { cov / var } else { 0.0 }
}

/// RunInfo's two-size recipe where the radii have two values (else the
/// smallest and largest, with the fraction of the largest).
fn radius_recipe(radius: &[f64]) -> (f64, f64, f64) {
    let lo = radius.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = radius.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let large = radius.iter().filter(|r| **r == hi).count() as f64 / radius.len() as f64;
    (lo, hi, large)
}

fn now_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i64)
}

/// The conversion's state from frame to frame.
struct State {
    l: f64,
    gdot: f64,
    dt: f64,
    ts0: u64,
    strain0: f64,
    model: SimModel,
    drag: Drag,
    radius: Vec<f64>,
    velocities: Option<Velocities>,
    ux: Vec<f64>,
    uy: Vec<f64>,
    /// The previous frame's timestep and positions (durian's convention).
    prev: Option<(u64, Vec<f64>, Vec<f64>)>,
    largest: f64,
    flips: u64,
    /// Pair drag's contact network, rebuilt in place for each frame.
    pair_drag: PairDrag,
}

impl State {
    fn prev_timestep(&self) -> u64 {
        self.prev.as_ref().map_or(0, |p| p.0)
    }

    fn strain_at(&self, timestep: u64) -> f64 {
        self.strain0 + self.gdot * self.dt * (timestep - self.ts0) as f64
    }

    /// One dump frame as a durian frame and its observables from the
    /// model (the cumulative displacement carried on); an error if the
    /// box's tilt is not where the shear rate puts it.
    fn frame(&mut self, f: &DumpFrame, run_id: &str) -> Result<(Frame, Observables), String> {
        let (l, n) = (self.l, f.id.len());
        // The tilt, unflipped: the expected strain picks the flip count.
        let expected = self.strain_at(f.timestep);
        let raw = f.cell.xy / l;
        let strain = raw + (expected - raw).round();
        if (strain - expected).abs() > BOX_TOLERANCE.max(1e-9 * expected.abs()) * 100.0 {
            return Err(format!(
                "the box's tilt {} gives strain {strain} (modulo 1), but --shear-rate {} x --dt {} x {} steps \
                 from the first frame gives {expected}: a box that jumps, or other shear parameters",
                f.cell.xy,
                self.gdot,
                self.dt,
                f.timestep - self.ts0
            ));
        }
        // durian's cell flips as the strain passes each half-integer.
        let passed = |g: f64| (g - 0.5).ceil();
        self.flips = (passed(strain) - passed(self.strain0)).max(0.0) as u64;
        let cell = Cell::new(l, l, strain);
        let (mut x, mut y) = (Vec::with_capacity(n), Vec::with_capacity(n));
        let mut f2s = Vec::with_capacity(n);
        for i in 0..n {
            let (f1, f2) = f.cell.fractional(f.x[i], f.y[i]);
            // The same point in the unflipped basis (L, 0), (strain L, L).
            let f1 = f1 + f2 * (f.cell.xy - strain * l) / l;
            let (xc, yc) = ((f1 - 0.5) * l + (f2 - 0.5) * strain * l, (f2 - 0.5) * l);
            let (xw, yw) = cell.wrap(xc, yc);
            x.push(xw);
            y.push(yw);
            f2s.push(f2 - f2.floor());
        }
        if let Some((ts, px, py)) = &self.prev {
            let gdot_dt = self.gdot * self.dt * (f.timestep - ts) as f64;
            let moved = nonaffine::accumulate(
                &cell,
                gdot_dt,
                (px, py),
                (&x, &y),
                (&mut self.ux, &mut self.uy),
            );
            if moved > 0.25 * l {
                return Err(format!(
                    "a particle moved {moved:.3} (more than L/4) since the frame before: frames too far \
                     apart for the displacement to be rebuilt"
                ));
            }
            self.largest = self.largest.max(moved);
        }
        // Auto: decided by the first frame that has motion (a run often
        // starts from rest); LAMMPS's streaming velocity has slope gdot L
        // in the fractional height.
        if let (Some(Velocities::Auto), Some((vx, vy))) = (self.velocities, &f.v)
            && vx.iter().chain(vy).any(|v| *v != 0.0)
        {
            let total = slope(&f2s, vx) / l > 0.5 * self.gdot;
            self.velocities = Some(if total {
                Velocities::Total
            } else {
                Velocities::NonAffine
            });
        }
        let (vx, vy) = match (&f.v, self.velocities) {
            // LAMMPS's streaming velocity vanishes at the bottom of its box.
            (Some((vx, vy)), Some(Velocities::Total)) => (
                (0..n).map(|i| vx[i] - self.gdot * f2s[i] * l).collect(),
                vy.clone(),
            ),
            (Some((vx, vy)), _) => (vx.clone(), vy.clone()),
            (None, _) => (vec![0.0; n], vec![0.0; n]),
        };
        let mut sys = System::new(cell, x.clone(), y.clone(), self.radius.clone(), self.model);
        let velocities = f.v.as_ref().map(|_| (&vx[..], &vy[..]));
        let oblique: Vec<(f64, f64)> = (0..n).map(|i| cell.to_oblique(x[i], y[i])).collect();
        let step = f.timestep - self.ts0;
        let obs = Observables {
            step,
            time: step as f64 * self.dt,
            strain,
            tilt: cell.tilt,
            ..model_observables::at(
                &mut sys,
                self.drag,
                self.gdot,
                &mut self.pair_drag,
                velocities,
            )
        };
        let dissipation = obs.dissipation;
        let frame = Frame {
            run_id: run_id.into(),
            step,
            time: obs.time,
            strain,
            tilt: cell.tilt,
            lx: l,
            ly: l,
            shear_rate: self.gdot,
            drag: self.drag.to_string(),
            sigma_xx: obs.sigma_xx,
            sigma_xy: obs.sigma_xy,
            sigma_yy: obs.sigma_yy,
            energy: obs.energy,
            dissipation,
            x: oblique.iter().map(|p| p.0).collect(),
            y: oblique.iter().map(|p| p.1).collect(),
            vx,
            vy,
            ux: self.ux.clone(),
            uy: self.uy.clone(),
            radius: self.radius.clone(),
        };
        self.prev = Some((f.timestep, x, y));
        Ok((frame, obs))
    }

    fn row_observables(&self, r: &StressRow) -> Observables {
        let step = r.timestep - self.ts0;
        let strain = self.strain_at(r.timestep);
        Observables {
            step,
            time: step as f64 * self.dt,
            strain,
            tilt: Cell::new(self.l, self.l, strain).tilt,
            sigma_xx: -r.pxx,
            sigma_xy: -r.pxy,
            sigma_yy: -r.pyy,
            energy: r.pe.unwrap_or(f64::NAN),
            dissipation: f64::NAN,
            gamma: f64::NAN,
            max_overlap: f64::NAN,
            ..Default::default()
        }
    }
}
