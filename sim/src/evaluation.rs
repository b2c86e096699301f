//! What one evaluation of the dynamics gives the run loop (the forces'
//! totals, the dissipation, the pair-drag solve's counts), and why a step
//! cannot go on: below the drag laws and the integrators, which both make
//! them.

use crate::forces::Totals;

/// The state at the current step, as the observables need it.
#[derive(Clone, Copy, Debug, Default)]
pub struct Evaluation {
    pub totals: Totals,
    /// Dissipation rate Q.
    pub dissipation: f64,
    /// Pair drag: `sum f^D_a r_b` over contacts (xx, xy, yy), not yet divided by the area.
    pub drag_virial: [f64; 3],
    /// Largest force-balance residual of the velocity solve (pair drag), 0 otherwise.
    pub residual: f64,
    /// Solver iterations spent on this step (pair drag).
    pub iterations: u32,
    /// Whether this step factorised the velocity system (pair drag).
    pub factorized: bool,
    /// Contacts the factor followed by rank-one updates (pair drag).
    pub updates: u32,
    /// Velocity solves behind this evaluation (pair drag: one).
    pub solves: u32,
}

#[derive(Debug, thiserror::Error)]
pub enum Instability {
    #[error("a position or velocity became NaN or infinite at step {step}")]
    NotFinite { step: u64 },
    #[error(
        "particle {particle} moved {moved:.3} in one step at step {step}, more than half the Verlet skin ({skin}): the time step is too large for this shear rate"
    )]
    Jump {
        step: u64,
        particle: usize,
        moved: f64,
        skin: f64,
    },
    #[error(
        "runaway overlap {overlap:.3} at step {step} (limit {limit}): the time step is too large or the packing exploded"
    )]
    Overlap { step: u64, overlap: f64, limit: f64 },
    #[error(
        "the pair-drag velocity solve did not converge at step {step}: residual {residual:e} after {iterations} iterations"
    )]
    Solver {
        step: u64,
        residual: f64,
        iterations: u32,
    },
}
