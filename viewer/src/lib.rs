//! The bridge to Rerun: what a run looks like (particles coloured by a
//! quantity, the sheared cell, stress/energy/dissipation series) and how
//! any analyzer's generic results are shown (scalars and series as time
//! series; curves, histograms and 2D fields as rendered plots with axes and
//! colour bars), all on the simulation's strain timeline. The binary
//! (`main.rs`) feeds it from the bus.

pub mod layout;
pub mod results;
pub mod scene;

/// The strain timeline. Rerun's timelines are integer sequences or times
/// (a duration timeline would read strain 0.1 as "+100 ms"), so strain is
/// counted in units of 1e-4 and the timeline's name says so: 1500 on it is
/// a strain of 0.15. Finer than any frame interval in use (1e-3 by default).
pub const STRAIN_TIMELINE: &str = "strain [1e-4]";

/// Entities are `/`-separated; analyzer paths go under `results/`.
pub fn set_strain(rec: &rerun::RecordingStream, strain: f64) {
    rec.set_time_sequence(STRAIN_TIMELINE, (strain * 1e4).round() as i64);
}
