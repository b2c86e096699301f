//! velocity_field: the instantaneous non-affine velocity field on the
//! oblique grid (thesis chapter 3.2): maps of `vx`, `vy` (Fig 3.5), the
//! correlation `C_vy` with its x-cut and `xi` at the first minimum of
//! `C_vy(x)/C_vy(1)` (Fig 3.6), spectra along kx and ky (Fig 3.7; the
//! transverse ones are `S_vy(kx)` and `S_vx(ky)`), the strain-rate fields
//! `eps'`, `psi'`, `omega'` (Figs 3.9-3.11) and the rotated shear
//! `tau'(theta)` (Figs 3.12-3.13), averaged over the frames of the steady
//! window; and the thesis's C'_vy (eq. 4.1), `<v_y(r, t + dt) v_y(r, t)>`
//! over points `r` fixed in space (every other grid node), with the strain
//! `dgamma*` where it falls to 1/e (vacf has the particles' form).

use crate::fields::accumulators::{FieldSet, TAU_ANGLES, strain_family};
use crate::fields::parameters::{FieldParameters, GridOptions};
use crate::fields::summary::{Fields, field_units};
use crate::framework::{Analyzer, Coverage, Emitter, ParamError, Units};
use crate::rectangular::lab_nodes;
use crate::stats::PowerLaw;
use crate::vacf::{Autocorrelation, crossing, strain_lag_curve};
use durian_schema::v1::{Frame, RunInfo};
use serde::{Deserialize, Serialize};

/// The parameters: the steady-state window, the stride and the grid.
pub type Parameters = FieldParameters;

/// velocity_field.json.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Summary {
    pub window: [f64; 2],
    pub frames: u64,
    pub stride: u64,
    pub shear_rate: f64,
    pub grid: GridOptions,
    /// xi of vy (None without a minimum of C_vy inside the box).
    pub xi: Option<f64>,
    pub transverse_exponent_vy_kx: Option<PowerLaw>,
    pub transverse_exponent_vx_ky: Option<PowerLaw>,
    pub tau_angles: Vec<f64>,
    /// None if no frame of the window was analysed.
    pub fields: Option<Fields>,
    pub grid_failures: Vec<String>,
    /// [[dgamma, C'_vy / C'_vy(0)], ...] at fixed points (Eulerian); empty
    /// in summaries written before it was measured.
    #[serde(default)]
    pub c_prime_vy_eulerian: Vec<(f64, f64)>,
    /// Where that falls to 1/e (None if it does not within the windows).
    #[serde(default)]
    pub dgamma_star_eulerian: Option<f64>,
}

/// The longest strain window of the Eulerian C'_vy (vacf's default).
const EULERIAN_MAX_WINDOW: f64 = 0.5;

/// The Eulerian C'_vy reads every this-many grid nodes per axis: the
/// points stay closer than a particle, at a quarter of the snapshots' memory.
const EULERIAN_EVERY: usize = 2;

pub struct VelocityField {
    from: f64,
    to: f64,
    stride: u64,
    map_every: u64,
    grid: GridOptions,
    seen: u64,
    failures: Vec<String>,
    fields: Option<FieldSet>,
    shear_rate: f64,
    /// The strain between two analysed frames.
    lag_strain: f64,
    eulerian: Option<Autocorrelation>,
}

/// The vy field's correlation map and its spectrum along kx, as
/// [`crate::fields::accumulators`] names them (the viewer's default layout
/// shows them).
pub const VY_CORRELATION: &str = "vy/correlation";
pub const VY_SPECTRUM_KX: &str = "vy/spectrum_kx";

/// The results a viewer shows unless asked for more (each field has maps,
/// correlations, spectra and fits: hundreds of entities in all).
pub const HEADLINES: [&str; 3] = ["vy/", "eps/", "tau_0/spectrum"];

const NAMES: [&str; 8] = [
    "vx", "vy", "eps", "psi", "omega", "tau_0", "tau_pi8", "tau_pi4",
];
const CORRELATED: [&str; 5] = ["vx", "vy", "eps", "psi", "omega"];

