//! What a field analyzer's summary holds per field: the correlation along
//! x with xi at its first minimum, the spectra along the three cuts with
//! their power-law fits, the frames averaged.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A curve in a summary, `[[x, y], ...]`, y null where it is not finite.
pub type Pairs = Vec<(f64, Option<f64>)>;

/// Each field's entry of a field analyzer's summary, by field name.
pub type Fields = BTreeMap<String, FieldSummary>;

/// One field's summary: its correlation (for correlated fields), the
/// power-law fits and the spectrum along each cut.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FieldSummary {
    #[serde(flatten)]
    pub correlation: Option<Correlation>,
    pub exponent_kx: Option<crate::stats::PowerLaw>,
    pub exponent_diagonal: Option<crate::stats::PowerLaw>,
    pub exponent_ky: Option<crate::stats::PowerLaw>,
    pub spectrum_kx: Pairs,
    pub spectrum_diagonal: Pairs,
    pub spectrum_ky: Pairs,
    /// The kx cut of the spectrum averaged over frames first and then
    /// normalised by the frames' mean `<f.f>` (thesis eqs. C.10-C.11);
    /// empty in summaries written before it was kept.
    #[serde(default)]
    pub spectrum_kx_pooled: Pairs,
    pub frames: u64,
}

/// The correlation of a field along x: `xi` at its first minimum (None if
/// it has none) and the normalised cut.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Correlation {
    pub xi: Option<f64>,
    pub correlation_x: Pairs,
}

/// What the entries of a [`FieldSet::emit`] summary are (the `"fields"` of
/// a field analyzer's summary), `norm_at` being where `C(x)` is normalised.
pub fn field_units(norm_at: f64) -> crate::framework::Units {
    vec![
        ("fields", "per field (a map on the grid: velocities or displacements and the strain fields eps, psi, omega, tau_*): xi, correlation_x, exponent_<cut>, spectrum_<cut>, frames".into()),
        ("xi", "the correlation length: the first minimum of C(x), in small diameters (null if none)".into()),
        ("correlation_x", format!("[[x, C(x)/C({norm_at})], ...], x in small diameters (normalised by C(0) where C({norm_at}) is not positive)")),
        ("spectrum_kx", "[[k, S(k)], ...] along the cut kx (likewise diagonal, ky), k in 1/small diameter; null where no frame covered k".into()),
        ("spectrum_kx_pooled", "[[k, S(k)], ...] along kx with the power averaged over frames before it is normalised by the frames' mean <f.f> (the thesis's order), where spectrum_kx normalises each frame".into()),
        ("exponent_kx", "the power-law fit S(k) ~ k^exponent over fit_k along the cut kx (likewise diagonal, ky): exponent (dimensionless), error (its standard error), prefactor, points (k values fitted), x_min and x_max (the k range used, 1/small diameter); null with fewer than 3 points".into()),
        ("frames", "the frames (or time origins) averaged".into()),
    ]
}
