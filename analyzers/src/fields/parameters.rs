//! The parameters of the field analyzers (velocity_field,
//! displacement_field): the steady-state window, the stride, and the
//! oblique grid with the k range of its power-law fits.

use crate::framework::ParamError;
use crate::framework::params::{Documented, FROM, Key, STRIDE, TO};
use crate::oblique_grid::ObliqueGrid;
use serde::{Deserialize, Serialize};

/// The grid and fit settings of a field analyzer (from its parameters),
/// written into its summary as `grid`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct GridOptions {
    /// Grid spacing (`Ng = L / spacing`).
    pub spacing: f64,
    /// Periodic-image margin, a fraction of the cell per side.
    pub margin: f64,
    /// The k range of the power-law fits.
    pub fit_k: (f64, f64),
}

/// The parameters of a field analyzer over the steady-state window.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct FieldParameters {
    /// The steady-state window, in strain.
    pub from: f64,
    pub to: f64,
    /// Use every stride-th frame of the window.
    pub stride: u64,
    /// Grid spacing, small diameters.
    pub spacing: f64,
    /// Periodic-image margin, a fraction of the cell per side.
    pub margin: f64,
    /// The k range of the power-law fits, 1/small diameter.
    pub fit_kmin: f64,
    pub fit_kmax: f64,
    /// Maps (the bulk of a results log: a few MB per report at N = 19840)
    /// at every `map_every`-th report and at the end; 0: at the end only.
    pub map_every: u64,
}

/// The default of `map_every`.
pub const MAP_EVERY: u64 = 4;

impl Default for FieldParameters {
    fn default() -> Self {
        let (spacing, margin, fit_kmin, fit_kmax) = GRID_DEFAULTS;
        Self {
            from: crate::framework::params::STEADY_FROM,
            to: crate::framework::params::STEADY_TO,
            stride: 1,
            spacing,
            margin,
            fit_kmin,
            fit_kmax,
            map_every: MAP_EVERY,
        }
    }
}

/// The grid keys every field analyzer has.
pub mod keys {
    use crate::framework::params::Key;

    pub const SPACING: Key = Key::new(
        "spacing",
        "small diameter",
        "grid spacing: the grid has Ng = L / spacing nodes a side",
    );
    pub const MARGIN: Key = Key::new(
        "margin",
        "fraction of the cell",
        "periodic images added on each side before particles are put on the grid",
    );
    pub const FIT_KMIN: Key = Key::new(
        "fit_kmin",
        "1/small diameter",
        "the power-law fits of the spectra start at this k",
    );
    pub const FIT_KMAX: Key = Key::new(
        "fit_kmax",
        "1/small diameter",
        "the power-law fits of the spectra end at this k",
    );
    pub const MAP_EVERY: Key = Key::new(
        "map_every",
        "",
        "maps at every map_every-th report and at the end; 0: at the end only",
    );
}

impl Documented for FieldParameters {
    const KEYS: &'static [Key] = &[
        FROM,
        TO,
        STRIDE,
        keys::SPACING,
        keys::MARGIN,
        keys::FIT_KMIN,
        keys::FIT_KMAX,
        keys::MAP_EVERY,
    ];
}

impl FieldParameters {
    /// The checked window, stride and grid.
    pub fn check(&self) -> Result<GridOptions, ParamError> {
        crate::framework::params::check_window(self.from, self.to)?;
        crate::framework::params::check_stride(self.stride)?;
        GridOptions::new(self.spacing, self.margin, self.fit_kmin, self.fit_kmax)
    }
}

/// The defaults of the grid parameters: spacing (small diameters), margin
/// (a fraction of the cell), the k range of the fits (1/small diameter).
pub const GRID_DEFAULTS: (f64, f64, f64, f64) = (crate::oblique_grid::SPACING, 0.1, 0.5, 2.5);

impl GridOptions {
    /// Checked options; errors name the parameter.
    pub fn new(
        spacing: f64,
        margin: f64,
        fit_kmin: f64,
        fit_kmax: f64,
    ) -> Result<Self, ParamError> {
        if spacing.is_nan() || spacing <= 0.0 {
            return Err(ParamError::new(
                "spacing",
                format!("spacing = {spacing}: must be positive"),
            ));
        }
        if !(0.0..=0.5).contains(&margin) {
            return Err(ParamError::new(
                "margin",
                format!("margin = {margin}: must be between 0 and 0.5 of the cell"),
            ));
        }
        if fit_kmax.partial_cmp(&fit_kmin) != Some(std::cmp::Ordering::Greater) || fit_kmin <= 0.0 {
            return Err(ParamError::new(
                "fit_kmin",
                format!(
                    "fit_kmin = {fit_kmin}, fit_kmax = {fit_kmax}: need 0 < fit_kmin < fit_kmax"
                ),
            ));
        }
        Ok(Self {
            spacing,
            margin,
            fit_k: (fit_kmin, fit_kmax),
        })
    }

    pub fn grid(
        &self,
        x: &[f64],
        y: &[f64],
        l: f64,
        tilt: f64,
    ) -> Result<ObliqueGrid, crate::oblique_grid::GridError> {
        ObliqueGrid::new(
            x,
            y,
            l,
            tilt,
            crate::oblique_grid::nodes_for(l, self.spacing),
            self.margin,
        )
    }
}
