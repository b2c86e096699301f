//! What the two field analyzers (velocity_field, displacement_field)
//! share: [`parameters`], their `[[analyzer]]` keys and the oblique grid;
//! [`accumulators`], each scalar field's maps, correlations and spectra
//! averaged over frames and emitted as results; [`summary`], what their
//! summaries hold per field.

pub mod accumulators;
pub mod parameters;
pub mod summary;
