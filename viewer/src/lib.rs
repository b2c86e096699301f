//! The bridge to Rerun: what a run looks like (particles coloured by a
//! quantity, the sheared cell, stress/energy/dissipation series) and how
//! any analyzer's generic results are shown (scalars and series as time
//! series, histograms as bar charts, curves as line plots, 2D fields as
//! colour-mapped images), all on the simulation's `strain` timeline
//! (1 s on it = a strain of 1). The binary (`main.rs`) feeds it from the bus.

pub mod colormap;
pub mod layout;
pub mod results;
pub mod scene;

/// Entities are `/`-separated; analyzer paths go under `results/`.
pub fn set_strain(rec: &rerun::RecordingStream, strain: f64) {
    rec.set_duration_secs("strain", strain);
}
