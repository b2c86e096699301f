//! Analyzers: processes that read a run (live or from its log) through a
//! `FrameSource` and compute the measurements of PHYSICS.md.
//!
//! A new analyzer is one file with a type implementing
//! [`framework::Analyzer`] and a `build` function, plus one line in
//! [`REGISTRY`].

pub mod diffusion;
pub mod displacement_field;
pub mod dissipation;
pub mod field_options;
pub mod field_stats;
pub mod field_summary;
pub mod framework;
pub mod gradients;
pub mod oblique_grid;
pub mod power_law;
pub mod rectangular;
pub mod rheology;
pub mod spectra;
pub mod stats;
pub mod vacf;
pub mod velocity;
pub mod velocity_field;
pub mod windows;

use framework::Registration;

#[rustfmt::skip]
pub static REGISTRY: &[Registration] = &[
    Registration { name: "rheology", about: "stress against strain; steady-state means with block errors", build: rheology::build },
    Registration { name: "dissipation", about: "P(Gamma) on log bins, moments, the dissipation sum rule", build: dissipation::build },
    Registration { name: "velocity", about: "P(|dv_y|) on log bins, raw and scaled by gdot^(2/3); <|dv|^2>", build: velocity::build },
    Registration { name: "vacf", about: "C'_vy against dt and dgamma, and dgamma* where it falls to 1/e", build: vacf::build },
    Registration { name: "diffusion", about: "<dy^2>/(2 dgamma), alpha, P(|dy|) over multi-origin strain windows; D_e", build: diffusion::build },
    Registration { name: "velocity_field", about: "v on the oblique grid: maps, C_vy and xi, spectra, strain-rate fields, tau'(theta)", build: velocity_field::build },
    Registration { name: "displacement_field", about: "non-affine u over strain windows: maps, C_uy and xi, spectra and exponents, strain fields", build: displacement_field::build },
];

/// The registration of analyzer `name`.
pub fn find(name: &str) -> Option<&'static Registration> {
    REGISTRY.iter().find(|r| r.name == name)
}
