//! What the report uses of one finished run, its [`RunSummary`], and how it
//! is kept beside the run as `digest.json`: versioned, with NaN (measured,
//! not a number) kept apart from absent.

use durian_analyzers::power_law::PowerLaw;
use durian_schema::choices::Drag;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// A run's curves that the report plots, each `(x, y)` with both finite.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct Curves {
    /// The final P(Gamma) (dissipation), at the bins' geometric centres.
    pub p_gamma: Vec<(f64, f64)>,
    /// C_vy(x) normalised (velocity_field).
    pub c_vy: Vec<(f64, f64)>,
    /// S_vy along kx (velocity_field).
    pub s_vy_kx: Vec<(f64, f64)>,
    /// <dy^2> / (2 dgamma) against dgamma (diffusion).
    pub msd: Vec<(f64, f64)>,
    /// P(|dv_y|) and P(|dv_y| / gdot^(2/3)) (velocity).
    pub p_dvy: Vec<(f64, f64)>,
    pub p_dvy_scaled: Vec<(f64, f64)>,
    /// C'_vy(dgamma) (vacf).
    pub c_prime_vy: Vec<(f64, f64)>,
    /// S_vy along kx averaged first, normalised once (velocity_field).
    pub s_vy_kx_pooled: Vec<(f64, f64)>,
    /// C'_vy(dgamma) at fixed points, the thesis's eq. 4.1 (velocity_field).
    pub c_prime_vy_eulerian: Vec<(f64, f64)>,
    /// The displacement windows the thesis-protocol fits use
    /// ([`CURVE_WINDOWS`]), each with its curves (displacement_field).
    pub windows: Vec<WindowCurves>,
}

/// One displacement window's curves: C_uy(x) normalised at x = 2, and
/// along kx S_uy, S_eps by central differences and by spectral
/// derivatives, each normalised per frame and pooled (averaged first).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct WindowCurves {
    pub window: f64,
    pub c_uy: Vec<(f64, f64)>,
    pub s_uy_kx: Vec<(f64, f64)>,
    pub s_uy_kx_pooled: Vec<(f64, f64)>,
    pub s_eps_kx: Vec<(f64, f64)>,
    pub s_eps_kx_pooled: Vec<(f64, f64)>,
    pub s_eps_spectral_kx: Vec<(f64, f64)>,
    pub s_eps_spectral_kx_pooled: Vec<(f64, f64)>,
}

/// The windows whose curves a digest keeps: the thesis's smallest S_eps
/// window (Fig 4.14a) and its 1% of C_uy and S_uy (Figs 4.7-4.8).
pub const CURVE_WINDOWS: [f64; 2] = [EPS_SMALL_WINDOW, XI_U_WINDOW];

/// The spectral exponents of one displacement window.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct WindowExponents {
    pub window: f64,
    /// S_uy along kx (transverse) and S_eps along kx (theta = 0).
    pub uy_kx: Option<PowerLaw>,
    pub eps_kx: Option<PowerLaw>,
}

/// A run's power-law fits of spectra (each over the analyzer's k range).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct Exponents {
    /// S_vy along kx (velocity_field).
    pub vy_kx: Option<PowerLaw>,
    /// Per displacement window (displacement_field).
    pub windows: Vec<WindowExponents>,
}