impl VelocityField {
    /// The Eulerian C'_vy so far: (dgamma, C / C(0)).
    fn eulerian_curve(&self) -> Vec<(f64, f64)> {
        match &self.eulerian {
            Some(c) if self.fields.is_some() => c.curve(self.lag_strain),
            _ => Vec::new(),
        }
    }
}

impl Analyzer for VelocityField {
    const NAME: &'static str = "velocity_field";
    type Parameters = Parameters;
    type Summary = Summary;

    fn new(c: Parameters) -> Result<Self, ParamError> {
        let grid = c.check()?;
        Ok(VelocityField {
            from: c.from,
            to: c.to,
            stride: c.stride,
            map_every: c.map_every,
            grid,
            seen: 0,
            failures: Vec::new(),
            fields: None,
            shear_rate: 0.0,
            lag_strain: 0.0,
            eulerian: None,
        })
    }

    fn start(&mut self, run: &RunInfo) {
        self.shear_rate = run.shear_rate;
        self.lag_strain = run.frame_strain * self.stride as f64;
        let max_lag = if self.lag_strain > 0.0 {
            (EULERIAN_MAX_WINDOW / self.lag_strain).ceil() as u64
        } else {
            1
        };
        self.eulerian = Some(Autocorrelation::new(max_lag));
    }

    fn frame(&mut self, f: &Frame, _out: &mut Emitter) {
        if f.strain < self.from || f.strain > self.to || f.vx.is_empty() {
            return;
        }
        self.seen += 1;
        if !(self.seen - 1).is_multiple_of(self.stride) {
            return;
        }
        let grid = match self.grid.grid(&f.x, &f.y, f.lx, f.tilt) {
            Ok(g) => g,
            Err(e) => {
                self.failures.push(format!("step {}: {e}", f.step));
                // A frame of no points keeps the Eulerian lags in step.
                if let (Some(e), Some(set)) = (&mut self.eulerian, &self.fields) {
                    e.push(&vec![f64::NAN; set.ng().div_ceil(EULERIAN_EVERY).pow(2)]);
                }
                return;
            }
        };
        let fields = self.fields.get_or_insert_with(|| {
            FieldSet::new(grid.ng, f.lx, &NAMES, &CORRELATED, 1.0, self.grid.fit_k)
        });
        let vx = grid.interpolate(&f.vx);
        let vy = grid.interpolate(&f.vy);
        if let Some(e) = &mut self.eulerian {
            e.push(&lab_nodes(&vy, grid.ng, f.lx, f.tilt, EULERIAN_EVERY));
        }
        let mut items = strain_family(&vx, &vy, &grid, fields.fft());
        items.extend([("vx", vx, None), ("vy", vy, None)]);
        fields.add(items, &grid);
    }

    fn report(&mut self, out: &mut Emitter) {
        if let Some(fields) = &self.fields {
            // Maps at every fourth report and at the end; curves always.
            fields.emit("", out, out.every(self.map_every));
        }
        let c = self.eulerian_curve();
        if c.len() >= 2 {
            out.curve(
                "c_prime_vy_eulerian",
                strain_lag_curve(&c, "C'_vy at fixed points"),
            );
        }
    }

    fn summary(&self) -> Summary {
        let mut out = Emitter::new(Self::NAME);
        let fields = self.fields.as_ref().map(|f| f.emit("", &mut out, false));
        let field = |name: &str| fields.as_ref().and_then(|f| f.get(name));
        let eulerian = self.eulerian_curve();
        Summary {
            window: [self.from, self.to],
            frames: self.fields.as_ref().map_or(0, |f| f.frames()),
            stride: self.stride,
            shear_rate: self.shear_rate,
            grid: self.grid.clone(),
            xi: field("vy").and_then(|f| f.correlation.as_ref()?.xi),
            transverse_exponent_vy_kx: field("vy").and_then(|f| f.exponent_kx),
            transverse_exponent_vx_ky: field("vx").and_then(|f| f.exponent_ky),
            tau_angles: TAU_ANGLES.iter().map(|t| t.1).collect(),
            grid_failures: self.failures.clone(),
            fields,
            dgamma_star_eulerian: crossing(&eulerian),
            c_prime_vy_eulerian: eulerian,
        }
    }

