//! What the adaptive integrator did: steps taken and refused, force
//! evaluations, and the accepted step lengths on half-decade bins. Kept in
//! checkpoints and written into the run's end record.

/// Bins of the histogram of accepted step lengths: decades from 1e-3 to
/// 1e4 time units, one bin per half decade, below and above included.
pub const DT_BINS: usize = 16;

/// The lower edge of histogram bin `k` (bin 0 also holds everything below).
pub fn dt_bin_edge(k: usize) -> f64 {
    10f64.powf(-3.0 + 0.5 * (k as f64 - 1.0))
}

fn dt_bin(dt: f64) -> usize {
    let k = ((dt.log10() + 3.0) / 0.5).floor() as i64 + 1;
    k.clamp(0, DT_BINS as i64 - 1) as usize
}

/// What the integrator did, counted from the start of the run.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StepStats {
    /// Steps accepted.
    pub taken: u64,
    /// Steps refused by the error control (or the move limit) and retried.
    pub rejected: u64,
    /// Force evaluations, spectral-radius estimates included.
    pub force_evaluations: u64,
    /// Pair drag: velocity solves (one per stage, and one per iteration of
    /// a spectral-radius estimate); 0 for mean drag.
    #[serde(default)]
    pub velocity_solves: u64,
    /// Pair drag: the solver's iterations, factorisations and rank-one
    /// updates of all those solves.
    #[serde(default)]
    pub solver_iterations: u64,
    #[serde(default)]
    pub factorizations: u64,
    #[serde(default)]
    pub factor_updates: u64,
    /// Accepted steps by length ([`dt_bin_edge`]).
    pub dt_histogram: [u64; DT_BINS],
    /// Shortest and longest accepted step.
    pub dt_min: f64,
    pub dt_max: f64,
    /// The last accepted step and its number of stages.
    pub dt_last: f64,
    pub stages_last: u32,
}

impl StepStats {
    /// Counts the velocity solve of an evaluation (none for mean drag).
    pub fn count_solve(&mut self, e: &crate::evaluation::Evaluation) {
        self.velocity_solves += u64::from(e.solves);
        self.solver_iterations += u64::from(e.iterations);
        self.factorizations += u64::from(e.factorized);
        self.factor_updates += u64::from(e.updates);
    }

    pub(super) fn accept(&mut self, dt: f64, stages: usize) {
        self.taken += 1;
        self.dt_histogram[dt_bin(dt)] += 1;
        self.dt_min = if self.taken == 1 {
            dt
        } else {
            self.dt_min.min(dt)
        };
        self.dt_max = self.dt_max.max(dt);
        self.dt_last = dt;
        self.stages_last = stages as u32;
    }
}
