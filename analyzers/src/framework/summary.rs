//! `<name>.json`: an analyzer's summary, its own typed struct (each analyzer
//! file declares a `Summary`) inside the envelope the framework adds (which
//! analyzer, which run, whether the stream was read to its end, the units of
//! the keys). The file's keys are sorted (it is written through a
//! `serde_json::Value`), and a non-finite number is written as null and read
//! back as NaN.

use serde::de::{DeserializeOwned, Deserializer};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// (key, unit or meaning) of a summary's entries.
pub type Units = Vec<(&'static str, String)>;

/// A summary as written to `<name>.json`: the analyzer's own fields
/// flattened beside the framework's.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Recorded<T> {
    pub analyzer: String,
    pub run_id: String,
    /// The analyzer read the run to its end record without an error.
    pub complete: bool,
    /// What the source said about the stream (e.g. a truncated log).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
    /// Items of a live stream that never came (then `complete` is false).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub missed: Option<super::Missed>,
    /// Why the strain window held too little to average.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub no_data: Option<String>,
    #[serde(default)]
    pub units: BTreeMap<String, String>,
    #[serde(flatten)]
    pub summary: T,
}

/// The summary in `path`, as analyzer type `T`'s.
pub fn read<T: DeserializeOwned>(path: &Path) -> Result<Recorded<T>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
}

/// A summary struct as the JSON object the framework completes.
pub fn to_object<T: Serialize>(summary: &T) -> serde_json::Value {
    serde_json::to_value(summary).expect("a summary serialises")
}

/// For `#[serde(deserialize_with)]` on an `f64` that may have been written
/// as null (NaN or infinite).
pub fn nan_if_null<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// For `Vec<f64>` whose entries may have been written as null.
pub fn nans_if_null<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
    Ok(Vec::<Option<f64>>::deserialize(d)?
        .into_iter()
        .map(|v| v.unwrap_or(f64::NAN))
        .collect())
}

/// Units of keys several summaries share, written where a summary has the
/// key (an analyzer's own entry for it wins). Lengths are in small
/// diameters, times in tau_D = b/k, energies in k (PHYSICS.md).
pub const SHARED_UNITS: &[(&str, &str)] = &[
    (
        "window",
        "strain interval [from, to] of the steady state the statistics are taken over",
    ),
    (
        "shear_rate",
        "the run's shear rate gdot, in 1/tau_D (tau_D = b/k)",
    ),
    ("stride", "every stride-th frame of the window is used"),
    ("frame_strain", "strain between frames"),
    (
        "grid",
        "the oblique grid: spacing (small diameters; L/spacing nodes per side), margin (periodic images, a fraction of the cell per side), fit_k (the wavenumber range of the power-law fits, 1/small diameter)",
    ),
    (
        "tau_angles",
        "the angles theta of the rotated shear fields tau_0, tau_pi8, tau_pi4, in radians",
    ),
    (
        "complete",
        "true if the analyzer read the run to its end record without an error and missed none of it",
    ),
    (
        "note",
        "what the source said about the stream (e.g. a truncated log)",
    ),
    (
        "no_data",
        "why the strain window held too few samples to average (the numbers beside it are then not measurements): the window and the strain the run covered",
    ),
    (
        "missed",
        "items of the live stream this analyzer never got (it fell behind past the simulator's wait limit): counts of observables and frames, and each gap with the strains it lies between; the results are then partial and complete is false",
    ),
];

/// The `"units"` object of `summary`: the shared entries for its keys, then
/// the analyzer's own.
pub(super) fn units_of(
    summary: &serde_json::Map<String, serde_json::Value>,
    own: Units,
) -> serde_json::Value {
    let mut units = serde_json::Map::new();
    for (key, text) in SHARED_UNITS {
        if summary.contains_key(*key) {
            units.insert((*key).into(), (*text).into());
        }
    }
    for (key, text) in own {
        units.insert(key.into(), text.into());
    }
    serde_json::Value::Object(units)
}
