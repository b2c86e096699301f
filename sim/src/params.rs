//! The parameters of a run: the `[sim]` table of a launch file or the flags
//! of `durian sim`, checked and resolved into what the run loop needs.

use crate::contacts::ContactLaw;
use crate::rkc::ErrorNorm;
use durian_schema::choices::Integrator;
use durian_schema::mcap_log::Compression;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

// The drag law was defined here before the run's other choices joined it.
use durian_schema::choices::Drag;

/// Everything a user can set. Units as in docs/src/model.md (lengths in small
/// diameters, times in tau_D = b/k).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimParams {
    /// Number of particles (give `n` or `l`).
    pub n: Option<u64>,
    /// Side of the square cell (give `n` or `l`).
    pub l: Option<f64>,
    pub phi: f64,
    pub drag: Drag,
    pub contact: ContactLaw,
    pub k: f64,
    pub b: f64,
    /// Particle mass (pair drag); 0 is the massless limit.
    pub mass: f64,
    /// Time step; default 0.1 (mean drag) or 0.05 (pair drag), scaled down
    /// above gdot = 1e-3 as the thesis does. With the adaptive integrator
    /// ("rkc") the interval between samples of the state (observables,
    /// frames), default 1e-4 / gdot, at least 0.1 (mean drag) or 1 (pair
    /// drag, at most a frame's strain): it takes steps of its own.
    pub dt: Option<f64>,
    /// Mean drag: "heun" (default, the thesis's predictor-corrector),
    /// "euler", or "rkc" (Runge-Kutta-Chebyshev, adaptive steps). Massless
    /// pair drag: "rkc" (default, a velocity solve per stage) or "euler"
    /// (fixed step, a solve each); with mass its own semi-implicit scheme.
    pub integrator: Option<Integrator>,
    /// Adaptive integrator: the largest local error of one step in any
    /// particle's non-affine displacement (length units), as `step_norm`
    /// measures it.
    pub step_tolerance: f64,
    /// Adaptive integrator: the norm of the particles' errors held to
    /// `step_tolerance`, "max" (default) or "rms".
    pub step_norm: ErrorNorm,
    pub shear_rate: f64,
    /// Target total strain.
    pub strain: f64,
    /// Number of steps instead of a target strain (required without shear).
    pub steps: Option<u64>,
    pub seed: u64,
    /// Worker threads; default: one per 2500 particles, at most the machine's
    /// cores. Results do not depend on it.
    pub threads: Option<usize>,
    /// Strain between frames.
    pub frame_strain: f64,
    /// Steps between frames (overrides frame_strain; required without shear).
    pub frame_interval: Option<u64>,
    /// Steps between observables.
    pub observable_interval: u64,
    /// Verlet skin.
    pub skin: f64,
    /// Strain between checkpoints (0: none).
    pub checkpoint_strain: f64,
    /// Pair drag, massless: the weak mean drag that regularises rattlers.
    pub regularization: f64,
    /// Pair drag: largest force-balance residual of the velocity solve,
    /// relative to the largest force on any particle.
    pub tolerance: f64,
    /// FIRE stops when the largest force is below this.
    pub relax_tolerance: f64,
    pub radius_small: f64,
    pub radius_large: f64,
    pub fraction_large: f64,
    /// Start from this packing instead of a random one: a durian log (its
    /// last frame) or a checkpoint file.
    pub packing: Option<PathBuf>,
    /// Log compression.
    pub compression: Compression,
    /// Run id (default: derived from the parameters and the start time).
    pub run_id: Option<String>,
}

impl Default for SimParams {
    fn default() -> Self {
        Self {
            n: None,
            l: None,
            phi: 0.9,
            drag: Drag::Mean,
            contact: ContactLaw::Harmonic,
            k: 1.0,
            b: 1.0,
            mass: 0.0,
            dt: None,
            integrator: None,
            step_tolerance: DEFAULT_STEP_TOLERANCE,
            step_norm: ErrorNorm::Max,
            shear_rate: 1e-3,
            strain: 1.5,
            steps: None,
            seed: 1,
            threads: None,
            frame_strain: 1e-3,
            frame_interval: None,
            observable_interval: 1,
            skin: 0.3,
            checkpoint_strain: 0.1,
            regularization: 1e-4,
            tolerance: 1e-8,
            relax_tolerance: 1e-11,
            radius_small: 0.5,
            radius_large: 0.7,
            fraction_large: 0.5,
            packing: None,
            compression: Compression::Zstd,
            run_id: None,
        }
    }
}

/// The adaptive integrator's default local error per step (length units).
pub const DEFAULT_STEP_TOLERANCE: f64 = 1e-3;

/// A parameter that cannot be used, with the key it came from.
#[derive(Debug, thiserror::Error)]
#[error("sim.{key} = {value}: {why}")]
pub struct ParamError {
    pub key: &'static str,
    pub value: String,
    pub why: String,
}

