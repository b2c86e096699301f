//! Analyzers: processes that read a run (live or from its log) through a
//! `FrameSource` and compute the measurements of docs/src/analyzers/.
//!
//! A new analyzer is one file with a type implementing
//! [`framework::Analyzer`] (its name, parameters and summary are associated
//! items of that impl), plus one line in [`REGISTRY`].

pub mod diffusion;
pub mod displacement_field;
pub mod dissipation;
pub mod fields;
pub mod framework;
pub mod gradients;
pub mod nan_as_null;
pub mod oblique_grid;
pub mod power_law;
pub mod rectangular;
pub mod rheology;
pub mod spectra;
pub mod stats;
pub mod vacf;
pub mod velocity_distribution;
pub mod velocity_field;
pub mod windows;

use framework::Registration;

#[rustfmt::skip]
pub static REGISTRY: &[Registration] = &[
    Registration::of::<rheology::Rheology>("stress against strain; steady-state means with block errors"),
    Registration::of::<dissipation::Dissipation>("P(Gamma) on log bins, moments, the dissipation sum rule"),
    Registration::of::<velocity_distribution::Velocity>("P(|dv_y|) on log bins, raw and scaled by gdot^(2/3); <|dv|^2>"),
    Registration::of::<vacf::Vacf>("C'_vy against dt and dgamma, and dgamma* where it falls to 1/e"),
    Registration::of::<diffusion::Diffusion>("<dy^2>/(2 dgamma), alpha, P(|dy|) over multi-origin strain windows; D_e"),
    Registration::of::<velocity_field::VelocityField>("v on the oblique grid: maps, C_vy and xi, spectra, strain-rate fields, tau'(theta)"),
    Registration::of::<displacement_field::DisplacementField>("non-affine u over strain windows: maps, C_uy and xi, spectra and exponents, strain fields"),
];

/// The registration of analyzer `name`.
pub fn find(name: &str) -> Option<&'static Registration> {
    REGISTRY.iter().find(|r| r.name == name)
}

#[cfg(test)]
mod tests {
    /// The guide's parameter tables are made from each analyzer's `KEYS`:
    /// a key added to a `Parameters` struct without its line there (or a
    /// line left after its key went) would make them lie.
    #[test]
    fn every_analyzer_documents_exactly_the_keys_of_its_parameters() {
        for r in super::REGISTRY {
            let mut documented: Vec<&str> = r.keys.iter().map(|k| k.name).collect();
            let defaults = (r.defaults)();
            let mut actual: Vec<&str> = defaults.keys().map(String::as_str).collect();
            documented.sort_unstable();
            actual.sort_unstable();
            assert_eq!(
                documented, actual,
                "{}: Documented::KEYS against the struct's keys",
                r.name
            );
            for (key, default) in r.parameters() {
                assert!(
                    !key.about.is_empty(),
                    "{}.{} says nothing",
                    r.name,
                    key.name
                );
                assert_ne!(default, "(none)", "{}.{} has no default", r.name, key.name);
            }
        }
    }
}
