//! Non-finite numbers in JSON: serde_json writes NaN and infinities as
//! null, and these read a null back as NaN, so that a summary with a
//! quantity that could not be measured reads back as it was written.

use serde::Deserialize;
use serde::de::Deserializer;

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
