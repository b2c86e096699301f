//! Contact laws between overlapping disks: `delta = r / (R_i + R_j) - 1 < 0`.

use serde::{Deserialize, Serialize};
use std::fmt;

/// The pair law, a choice of the run spelt like the others (`durian_schema::choices`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ContactLaw {
    /// U = k delta^2 (the thesis)
    #[default]
    Harmonic,
    /// U = k |delta|^(5/2)
    Hertz,
}

impl fmt::Display for ContactLaw {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl ContactLaw {
    /// As in `RunInfo.contact`.
    pub fn as_str(self) -> &'static str {
        match self {
            ContactLaw::Harmonic => "harmonic",
            ContactLaw::Hertz => "hertz",
        }
    }

    /// For a pair at distance `d < s = R_i + R_j`: the pair energy, the
    /// factor `g` such that the force on i is `g * (r_j - r_i)` (g < 0:
    /// repulsion), and the overlap `|delta|`. One division: `q = 1/(s d)`
    /// gives both `1/s = d q` and `1/d = s q`.
    #[inline(always)]
    pub fn pair(self, k: f64, d: f64, s: f64) -> (f64, f64, f64) {
        let q = 1.0 / (s * d);
        let overlap = 1.0 - d * d * q; // |delta| > 0
        match self {
            ContactLaw::Harmonic => (k * overlap * overlap, -2.0 * k * overlap * q, overlap),
            ContactLaw::Hertz => {
                let root = overlap.sqrt();
                let o32 = overlap * root;
                (k * overlap * o32, -2.5 * k * o32 * q, overlap)
            }
        }
    }

    /// `dg/dd` of [`ContactLaw::pair`]'s factor g at distance `d < s`: with
    /// it the Hessian of a contact on a displacement difference D = v_j - v_i
    /// is `-(g D + g' (r^.D) r)` on i (r = r_j - r_i, r^ = r / d).
    pub fn pair_slope(self, k: f64, d: f64, s: f64) -> f64 {
        let overlap = 1.0 - d / s;
        match self {
            ContactLaw::Harmonic => 2.0 * k / (s * d * d),
            ContactLaw::Hertz => {
                let root = overlap.sqrt();
                2.5 * k * (1.5 * root / (s * s * d) + overlap * root / (s * d * d))
            }
        }
    }

    /// Largest stiffness `d^2U/dr^2` of one contact at overlap `overlap`
    /// and contact distance `s`, for the time-step bound.
    pub fn stiffness(self, k: f64, overlap: f64, s: f64) -> f64 {
        match self {
            ContactLaw::Harmonic => 2.0 * k / (s * s),
            ContactLaw::Hertz => 3.75 * k * overlap.max(0.0).sqrt() / (s * s),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// serde, clap and `as_str` must agree, as for the run's other choices
    /// (`durian_schema::choices`).
    #[test]
    fn every_spelling_agrees() {
        use clap::ValueEnum;
        for c in ContactLaw::value_variants() {
            assert_eq!(serde_json::to_value(c).unwrap(), c.as_str());
            assert_eq!(c.to_possible_value().unwrap().get_name(), c.as_str());
        }
    }

    #[test]
    fn force_is_minus_the_derivative_of_the_energy() {
        for law in [ContactLaw::Harmonic, ContactLaw::Hertz] {
            let (k, s) = (1.3, 1.2);
            for d in [0.7, 1.0, 1.1, 1.19] {
                let h = 1e-6;
                let du = (law.pair(k, d + h, s).0 - law.pair(k, d - h, s).0) / (2.0 * h);
                // Force on i along (r_j - r_i)/d is g*d; it equals -dU/d(r_i) . unit = +dU/dd.
                let (_, g, _) = law.pair(k, d, s);
                assert!(
                    (g * d - du).abs() < 1e-8 * du.abs().max(1e-3),
                    "{law:?} {d}"
                );
            }
        }
    }

    #[test]
    fn the_slope_is_the_derivative_of_the_force_factor() {
        for law in [ContactLaw::Harmonic, ContactLaw::Hertz] {
            let (k, s) = (1.3, 1.2);
            for d in [0.7, 1.0, 1.1, 1.19] {
                let h = 1e-6;
                let dg = (law.pair(k, d + h, s).1 - law.pair(k, d - h, s).1) / (2.0 * h);
                let slope = law.pair_slope(k, d, s);
                assert!(
                    (slope - dg).abs() < 1e-7 * dg.abs(),
                    "{law:?} {d}: {slope} vs {dg}"
                );
            }
        }
    }

    #[test]
    fn harmonic_magnitude_matches_the_physics_page() {
        let (k, s, d) = (1.0, 1.2, 1.1);
        let (_, g, _) = ContactLaw::Harmonic.pair(k, d, s);
        let delta: f64 = d / s - 1.0;
        assert!(((g * d).abs() - 2.0 * k * delta.abs() / s).abs() < 1e-15);
    }
}
