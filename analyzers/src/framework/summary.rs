//! `<name>.json`: an analyzer's summary, its own typed struct (each analyzer
//! file declares a `Summary`) inside the envelope the framework adds (which
//! analyzer, which run, whether the stream was read to its end, the units of
//! the keys). The file's keys are sorted (it is written through a
//! `serde_json::Value`), and a non-finite number is written as null and read
//! back as NaN ([`crate::nan_as_null`]).

use super::Analyzer;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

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

/// The keys the framework adds to every `<name>.json`, in the order of
/// [`Recorded`] (those of [`Envelope`], which an analyzer's summary must
/// not use for its own).
pub const ENVELOPE: [&str; 7] = [
    "analyzer", "run_id", "complete", "note", "missed", "no_data", "units",
];

/// What the framework says of the stream beside an analyzer's summary.
#[derive(Clone, Debug, Default)]
pub struct Envelope {
    pub run_id: String,
    pub complete: bool,
    pub note: Option<String>,
    pub missed: Option<super::Missed>,
    pub no_data: Option<String>,
}

/// `summary` of analyzer `name` inside `envelope`, with the units of its
/// keys: the JSON object `<name>.json` holds.
pub(super) fn record<T: Serialize>(
    name: &str,
    envelope: Envelope,
    summary: T,
    own_units: Units,
) -> serde_json::Value {
    let recorded = Recorded {
        analyzer: name.into(),
        run_id: envelope.run_id,
        complete: envelope.complete,
        note: envelope.note,
        missed: envelope.missed,
        no_data: envelope.no_data,
        units: BTreeMap::new(),
        summary,
    };
    let mut object = to_object(&recorded);
    // The shared units are those of the keys the file has, the envelope's
    // among them.
    if let serde_json::Value::Object(keys) = &mut object {
        let units = units_of(keys, own_units);
        keys.insert("units".into(), to_object(&units));
    }
    object
}

/// The path of analyzer `A`'s summary in run directory `dir`.
pub fn path<A: Analyzer>(dir: &Path) -> PathBuf {
    dir.join(format!("{}.json", A::NAME))
}

/// Analyzer `A`'s summary in run directory `dir`; None if it did not run
/// there, an error naming the file if the file is not `A`'s summary.
pub fn read<A: Analyzer>(dir: &Path) -> Result<Option<Recorded<A::Summary>>, String> {
    let path = path::<A>(dir);
    let text = match std::fs::read_to_string(&path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(format!("{}: {e}", path.display())),
    };
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| format!("{}: {e}", path.display()))
}

/// A summary struct as a JSON object.
pub fn to_object<T: Serialize>(summary: &T) -> serde_json::Value {
    serde_json::to_value(summary).expect("a summary serialises")
}

/// Units of keys several summaries share, written where a summary has the
/// key (an analyzer's own entry for it wins). Lengths are in small
/// diameters, times in tau_D = b/k, energies in k (docs/src/model.md).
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

/// The units of `keys` (a summary's object): the shared entries for its
/// keys, then the analyzer's own.
fn units_of(
    keys: &serde_json::Map<String, serde_json::Value>,
    own: Units,
) -> BTreeMap<String, String> {
    let mut units = BTreeMap::new();
    for (key, text) in SHARED_UNITS {
        if keys.contains_key(*key) {
            units.insert((*key).into(), (*text).into());
        }
    }
    for (key, text) in own {
        units.insert(key.into(), text);
    }
    units
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_envelope_keys_are_those_recorded_writes() {
        #[derive(Serialize)]
        struct Nothing {}
        let envelope = Envelope {
            run_id: "r".into(),
            complete: false,
            note: Some("n".into()),
            missed: Some(Default::default()),
            no_data: Some("d".into()),
        };
        let v = record("a", envelope, Nothing {}, Vec::new());
        let mut keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
        let mut want = ENVELOPE.to_vec();
        keys.sort_unstable();
        want.sort_unstable();
        assert_eq!(keys, want);
    }
}