    fn coverage(&self) -> Option<Coverage> {
        Some(Coverage {
            from: self.from,
            to: self.to,
            samples: self.seen as usize,
            sample: "frames",
        })
    }

    fn units(&self) -> Units {
        let mut u = field_units(1.0);
        u.extend([
            ("frames", "at the top level: the frames of the window averaged (after the stride); inside fields: the same per field".into()),
            ("xi", "xi of vy: the first minimum of C_vy(x), in small diameters (null if none); inside fields: each field's".into()),
            ("transverse_exponent_vy_kx", "the fit S_vy(kx) ~ kx^exponent: as exponent_kx".into()),
            ("transverse_exponent_vx_ky", "the fit S_vx(ky) ~ ky^exponent: as exponent_kx, along ky".into()),
            ("grid_failures", "frames whose grid could not be built, and why".into()),
            ("c_prime_vy_eulerian", "[[dgamma, C'_vy(dgamma)/C'_vy(0)], ...]: C'_vy = <v_y(r, t + dt) v_y(r, t)> over points r fixed in space (every other grid node) and time origins t, dgamma = gdot dt in whole strides of frames; dimensionless".into()),
            ("dgamma_star_eulerian", "the strain window at which c_prime_vy_eulerian falls to 1/e (null if it does not within 0.5)".into()),
        ]);
        u
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use durian_schema::rng::Rng;

    /// Frames of the sheared cell (L = 24, tilt `tilt`) whose particles, at
    /// fresh random places, move with v_y = cos(2 pi x / lambda).
    fn xi_of(lambda: f64, tilt: f64) -> Option<f64> {
        let (l, n) = (24.0, 3000);
        let mut a = VelocityField::new(Parameters::default()).unwrap();
        Analyzer::start(
            &mut a,
            &RunInfo {
                shear_rate: 1e-3,
                frame_strain: 1e-2,
                lx: l,
                ly: l,
                ..Default::default()
            },
        );
        let mut rng = Rng::new(21);
        let mut out = Emitter::new(VelocityField::NAME);
        for t in 0..8 {
            let (x, y): (Vec<f64>, Vec<f64>) = (0..n)
                .map(|_| {
                    let y = (rng.uniform() - 0.5) * l;
                    ((rng.uniform() - 0.5) * l + tilt * y / l, y)
                })
                .unzip();
            let f = Frame {
                step: t,
                strain: 0.6 + 0.01 * t as f64,
                lx: l,
                tilt,
                vy: x
                    .iter()
                    .map(|&x| (std::f64::consts::TAU * x / lambda).cos())
                    .collect(),
                vx: vec![0.0; n],
                x,
                y,
                ..Default::default()
            };
            a.frame(&f, &mut out);
        }
        assert!(a.failures.is_empty(), "{:?}", a.failures);
        a.summary().xi
    }

    #[test]
    fn a_wave_along_x_in_the_sheared_cell_has_xi_at_half_its_wavelength() {
        // The wave is periodic under Lees-Edwards when L and the tilt are
        // whole wavelengths: L = 6 lambda, tilt = 2 lambda. C_vy(x) =
        // cos(2 pi x / lambda) / 2, first minimum at lambda / 2.
        for (lambda, tilt) in [(4.0, 8.0), (6.0, -6.0), (4.0, 0.0)] {
            let xi = xi_of(lambda, tilt).expect("a minimum inside L/2");
            assert!(
                (xi - lambda / 2.0).abs() < 0.1,
                "lambda {lambda}, tilt {tilt}: xi = {xi}, want {}",
                lambda / 2.0
            );
        }
    }
}
