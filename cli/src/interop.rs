//! `durian import lammps` and `durian export extxyz` over the interop crate.

use anyhow::Context;
use clap::{Subcommand, ValueEnum};
use durian_interop::import::{self, ImportOptions, Model, Velocities};
use durian_schema::choices::Drag;
use durian_sim::contacts::ContactLaw;
use std::collections::BTreeMap;
use std::path::PathBuf;

#[derive(Subcommand, Debug)]
pub enum ImportCommand {
    /// A LAMMPS text dump (`dump custom` with id type x y or xs ys, optionally
    /// vx vy; plain or gzipped) as a durian run directory (DIR/frames.mcap),
    /// which every analyzer reads.
    Lammps(LammpsArgs),
}

#[derive(clap::Args, Debug)]
pub struct LammpsArgs {
    /// The dump file (e.g. dump.lammpstrj or dump.lammpstrj.gz).
    pub dump: PathBuf,
    /// The run directory to write (its log: DIR/frames.mcap).
    #[arg(long)]
    pub out: PathBuf,
    /// A `fix ave/time` file or LAMMPS log with the pressure tensor
    /// (c_ID[1] c_ID[2] c_ID[4] of a `compute pressure`, or Pxx Pyy Pxy):
    /// the observables then come from it; without it they are computed at
    /// the frames from the model below.
    #[arg(long)]
    pub thermo: Option<PathBuf>,
    /// Radius of an atom type, TYPE=R; once per type (e.g. --radius 1=0.7 --radius 2=0.5).
    #[arg(long = "radius", value_parser = parse_radius, required = true)]
    pub radii: Vec<(u32, f64)>,
    /// The shear rate of the run (1/tau_D); the box's tilt is checked against it.
    #[arg(long)]
    pub shear_rate: f64,
    /// LAMMPS's timestep (in tau_D).
    #[arg(long)]
    pub dt: f64,
    /// The drag law of the run.
    #[arg(long, value_enum, default_value_t = Drag::Mean)]
    pub drag: Drag,
    #[arg(long, value_enum, default_value_t = ContactLaw::Harmonic)]
    pub contact: ContactLaw,
    /// Contact stiffness k.
    #[arg(long, default_value_t = 1.0)]
    pub k: f64,
    /// Drag coefficient b.
    #[arg(long, default_value_t = 1.0)]
    pub b: f64,
    /// Whether the dump's vx vy include LAMMPS's streaming velocity gdot (y - ylo).
    #[arg(long, value_enum, default_value_t = VelocityArg::Auto)]
    pub velocities: VelocityArg,
    /// The run id in the log (default: the output directory's name).
    #[arg(long)]
    pub run_id: Option<String>,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum VelocityArg {
    /// Total if they follow the flow (slope along y above gdot / 2), else non-affine.
    Auto,
    Total,
    NonAffine,
}

#[derive(Subcommand, Debug)]
pub enum ExportCommand {
    /// Extended XYZ (OVITO, ASE): one block per frame, the sheared cell as
    /// Lattice, radius, non-affine velocity and displacement per particle.
    Extxyz {
        /// The log (e.g. runs/NAME/frames.mcap).
        log: PathBuf,
        /// Only frames with strain in A..B.
        #[arg(long, value_parser = parse_strain_window)]
        strain: Option<(f64, f64)>,
        /// The file to write (e.g. run.xyz).
        #[arg(long)]
        out: PathBuf,
    },
}

fn parse_radius(s: &str) -> Result<(u32, f64), String> {
    let (t, r) = s
        .split_once('=')
        .ok_or_else(|| format!("{s:?}: want TYPE=R, e.g. 1=0.7"))?;
    let t = t
        .trim()
        .parse::<u32>()
        .map_err(|_| format!("{s:?}: the type {t:?} is not a whole number"))?;
    let r = r
        .trim()
        .parse::<f64>()
        .map_err(|_| format!("{s:?}: the radius {r:?} is not a number"))?;
    Ok((t, r))
}

fn parse_strain_window(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = crate::parse_range(s, "A..B, e.g. 0.5..1.0")?;
    if a > b {
        return Err(format!("{s:?}: the window is empty"));
    }
    Ok((a, b))
}

pub fn run_import(cmd: &ImportCommand) -> anyhow::Result<()> {
    let ImportCommand::Lammps(a) = cmd;
    let mut radii = BTreeMap::new();
    for &(t, r) in &a.radii {
        if radii.insert(t, r).is_some() {
            anyhow::bail!("--radius {t}=...: given twice");
        }
    }
    let run_id = a.run_id.clone().unwrap_or_else(|| {
        a.out
            .file_name()
            .map_or_else(|| "lammps".into(), |n| n.to_string_lossy().into_owned())
    });
    let opts = ImportOptions {
        model: Model {
            radii,
            shear_rate: a.shear_rate,
            dt: a.dt,
            drag: a.drag,
            contact: a.contact,
            k: a.k,
            b: a.b,
        },
        velocities: match a.velocities {
            VelocityArg::Auto => Velocities::Auto,
            VelocityArg::Total => Velocities::Total,
            VelocityArg::NonAffine => Velocities::NonAffine,
        },
        thermo: a.thermo.clone(),
        run_id,
        command: std::env::args().collect::<Vec<_>>().join(" "),
    };
    let s = import::import_lammps(&a.dump, &a.out, &opts)?;
    let velocities = match s.velocities {
        None => "none in the dump (set to 0)".to_string(),
        Some(Velocities::Total) => "total, the streaming velocity removed".into(),
        Some(Velocities::NonAffine) => "non-affine as given".into(),
        Some(Velocities::Auto) => "all zero".into(),
    };
    eprintln!(
        "durian: {} frames of {} particles (L = {}) and {} observables records into {}\n  strain {} .. {} ({} flips of the box), velocities {velocities}, largest move between frames {:.3}",
        s.frames,
        s.n,
        s.l,
        s.observables,
        s.log.display(),
        s.strain.0,
        s.strain.1,
        s.flips,
        s.largest_step
    );
    Ok(())
}

pub fn run_export(cmd: &ExportCommand) -> anyhow::Result<()> {
    let ExportCommand::Extxyz { log, strain, out } = cmd;
    let s = durian_interop::extxyz::export(log, *strain, out)
        .with_context(|| format!("exporting {}", log.display()))?;
    eprintln!(
        "durian: {} frames of {} particles into {}{}",
        s.frames,
        s.particles,
        out.display(),
        if s.complete {
            ""
        } else {
            " (the log is cut short; exported up to its end)"
        }
    );
    Ok(())
}
