//! durian beside the tools people already have: LAMMPS trajectories in
//! (`durian import lammps`), extended XYZ out for OVITO and ASE
//! (`durian export extxyz`).
//!
//! - [`lammps_dump`]: LAMMPS text dumps, plain or gzipped, frame by frame.
//! - [`lammps_thermo`]: the stress of a run from a `fix ave/time` file or a log.
//! - [`nonaffine`]: the non-affine displacement rebuilt from positions.
//! - [`import`]: a dump (and table) as a durian log.
//! - [`model_observables`]: a frame's observables recomputed from the stated model.
//! - [`extxyz`]: a durian log as extended XYZ.

pub mod extxyz;
pub mod import;
pub mod lammps_dump;
pub mod lammps_thermo;
pub mod model_observables;
pub mod nonaffine;
