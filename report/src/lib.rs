//! What a sweep over shear rate is reduced to: the flow curve's
//! Herschel-Bulkley fit and the power laws of the thesis (docs/src/model.md, last
//! table), from the run directories' summaries, and the plotting code that
//! draws them (also used by the viewer, which shows curves and maps as
//! rendered plots with real axes).

pub mod colormap;
pub mod cost;
pub mod document;
pub mod effective_temperature;
pub mod herschel_bulkley;
pub mod plots;
pub mod runs;
pub mod spectral_window;
pub mod yield_stress;

/// The power-law fit the analyzers use too.
pub use durian_analyzers::power_law;
