//! What a sweep over shear rate is reduced to: the flow curve's
//! Herschel-Bulkley fit and the power laws of the thesis (PHYSICS.md, last
//! table). The `durian report` command (issue 8) builds on these.

pub mod herschel_bulkley;
pub mod power_law;
