//! The named choices of a run, each spelt once: the `[sim]` table and
//! checkpoints (serde), `durian sim`'s flags (clap) and `RunInfo`'s string
//! fields (`as_str`) all use these spellings, so a log, a launch file and a
//! command line say the same thing the same way. The contact law is the
//! third choice; it lives with its physics, [`crate::contacts::ContactLaw`].

use serde::{Deserialize, Serialize};
use std::fmt;

/// The drag law (PHYSICS.md).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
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
}

impl fmt::Display for Integrator {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contacts::ContactLaw;
    use clap::ValueEnum;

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
        for c in ContactLaw::value_variants() {
            assert_eq!(serde_json::to_value(c).unwrap(), c.as_str());
            assert_eq!(c.to_possible_value().unwrap().get_name(), c.as_str());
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
    }

    #[test]
    fn pair_drags_scheme_cannot_be_asked_for() {
        let e = serde_json::from_value::<Integrator>("semi-implicit".into())
            .unwrap_err()
            .to_string();
        assert!(e.contains("expected one of `euler`, `heun`, `rkc`"), "{e}");
        assert!(Integrator::from_str("semi-implicit", false).is_err());
    }
}
