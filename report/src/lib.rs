//! What a sweep over shear rate is reduced to: the flow curve's
//! Herschel-Bulkley fit and the power laws of the thesis (PHYSICS.md, last
//! table), from the run directories' summaries. `durian report` builds on
//! these (plots: issue 8, not yet).

pub mod herschel_bulkley;
pub mod plots;
pub mod power_law;
pub mod report;
pub mod runs;