/// One finished run: its parameters (from the log's RunInfo) and the
/// numbers of its analyzers' summaries (NaN where an analyzer was absent).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunSummary {
    /// Where it was read from (not kept in the digest).
    #[serde(skip)]
    pub dir: PathBuf,
    pub drag: Drag,
    pub n: u64,
    pub l: f64,
    pub rate: f64,
    pub seed: u64,
    #[serde(with = "lenient::pair")]
    pub sigma: (f64, f64),
    #[serde(with = "lenient::pair")]
    pub d_e: (f64, f64),
    /// sigma_xy + sigma_drag_xy (rheology): the whole stress, which for
    /// pair drag differs from the elastic sigma; NaN in older digests.
    #[serde(default = "nan_pair", with = "lenient::pair")]
    pub sigma_total: (f64, f64),
    /// From the velocity correlation C_vy(x) (velocity_field); None without
    /// that analyzer, NaN where C(x) has no minimum inside L/2.
    #[serde(with = "lenient::option")]
    pub xi: Option<f64>,
    /// From the 1% displacement correlation C_uy(x) (displacement_field),
    /// the thesis's xi for pair drag (Fig 5.3); None and NaN as for xi.
    #[serde(with = "lenient::option")]
    pub xi_u: Option<f64>,
    /// Where C'_vy falls to 1/e (vacf); None without that analyzer, NaN
    /// where it does not within the analyzer's longest window.
    #[serde(default, with = "lenient::option")]
    pub dgamma_star: Option<f64>,
    /// Likewise from the Eulerian C'_vy (velocity_field).
    #[serde(default, with = "lenient::option")]
    pub dgamma_star_eulerian: Option<f64>,
    /// xi of C_uy in each displacement window, (window, xi), NaN where
    /// C_uy has no minimum inside the box.
    #[serde(default, with = "lenient::pairs")]
    pub xi_u_windows: Vec<(f64, f64)>,
    #[serde(default)]
    pub exponents: Exponents,
    #[serde(default)]
    pub curves: Curves,
    /// What the run cost (None in digests older than the record).
    #[serde(default)]
    pub cost: Option<crate::cost::Cost>,
}

/// Numbers that may be NaN (unmeasured) in JSON, which has no NaN: finite
/// ones as numbers, the others as strings ("NaN"), so that NaN and an
/// absent value (None, null) stay apart.
mod lenient {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Serialize, Deserialize)]
    #[serde(untagged)]
    enum Num {
        Finite(f64),
        Other(String),
    }

    fn to(v: f64) -> Num {
        if v.is_finite() {
            Num::Finite(v)
        } else {
            Num::Other(v.to_string())
        }
    }

    fn from<E: serde::de::Error>(n: Num) -> Result<f64, E> {
        match n {
            Num::Finite(v) => Ok(v),
            Num::Other(s) => s.parse().map_err(E::custom),
        }
    }

    pub mod pair {
        pub fn serialize<S: super::Serializer>(v: &(f64, f64), s: S) -> Result<S::Ok, S::Error> {
            super::Serialize::serialize(&(super::to(v.0), super::to(v.1)), s)
        }
        pub fn deserialize<'de, D: super::Deserializer<'de>>(d: D) -> Result<(f64, f64), D::Error> {
            let (a, b): (super::Num, super::Num) = super::Deserialize::deserialize(d)?;
            Ok((super::from(a)?, super::from(b)?))
        }
    }

    pub mod pairs {
        pub fn serialize<S: super::Serializer>(v: &[(f64, f64)], s: S) -> Result<S::Ok, S::Error> {
            let v: Vec<_> = v.iter().map(|p| (super::to(p.0), super::to(p.1))).collect();
            super::Serialize::serialize(&v, s)
        }
        pub fn deserialize<'de, D: super::Deserializer<'de>>(
            d: D,
        ) -> Result<Vec<(f64, f64)>, D::Error> {
            let v: Vec<(super::Num, super::Num)> = super::Deserialize::deserialize(d)?;
            v.into_iter()
                .map(|(a, b)| Ok((super::from(a)?, super::from(b)?)))
                .collect()
        }
    }

    pub mod option {
        pub fn serialize<S: super::Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
            super::Serialize::serialize(&v.map(super::to), s)
        }
        pub fn deserialize<'de, D: super::Deserializer<'de>>(
            d: D,
        ) -> Result<Option<f64>, D::Error> {
            let n: Option<super::Num> = super::Deserialize::deserialize(d)?;
            n.map(super::from).transpose()
        }
    }
}

fn nan_pair() -> (f64, f64) {
    (f64::NAN, f64::NAN)
}

/// The file a finished run's [`RunSummary`] is kept in, in its directory.
pub const DIGEST: &str = "digest.json";

