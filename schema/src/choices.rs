//! The named choices of a run, each spelt once: the `[sim]` table and
//! checkpoints (serde), `durian sim`'s flags (clap), `RunInfo`'s string
//! fields (`as_str`, and `parse` to read them back) all use these
//! spellings, so a log, a launch file and a command line say the same thing
//! the same way. They live here, below every crate that reads a run (the
//! simulator, the analyzers, the report, the interop), so that none
//! compares a choice with a string of its own. The contact law is the
//! third choice; it lives with its physics in the simulator
//! (`durian_sim::contacts::ContactLaw`), and nothing else reads it.

use clap::ValueEnum;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// The drag law (docs/src/model.md).
#[derive(
    Clone,
    Copy,
    Debug,
    Default,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    Serialize,
    Deserialize,
    clap::ValueEnum,
)]
#[serde(rename_all = "kebab-case")]
pub enum Drag {
    /// Against the affine flow
    #[default]
    Mean,
    /// Between touching disks
    Pair,
}

impl Drag {
    /// As in `RunInfo.drag`.
    pub fn as_str(self) -> &'static str {
        match self {
            Drag::Mean => "mean",
            Drag::Pair => "pair",
        }
    }
}

/// `RunInfo.drag` read back.
impl FromStr for Drag {
    type Err = UnknownChoice;
    fn from_str(s: &str) -> Result<Self, UnknownChoice> {
        named("drag law", s, Self::value_variants(), |d| d.as_str())
    }
}

impl fmt::Display for Drag {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The time integrator. Mean drag takes `euler`, `heun` (default) or `rkc`;
/// massless pair drag `rkc` (default) or `euler`, a velocity solve per
/// stage or step; pair drag with mass has a scheme of its own,
/// `semi-implicit`, which is written to `RunInfo` but can be asked for
/// neither in the `[sim]` table nor on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Integrator {
    /// Forward Euler, fixed step
    Euler,
    /// Heun's predictor-corrector (the thesis's), fixed step
    Heun,
    /// Runge-Kutta-Chebyshev, adaptive steps under the step tolerance
    Rkc,
    /// Pair drag with mass: drag implicit, elastic force explicit
    #[serde(skip_deserializing)]
    #[value(skip)]
    SemiImplicit,
}

impl Integrator {
    /// As in `RunInfo.integrator`.
    pub fn as_str(self) -> &'static str {
        match self {
            Integrator::Euler => "euler",
            Integrator::Heun => "heun",
            Integrator::Rkc => "rkc",
            Integrator::SemiImplicit => "semi-implicit",
        }
    }

    /// Takes steps of its own between the run's samples, under error control.
    pub fn is_adaptive(self) -> bool {
        self == Integrator::Rkc
    }

    /// Force evaluations per step of a fixed-step integrator (the adaptive
    /// one counts its own).
    pub fn evaluations_per_step(self) -> u64 {
        match self {
            Integrator::Heun => 2,
            Integrator::Euler | Integrator::Rkc | Integrator::SemiImplicit => 1,
        }
    }
}

/// `RunInfo.integrator` read back, pair drag's scheme with mass included
/// (which serde, for launch files, refuses).
impl FromStr for Integrator {
    type Err = UnknownChoice;
    fn from_str(s: &str) -> Result<Self, UnknownChoice> {
        const ALL: [Integrator; 4] = [
            Integrator::Euler,
            Integrator::Heun,
            Integrator::Rkc,
            Integrator::SemiImplicit,
        ];
        named("integrator", s, &ALL, |i| i.as_str())
    }
}

/// The one of `all` whose name is `s`.
fn named<T: Copy>(
    what: &'static str,
    s: &str,
    all: &[T],
    name: fn(T) -> &'static str,
) -> Result<T, UnknownChoice> {
    all.iter()
        .copied()
        .find(|&c| name(c) == s)
        .ok_or_else(|| UnknownChoice {
            what,
            given: s.into(),
            known: all.iter().map(|&c| name(c)).collect::<Vec<_>>().join(", "),
        })
}

/// A choice's name that names none of its values (a log from another
/// version, a typo on a command line).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{what} {given:?} is none of {known}")]
pub struct UnknownChoice {
    pub what: &'static str,
    pub given: String,
    pub known: String,
}

impl fmt::Display for Integrator {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// serde, clap and `as_str` must agree, or a log would name a choice
    /// differently from the launch file that made it.
    #[test]
    fn every_spelling_agrees() {
        for d in Drag::value_variants() {
            assert_eq!(serde_json::to_value(d).unwrap(), d.as_str());
            assert_eq!(d.to_possible_value().unwrap().get_name(), d.as_str());
            let back: Drag = serde_json::from_value(d.as_str().into()).unwrap();
            assert_eq!(back, *d);
        }
        for i in Integrator::value_variants() {
            assert_eq!(serde_json::to_value(i).unwrap(), i.as_str());
            assert_eq!(i.to_possible_value().unwrap().get_name(), i.as_str());
            let back: Integrator = serde_json::from_value(i.as_str().into()).unwrap();
            assert_eq!(back, *i);
        }
        assert_eq!(
            serde_json::to_value(Integrator::SemiImplicit).unwrap(),
            "semi-implicit"
        );
        // What a log says reads back, pair drag's scheme with mass too.
        for i in [
            Integrator::Euler,
            Integrator::Heun,
            Integrator::Rkc,
            Integrator::SemiImplicit,
        ] {
            assert_eq!(i.as_str().parse::<Integrator>(), Ok(i));
        }
        for d in Drag::value_variants() {
            assert_eq!(d.as_str().parse::<Drag>(), Ok(*d));
        }
        let e = "fast".parse::<Drag>().unwrap_err().to_string();
        assert_eq!(e, "drag law \"fast\" is none of mean, pair");
        assert!("Heun".parse::<Integrator>().is_err());
    }

    #[test]
    fn pair_drags_scheme_cannot_be_asked_for() {
        let e = serde_json::from_value::<Integrator>("semi-implicit".into())
            .unwrap_err()
            .to_string();
        assert!(e.contains("expected one of `euler`, `heun`, `rkc`"), "{e}");
        assert!(<Integrator as ValueEnum>::from_str("semi-implicit", false).is_err());
    }
}
