//! Durian's bubble model: soft bidisperse disks with harmonic (or Hertzian)
//! repulsion and viscous drag (mean or pair), sheared through Lees-Edwards
//! boundaries. See `docs/src/model.md` (the guide's chapter on the model) for the model and conventions.
//!
//! Reading order: [`lees_edwards`] (the sheared cell), [`contacts`] (pair
//! laws), [`neighbors`] (Verlet lists), [`forces`] (forces, energy, virial),
//! [`drag`] (the drag-law interface) with [`mean_drag`] (adaptive steps in
//! [`rkc`]) and [`pair_drag`]
//! (its velocity system in [`contact_laplacian`]),
//! [`packing`] (set-up), [`params`] (checked once into what a run is made
//! of) with the named choices of `durian_schema::choices`, [`run`] (the loop,
//! its set-up and its sinks), [`checkpoint`];
//! [`team`] runs the step's block loops on several threads; [`terminal_numbers`]
//! formats numbers for terminal lines.

// Index loops over several parallel columns (x, y, vx, ...) read better
// than zipped iterators in numerical kernels.
#![allow(clippy::needless_range_loop)]

pub mod blocks;
pub mod checkpoint;
pub mod contact_laplacian;
pub mod contacts;
pub mod dissection;
pub mod drag;
pub mod evaluation;
pub mod forces;
pub mod lees_edwards;
pub mod mean_drag;
pub mod neighbors;
pub mod packing;
pub mod pair_drag;
pub mod params;
pub mod power_iteration;
pub mod rkc;
pub mod run;
pub mod run_dir;
pub mod stability;
pub mod system;
pub mod team;
pub mod terminal_numbers;

pub use params::SimParams;
pub use run::{Control, LogSink, Outcome, Simulation, Sink};