/// Bumped when the digest gains what older ones lack: those are read again
/// from the run's files where they still exist.
/// Version 2 added the total stress, the Eulerian C'_vy, xi per window and
/// the spectra and correlations the thesis-protocol fits read.
pub const DIGEST_VERSION: u32 = 2;

#[derive(Serialize, Deserialize)]
pub(super) struct DigestFile {
    pub(super) version: u32,
    #[serde(flatten)]
    pub(super) run: RunSummary,
}

/// The displacement window whose xi the report uses (the thesis's 1%).
pub const XI_U_WINDOW: f64 = 0.01;

/// The displacement window of the thesis's smallest S_eps (Fig 4.14a).
pub const EPS_SMALL_WINDOW: f64 = 0.001;

#[cfg(test)]
mod tests {
    #[test]
    fn a_digest_keeps_nan_apart_from_absent_and_reads_back_what_was_written() {
        let run = super::RunSummary {
            dir: "x".into(),
            drag: super::Drag::Mean,
            n: 300,
            l: 20.0,
            rate: 1e-3,
            seed: 2,
            sigma: (1.5e-3, 1e-5),
            sigma_total: (1.6e-3, 1e-5),
            d_e: (f64::NAN, f64::NAN),
            dgamma_star_eulerian: None,
            xi_u_windows: vec![(0.01, f64::NAN), (0.02, 7.5)],
            xi: Some(f64::NAN),
            xi_u: None,
            dgamma_star: Some(0.0123),
            exponents: Default::default(),
            curves: super::Curves {
                p_gamma: vec![(1e-6, 3.0), (2e-6, 0.0)],
                ..Default::default()
            },
            cost: Some(crate::cost::Cost {
                integrator: "rkc".into(),
                threads: 1,
                strain: 1.5,
                steps: 1000,
                force_evaluations: 5400,
                velocity_solves: 0,
                wall_seconds: Some(61.5),
                sittings: 2,
                sitting_spans: vec![(1_700_000_000, 60.0), (1_700_090_000, 1.5)],
                disk_bytes: 12345,
            }),
        };
        let text = serde_json::to_string(&super::DigestFile {
            version: super::DIGEST_VERSION,
            run: run.clone(),
        })
        .unwrap();
        assert!(
            text.contains(r#""xi":"NaN""#) && text.contains(r#""xi_u":null"#),
            "{text}"
        );
        let back: super::DigestFile = serde_json::from_str(&text).unwrap();
        let r = back.run;
        assert_eq!(r.sigma, run.sigma);
        assert!(r.d_e.0.is_nan() && r.d_e.1.is_nan());
        assert!(r.xi.unwrap().is_nan() && r.xi_u.is_none());
        assert_eq!(r.dgamma_star, Some(0.0123));
        assert_eq!(r.curves.p_gamma, run.curves.p_gamma);
        assert_eq!(r.sigma_total, run.sigma_total);
        assert_eq!(r.cost, run.cost);
        assert!(r.xi_u_windows[0].1.is_nan() && r.xi_u_windows[1] == (0.02, 7.5));
        assert_eq!(
            r.dir,
            std::path::PathBuf::new(),
            "the directory is where it is read from"
        );
    }

    #[test]
    fn a_first_version_digest_still_reads_with_what_it_lacks_unmeasured() {
        let v1 = r#"{"version": 1, "drag": "pair", "n": 1240, "l": 40.0, "rate": 0.001,
            "seed": 1, "sigma": [0.002, 0.0001], "d_e": [0.5, 0.05], "xi": 6.0,
            "xi_u": "NaN", "dgamma_star": 0.02,
            "curves": {"c_prime_vy": [[0.0, 1.0], [0.01, 0.5]]}}"#;
        let f: super::DigestFile = serde_json::from_str(v1).unwrap();
        assert_eq!(f.version, 1);
        let r = f.run;
        assert!(r.sigma_total.0.is_nan(), "no total stress in version 1");
        assert!(r.xi_u.unwrap().is_nan());
        assert!(r.dgamma_star_eulerian.is_none() && r.xi_u_windows.is_empty());
        assert!(r.curves.windows.is_empty() && r.curves.c_prime_vy.len() == 2);
    }
}