fn bad(key: &'static str, value: impl ToString, why: impl Into<String>) -> ParamError {
    ParamError {
        key,
        value: value.to_string(),
        why: why.into(),
    }
}

/// Parameters checked and completed: what a run is made from, so that
/// nothing downstream checks or defaults a parameter again.
#[derive(Clone, Debug)]
pub struct Resolved {
    pub params: SimParams,
    pub n: usize,
    pub l: f64,
    pub dt: f64,
    /// The integrator the run uses: mean drag's as asked for (default
    /// Heun), pair drag's own scheme.
    pub integrator: Integrator,
    pub compression: Compression,
    pub threads: usize,
    /// Steps from the start to the target.
    pub steps: u64,
    pub frame_interval: u64,
    pub checkpoint_interval: u64,
}

impl Resolved {
    /// The integrator takes steps of its own: `dt` is the interval between
    /// samples, not a step.
    pub fn adaptive(&self) -> bool {
        self.integrator.is_adaptive()
    }
}

impl SimParams {
    pub fn model(&self) -> crate::system::Model {
        crate::system::Model {
            law: self.contact,
            k: self.k,
            b: self.b,
            skin: self.skin,
        }
    }

    pub fn resolve(&self) -> Result<Resolved, ParamError> {
        let p = self;
        let positive = |key: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(bad(key, v, "must be a positive number"))
            }
        };
        if !(p.phi > 0.0 && p.phi < 1.0) {
            return Err(bad("phi", p.phi, "a packing fraction must lie in (0, 1)"));
        }
        positive("k", p.k)?;
        positive("b", p.b)?;
        positive("radius_small", p.radius_small)?;
        positive("radius_large", p.radius_large)?;
        positive("skin", p.skin)?;
        positive("tolerance", p.tolerance)?;
        positive("relax_tolerance", p.relax_tolerance)?;
        if !(0.0..=1.0).contains(&p.fraction_large) {
            return Err(bad(
                "fraction_large",
                p.fraction_large,
                "must lie in [0, 1]",
            ));
        }
        if !(p.mass >= 0.0 && p.mass.is_finite()) {
            return Err(bad("mass", p.mass, "must be zero (massless) or positive"));
        }
        if p.mass > 0.0 && p.drag == Drag::Mean {
            return Err(bad(
                "mass",
                p.mass,
                "mean drag is integrated massless (first order); mass applies to pair drag",
            ));
        }
        if !(p.shear_rate >= 0.0 && p.shear_rate.is_finite()) {
            return Err(bad(
                "shear_rate",
                p.shear_rate,
                "must be zero or positive (flow along +x)",
            ));
        }
        if p.regularization.is_nan() || p.regularization < 0.0 {
            return Err(bad(
                "regularization",
                p.regularization,
                "must be zero or positive",
            ));
        }
        if p.drag == Drag::Pair && p.mass == 0.0 && p.regularization == 0.0 {
            return Err(bad(
                "regularization",
                0,
                "massless pair drag needs a positive regularisation: rattlers have no defined velocity otherwise",
            ));
        }
        match (p.integrator, p.drag) {
            (Some(Integrator::Heun), Drag::Pair) => {
                return Err(bad(
                    "integrator",
                    Integrator::Heun,
                    "pair drag takes euler (fixed step) or rkc (adaptive; massless only)",
                ));
            }
            (Some(integrator), Drag::Pair) if p.mass > 0.0 => {
                return Err(bad(
                    "integrator",
                    integrator,
                    "pair drag with mass has its own scheme (semi-implicit Euler: drag implicit, elastic force explicit); leave the integrator unset",
                ));
            }
            // Not in a launch file nor on the command line (neither can
            // spell it), but a library user can set it.
            (Some(Integrator::SemiImplicit), _) => {
                return Err(bad(
                    "integrator",
                    Integrator::SemiImplicit,
                    "is pair drag's scheme with mass, chosen by setting the mass",
                ));
            }
            _ => {}
        }
        let integrator = match p.drag {
            Drag::Mean => p.integrator.unwrap_or(Integrator::Heun),
            Drag::Pair if p.mass > 0.0 => Integrator::SemiImplicit,
            // Faster than the fixed step at equal fidelity in all but one
            // cell of bench/pair_drag (docs/src/model.md, "Adaptive steps").
            Drag::Pair => p.integrator.unwrap_or(Integrator::Rkc),
        };
        let adaptive = integrator.is_adaptive();
        if adaptive {
            positive("step_tolerance", p.step_tolerance)?;
            if p.step_tolerance > 0.1 * p.skin {
                return Err(bad(
                    "step_tolerance",
                    p.step_tolerance,
                    format!(
                        "too loose: the error of one step may not exceed a tenth of the Verlet skin ({}), or pairs could pass through each other between two force evaluations",
                        0.1 * p.skin
                    ),
                ));
            }
            if p.shear_rate == 0.0 && p.dt.is_none() {
                return Err(bad(
                    "dt",
                    "none",
                    "without shear the adaptive integrator needs dt, the interval between samples",
                ));
            }
        }
        if p.observable_interval == 0 {
            return Err(bad("observable_interval", 0, "must be at least 1"));
        }
        let radii_area = |n: f64| {
            let large = (n * p.fraction_large).round();
            std::f64::consts::PI
                * (large * p.radius_large.powi(2) + (n - large) * p.radius_small.powi(2))
        };
        let (n, l) = match (p.n, p.l) {
            (Some(_), Some(_)) => {
                return Err(bad(
                    "n",
                    p.n.unwrap(),
                    "give either n or l (with phi), not both",
                ));
            }
            (Some(n), None) => {
                if n < 2 {
                    return Err(bad("n", n, "need at least 2 particles"));
                }
                (n as usize, (radii_area(n as f64) / p.phi).sqrt())
            }
            (None, l) => {
                let l = l.unwrap_or(0.0);
                let l = if p.l.is_none() {
                    // Default: the thesis's smallest system, N = 1240.
                    (radii_area(1240.0) / p.phi).sqrt()
                } else {
                    positive("l", l)?;
                    l
                };
                // The n whose packing fraction in an l x l cell is closest to phi.
                let per = radii_area(2.0) / 2.0;
                let n = ((p.phi * l * l / per).round() as usize).max(2);
                (n, l)
            }
        };
        let reach = 2.0 * p.radius_large.max(p.radius_small) + p.skin;
        if l < 2.0 * reach {
            // An l derived from n and phi is shown rounded; a given one as given.
            let (shown, from) = match p.l {
                Some(l) => (l.to_string(), ""),
                None => (
                    crate::terminal_numbers::num(l),
                    " (l follows from n and phi: more particles)",
                ),
            };
            return Err(bad(
                "l",
                shown,
                format!(
                    "the cell must be at least twice the interaction range plus skin ({:.2}) wide{from}",
                    2.0 * reach
                ),
            ));
        }
        let gdot = p.shear_rate;
        let dt = match p.dt {
            Some(dt) => {
                positive("dt", dt)?;
                dt
            }
            // Pair drag's stages are solves and its relaxation time about
            // 0.5 (mean drag's 0.1): samples closer than a time unit would
            // cut steps that its error allows, so they are no closer, short
            // of the frames' own interval.
            None if adaptive && p.drag == Drag::Pair => {
                (1e-4 / gdot).max(1.0).min(p.frame_strain / gdot)
            }
            None if adaptive => (1e-4 / gdot).max(0.1),
            None => {
                let base = if p.drag == Drag::Mean { 0.1 } else { 0.05 };
                if gdot > 1e-3 {
                    base * 1e-3 / gdot
                } else {
                    base
                }
            }
        };
        let strain_per_step = gdot * dt;
        let steps = match p.steps {
            Some(s) => s,
            None => {
                if gdot == 0.0 {
                    return Err(bad(
                        "steps",
                        "none",
                        "without shear the run needs a number of steps",
                    ));
                }
                if !(p.strain > 0.0 && p.strain.is_finite()) {
                    return Err(bad(
                        "strain",
                        p.strain,
                        "the target strain must be positive",
                    ));
                }
                (p.strain / strain_per_step).round() as u64
            }
        };
        let frame_interval = match p.frame_interval {
            Some(0) => return Err(bad("frame_interval", 0, "must be at least 1")),
            Some(f) => f,
            None => {
                if gdot == 0.0 {
                    return Err(bad(
                        "frame_interval",
                        "none",
                        "without shear, frames need a step interval",
                    ));
                }
                positive("frame_strain", p.frame_strain)?;
                ((p.frame_strain / strain_per_step).round() as u64).max(1)
            }
        };
        let checkpoint_interval = if p.checkpoint_strain > 0.0 && gdot > 0.0 {
            // Checkpoints fall on frames, so a resumed log continues a frame boundary.
            let per = (p.checkpoint_strain / strain_per_step / frame_interval as f64)
                .round()
                .max(1.0) as u64;
            per * frame_interval
        } else {
            0
        };
        let threads = match p.threads {
            Some(0) => return Err(bad("threads", 0, "must be at least 1")),
            Some(t) => t,
            None => default_threads(
                n,
                std::thread::available_parallelism().map_or(1, |c| c.get()),
            ),
        };
        let compression = p.compression;
        Ok(Resolved {
            params: p.clone(),
            n,
            l,
            dt,
            integrator,
            compression,
            threads,
            steps,
            frame_interval,
            checkpoint_interval,
        })
    }
}
/// The simulator's threads for `n` particles on `cores` cores when the
/// parameters set none: one per 2500 particles, at most the cores. Below a
/// few thousand particles a step is too short for a second thread to pay
/// (see `cargo bench --bench sim`).
pub fn default_threads(n: usize, cores: usize) -> usize {
    cores.max(1).min((n / 2500).max(1))
}
