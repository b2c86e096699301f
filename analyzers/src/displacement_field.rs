//! displacement_field: the non-affine displacement field over strain
//! windows (thesis chapter 4.2, appendix A). For each window `dgamma`
//! (default 0.1%, 0.2%, 0.5%, 1%, 2%) and every time origin in the steady
//! window, the displacement of each particle over the window is
//! interpolated onto the oblique grid of the origin frame (at the
//! particles' start positions): maps of `ux`, `uy` (Fig 4.6), `C_uy` and
//! `xi` at the first minimum of `C_uy(x)/C_uy(2)` (Fig 4.7), spectra of
//! `ux`, `uy` with the transverse exponents `S_uy(kx)`, `S_ux(ky)`
//! (Fig 4.8), the strain fields `eps, psi, omega` (Figs 4.11-4.14) and the
//! rotated shear `tau(theta)` with its exponent along kx (Fig 4.16), and
//! `eps_spectral`, eps by spectral derivatives, whose spectrum carries no
//! finite-difference filter (the central-difference `eps` is kept beside it).
//!
//! Displacements come from the frames' cumulative non-affine `ux, uy`
//! (exact integrals of the non-affine velocity). A log without them gets
//! them rebuilt here frame by frame from positions: minimum image under
//! Lees-Edwards, affine part by the mid-point rule (appendix A), summed over
//! the short frame intervals so no window's displacement wraps.

use crate::fields::accumulators::{FieldSet, TAU_ANGLES, strain_family};
use crate::fields::parameters::{FieldParameters, GridOptions, keys};
use crate::fields::summary::{Fields, field_units};
use crate::framework::params::{Documented, FROM, Key, TO};
use crate::framework::{Analyzer, Coverage, Emitter, ParamError, Units};
use crate::gradients::spectral_eps;
use crate::oblique_grid::ObliqueGrid;
use crate::stats::PowerLaw;
use durian_schema::v1::{Frame, RunInfo};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::rc::Rc;

/// The thesis's windows (strain).
pub const WINDOWS: [f64; 5] = [0.001, 0.002, 0.005, 0.01, 0.02];

struct Window {
    /// As asked for, and as measured (a whole number of frame intervals).
    asked: f64,
    lag: usize,
    /// Frames between successive time origins.
    spacing: u64,
    origins: u64,
    fields: Option<FieldSet>,
}

/// A frame kept as a possible time origin.
struct Stored {
    index: u64,
    strain: f64,
    x: Vec<f64>,
    y: Vec<f64>,
    l: f64,
    tilt: f64,
    ux: Vec<f64>,
    uy: Vec<f64>,
    grid: Option<Rc<ObliqueGrid>>,
}

pub struct DisplacementField {
    from: f64,
    to: f64,
    stride: u64,
    overlap: f64,
    map_every: u64,
    grid: GridOptions,
    windows: Vec<Window>,
    ring: VecDeque<Stored>,
    frame_strain: f64,
    frames: u64,
    /// Set when the frames carry no cumulative displacements.
    rebuilt: bool,
    notes: Vec<String>,
}

/// displacement_field's parameters: those of every field analyzer and
/// the strain windows.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Parameters {
    pub from: f64,
    pub to: f64,
    pub stride: u64,
    pub spacing: f64,
    pub margin: f64,
    pub fit_kmin: f64,
    pub fit_kmax: f64,
    pub map_every: u64,
    /// The strain windows dgamma.
    pub windows: Vec<f64>,
    /// The largest fraction of a window that the next time origin's
    /// window shares with it.
    pub overlap: f64,
}

/// The default of `overlap`: successive windows share at most half their
/// strain. On the default launch's log, the 2% window's exponents and xi
/// moved by at most 0.01 and 0.3% from those of a new origin every frame
/// (the fits' errors are about 0.1) on a tenth of its origins; over the
/// five default windows, about half the origins are left.
pub const OVERLAP: f64 = 0.5;

impl Default for Parameters {
    fn default() -> Self {
        let f = FieldParameters::default();
        Self {
            from: f.from,
            to: f.to,
            stride: f.stride,
            spacing: f.spacing,
            margin: f.margin,
            fit_kmin: f.fit_kmin,
            fit_kmax: f.fit_kmax,
            map_every: f.map_every,
            windows: WINDOWS.to_vec(),
            overlap: OVERLAP,
        }
    }
}

impl Documented for Parameters {
    const KEYS: &'static [Key] = &[
        FROM,
        TO,
        Key::new(
            "stride",
            "",
            "time origins lie on every stride-th frame of the steady state (further apart if overlap says so)",
        ),
        keys::SPACING,
        keys::MARGIN,
        keys::FIT_KMIN,
        keys::FIT_KMAX,
        keys::MAP_EVERY,
        Key::new(
            "windows",
            "strain",
            "the strain windows dgamma over which displacements are taken",
        ),
        Key::new(
            "overlap",
            "fraction of a window",
            "successive time origins of a window are ceil((1 - overlap) lag) frames apart (and a multiple of stride): 1 takes every frame, 0 windows that do not overlap",
        ),
    ];
}

/// displacement_field.json.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Summary {
    /// The steady-state window the time origins are taken from.
    pub steady: [f64; 2],
    pub stride: u64,
    pub frame_strain: f64,
    /// How the displacements were obtained.
    pub displacements: String,
    pub grid: GridOptions,
    pub tau_angles: Vec<f64>,
    pub windows: Vec<WindowSummary>,
    pub notes: Vec<String>,
}

/// One strain window's entry of [`Summary`].
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct WindowSummary {
    /// As asked for and as measured (whole frame intervals).
    pub window: f64,
    pub measured_window: f64,
    pub lag_frames: usize,
    /// Frames between successive time origins.
    pub origin_spacing: u64,
    pub origins: u64,
    /// xi of uy (None without a minimum of C_uy inside the box).
    pub xi: Option<f64>,
    pub transverse_exponent_uy_kx: Option<PowerLaw>,
    pub transverse_exponent_ux_ky: Option<PowerLaw>,
    pub eps_exponent_kx: Option<PowerLaw>,
    pub fields: Option<Fields>,
}

/// The results a viewer shows unless asked for more (every window has maps,
/// correlations, spectra and fits of nine fields).
pub const HEADLINES: [&str; 3] = [
    "dgamma_0.01/uy/",
    "dgamma_0.01/eps/",
    "dgamma_0.01/tau_0/spectrum",
];

const NAMES: [&str; 9] = [
    "ux",
    "uy",
    "eps",
    "psi",
    "omega",
    "tau_0",
    "tau_pi8",
    "tau_pi4",
    "eps_spectral",
];
const CORRELATED: [&str; 5] = ["ux", "uy", "eps", "psi", "omega"];

/// The non-affine displacement of a particle between two frames a short
/// strain `dgamma` apart, from its wrapped positions: the minimum image
/// under Lees-Edwards (crossing the top shifts x by the later frame's
/// tilt), less the affine displacement `dgamma * y_mid` of the mid-point
/// rule. Valid while true displacements stay below half the cell.
pub fn nonaffine_step(
    p0: (f64, f64),
    p1: (f64, f64),
    l: f64,
    tilt1: f64,
    dgamma: f64,
) -> (f64, f64) {
    let n2 = ((p1.1 - p0.1) / l).round();
    let (x1, y1) = (p1.0 - n2 * tilt1, p1.1 - n2 * l);
    let dx = x1 - p0.0 - dgamma * 0.5 * (p0.1 + y1);
    (dx - l * (dx / l).round(), y1 - p0.1)
}

/// The frames between a window's successive time origins: the fewest
/// that keep two windows of `lag` frames from sharing more than `overlap`
/// of it, rounded up to a multiple of `stride`.
pub fn origin_spacing(lag: usize, overlap: f64, stride: u64) -> u64 {
    // The tolerance keeps e.g. (1 - 0.9) * 10 from rounding up to 2.
    let apart = (((1.0 - overlap) * lag as f64) - 1e-9).ceil().max(1.0) as u64;
    apart.div_ceil(stride) * stride
}

impl DisplacementField {
    fn window_name(w: f64) -> String {
        format!("dgamma_{w}/")
    }

    /// The window family's results and summary.
    fn emit(&self, out: &mut Emitter, maps: bool) -> Vec<WindowSummary> {
        self.windows
            .iter()
            .map(|w| {
                let fields = w
                    .fields
                    .as_ref()
                    .map(|f| f.emit(&Self::window_name(w.asked), out, maps));
                let field = |name: &str| fields.as_ref().and_then(|f| f.get(name));
                WindowSummary {
                    window: w.asked,
                    measured_window: w.lag as f64 * self.frame_strain,
                    lag_frames: w.lag,
                    origin_spacing: w.spacing,
                    origins: w.origins,
                    xi: field("uy").and_then(|f| f.correlation.as_ref()?.xi),
                    transverse_exponent_uy_kx: field("uy").and_then(|f| f.exponent_kx),
                    transverse_exponent_ux_ky: field("ux").and_then(|f| f.exponent_ky),
                    eps_exponent_kx: field("eps").and_then(|f| f.exponent_kx),
                    fields,
                }
            })
            .collect()
    }
}

impl Analyzer for DisplacementField {
    const NAME: &'static str = "displacement_field";
    type Parameters = Parameters;
    type Summary = Summary;

    fn new(c: Parameters) -> Result<Self, ParamError> {
        let grid = FieldParameters {
            from: c.from,
            to: c.to,
            stride: c.stride,
            spacing: c.spacing,
            margin: c.margin,
            fit_kmin: c.fit_kmin,
            fit_kmax: c.fit_kmax,
            map_every: c.map_every,
        }
        .check()?;
        if !(0.0..=1.0).contains(&c.overlap) {
            return Err(ParamError::new(
                "overlap",
                format!(
                    "overlap = {}: expected a fraction of a window, 0 to 1",
                    c.overlap
                ),
            ));
        }
        if c.windows.is_empty() || !c.windows.iter().all(|&w| w > 0.0) {
            return Err(ParamError::new(
                "windows",
                format!(
                    "windows = {:?}: expected positive strain windows",
                    c.windows
                ),
            ));
        }
        Ok(DisplacementField {
            from: c.from,
            to: c.to,
            stride: c.stride,
            overlap: c.overlap,
            map_every: c.map_every,
            grid,
            windows: c
                .windows
                .into_iter()
                .map(|asked| Window {
                    asked,
                    lag: 0,
                    spacing: 0,
                    origins: 0,
                    fields: None,
                })
                .collect(),
            ring: VecDeque::new(),
            frame_strain: 0.0,
            frames: 0,
            rebuilt: false,
            notes: Vec::new(),
        })
    }

    fn start(&mut self, run: &RunInfo) {
        self.frame_strain = run.frame_strain;
        for w in &mut self.windows {
            w.lag = if run.frame_strain > 0.0 {
                (w.asked / run.frame_strain).round() as usize
            } else {
                0
            };
            w.spacing = origin_spacing(w.lag, self.overlap, self.stride);
            if w.lag == 0 {
                self.notes.push(format!(
                    "window {} is shorter than the frame interval {}: skipped",
                    w.asked, run.frame_strain
                ));
            } else if ((w.lag as f64 * run.frame_strain) / w.asked - 1.0).abs() > 0.01 {
                self.notes.push(format!(
                    "window {} measured over {} frames = {}",
                    w.asked,
                    w.lag,
                    w.lag as f64 * run.frame_strain
                ));
            }
        }
    }

    fn frame(&mut self, f: &Frame, _out: &mut Emitter) {
        let max_lag = self.windows.iter().map(|w| w.lag).max().unwrap_or(0);
        if max_lag == 0 || f.strain > self.to || f.x.is_empty() {
            return;
        }
        // Cumulative displacements: the frame's own, or rebuilt.
        let (ux, uy) = if !f.ux.is_empty() {
            (f.ux.clone(), f.uy.clone())
        } else {
            self.rebuilt = true;
            match self.ring.back() {
                Some(prev) if prev.x.len() == f.x.len() => {
                    let dgamma = f.strain - prev.strain;
                    let mut ux = prev.ux.clone();
                    let mut uy = prev.uy.clone();
                    for k in 0..f.x.len() {
                        let (dx, dy) = nonaffine_step(
                            (prev.x[k], prev.y[k]),
                            (f.x[k], f.y[k]),
                            f.lx,
                            f.tilt,
                            dgamma,
                        );
                        ux[k] += dx;
                        uy[k] += dy;
                    }
                    (ux, uy)
                }
                _ => (vec![0.0; f.x.len()], vec![0.0; f.x.len()]),
            }
        };
        self.frames += 1;
        // Rebuilding needs the frame before `from` too; windows start at `from`.
        self.ring.push_back(Stored {
            index: self.frames,
            strain: f.strain,
            x: f.x.clone(),
            y: f.y.clone(),
            l: f.lx,
            tilt: f.tilt,
            ux,
            uy,
            grid: None,
        });
        while self.ring.len() > max_lag + 1 {
            self.ring.pop_front();
        }
        let newest = self.ring.len() - 1;
        for wi in 0..self.windows.len() {
            let lag = self.windows[wi].lag;
            if lag == 0 || lag > newest {
                continue;
            }
            let origin = newest - lag;
            let o = &self.ring[origin];
            let expected = lag as f64 * self.frame_strain;
            // A gap in the frames (a lossy feed) must not pass for the window.
            if o.strain < self.from
                || (f.strain - o.strain - expected).abs() > 0.25 * self.frame_strain
                || !(o.index - 1).is_multiple_of(self.windows[wi].spacing)
            {
                continue;
            }
            let grid = match &o.grid {
                Some(g) => g.clone(),
                None => match self.grid.grid(&o.x, &o.y, o.l, o.tilt) {
                    Ok(g) => {
                        let g = Rc::new(g);
                        self.ring[origin].grid = Some(g.clone());
                        g
                    }
                    Err(e) => {
                        self.notes
                            .push(format!("origin at strain {}: {e}", o.strain));
                        continue;
                    }
                },
            };
            let (o, last) = (&self.ring[origin], &self.ring[newest]);
            let dx: Vec<f64> = last.ux.iter().zip(&o.ux).map(|(a, b)| a - b).collect();
            let dy: Vec<f64> = last.uy.iter().zip(&o.uy).map(|(a, b)| a - b).collect();
            let (gx, gy) = (grid.interpolate(&dx), grid.interpolate(&dy));
            let fit_k = self.grid.fit_k;
            let w = &mut self.windows[wi];
            let fields = w.fields.get_or_insert_with(|| {
                FieldSet::new(grid.ng, grid.l, &NAMES, &CORRELATED, 2.0, fit_k)
            });
            // The transforms of ux and uy (one FFT for both) serve eps by
            // spectral derivatives and their own spectra; eps by spectral
            // derivatives is made from its transform.
            let fft = fields.fft();
            let (fx, fy) = fft.forward_pair(&gx, &gy);
            let (spectral, fs) = spectral_eps(fft, &fx, &fy, grid.ng, grid.l, grid.tilt);
            let mut items = strain_family(&gx, &gy, &grid, fft);
            items.extend([
                ("eps_spectral", spectral, Some(fs)),
                ("ux", gx, Some(fx)),
                ("uy", gy, Some(fy)),
            ]);
            fields.add(items, &grid);
            w.origins += 1;
        }
    }

    fn report(&mut self, out: &mut Emitter) {
        // Maps at every map_every-th report and at the end; curves always.
        self.emit(out, out.every(self.map_every));
    }

    fn summary(&self) -> Summary {
        let windows = self.emit(&mut Emitter::new(Self::NAME), false);
        Summary {
            steady: [self.from, self.to],
            stride: self.stride,
            frame_strain: self.frame_strain,
            displacements: if self.rebuilt {
                "rebuilt from positions (mid-point rule)"
            } else {
                "cumulative, from the frames"
            }
            .into(),
            grid: self.grid.clone(),
            tau_angles: TAU_ANGLES.iter().map(|t| t.1).collect(),
            windows,
            notes: self.notes.clone(),
        }
    }

    fn coverage(&self) -> Option<Coverage> {
        Some(Coverage {
            from: self.from,
            to: self.to,
            // The shortest window has the most.
            samples: self.windows.iter().map(|w| w.origins).max().unwrap_or(0) as usize,
            sample: "time origins",
        })
    }

    fn units(&self) -> Units {
        let mut u = field_units(2.0);
        u.extend([
            ("steady", "strain interval [from, to] of the steady state the time origins are taken from".into()),
            ("displacements", "how the non-affine displacements were obtained".into()),
            ("windows", "one entry per strain window: window, measured_window, lag_frames, origins, xi, transverse_exponent_uy_kx, transverse_exponent_ux_ky, eps_exponent_kx, fields".into()),
            ("window", "the strain window dgamma asked for".into()),
            ("measured_window", "the strain window measured: lag_frames frame intervals".into()),
            ("lag_frames", "the window in frames".into()),
            ("origin_spacing", "frames between successive time origins of the window (from overlap and stride)".into()),
            ("origins", "time origins (frames of the steady state) averaged".into()),
            ("xi", "xi of uy: the first minimum of C_uy(x), in small diameters (null if none); inside fields: each field's".into()),
            ("transverse_exponent_uy_kx", "the fit S_uy(kx) ~ kx^exponent: as exponent_kx".into()),
            ("transverse_exponent_ux_ky", "the fit S_ux(ky) ~ ky^exponent: as exponent_kx, along ky".into()),
            ("eps_exponent_kx", "the fit S_eps(kx) ~ kx^exponent: as exponent_kx".into()),
            ("eps_spectral", "inside fields: eps = (dx uy + dy ux)/2 by spectral derivatives (i k in Fourier space) instead of central differences, so that S_eps carries no (sin kh / kh)^2 filter; not correlated".into()),
            ("frames", "inside fields: the time origins averaged".into()),
            ("notes", "remarks on the measurement (e.g. windows that could not be measured)".into()),
        ]);
        u
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use durian_schema::rng::Rng;

    /// Wraps a position into the centred cell of side `l` and `tilt`.
    fn wrap(x: f64, y: f64, l: f64, tilt: f64) -> (f64, f64) {
        let n2 = (y / l).round();
        let (x, y) = (x - n2 * tilt, y - n2 * l);
        let s1 = (x - y / l * tilt) / l;
        (x - s1.round() * l, y)
    }

    #[test]
    fn origins_are_spaced_so_that_windows_share_at_most_the_overlap() {
        // The default windows at frames of 0.001: lags 1, 2, 5, 10, 20.
        let half: Vec<u64> = [1, 2, 5, 10, 20]
            .map(|lag| origin_spacing(lag, 0.5, 1))
            .to_vec();
        assert_eq!(half, [1, 1, 3, 5, 10]);
        for lag in [1usize, 2, 5, 10, 20, 37] {
            for overlap in [0.0, 0.1, 0.5, 0.9, 1.0] {
                let apart = origin_spacing(lag, overlap, 1) as f64;
                // Shared: lag - apart frames of lag; one frame fewer apart
                // would share more than the overlap.
                let shared = |apart: f64| (lag as f64 - apart).max(0.0) / lag as f64;
                assert!(shared(apart) <= overlap + 1e-12, "{lag} {overlap}");
                assert!(
                    apart == 1.0 || shared(apart - 1.0) > overlap,
                    "{lag} {overlap}"
                );
            }
        }
        // Every frame at overlap 1, whole windows apart at 0; a multiple of stride.
        assert_eq!(origin_spacing(20, 1.0, 1), 1);
        assert_eq!(origin_spacing(20, 0.0, 1), 20);
        assert_eq!(origin_spacing(5, 0.5, 2), 4);
        assert_eq!(origin_spacing(1, 0.5, 3), 3);
    }

    #[test]
    fn displacements_are_recovered_from_wrapped_positions_across_the_flip() {
        let l = 10.0;
        let mut rng = Rng::new(11);
        // Strains just before and after the tilt flips from +L/2 to -L/2.
        for (strain0, dgamma) in [(0.4995, 0.001), (0.2, 0.002), (-0.3, 0.001)] {
            let tilt_of = |g: f64| {
                let t = g * l;
                t - l * (t / l).round()
            };
            let (t0, t1) = (tilt_of(strain0), tilt_of(strain0 + dgamma));
            for _ in 0..2000 {
                // Start anywhere, often right at an edge.
                let (s1, s2) = (rng.uniform() - 0.5, rng.uniform() - 0.5);
                let (x0, y0) = wrap(s1 * l + s2 * t0, s2 * l, l, t0);
                let (dx, dy) = (0.3 * rng.normal(), 0.3 * rng.normal());
                let y1 = y0 + dy;
                let x1 = x0 + dx + dgamma * 0.5 * (y0 + y1);
                let p1 = wrap(x1, y1, l, t1);
                let (gx, gy) = nonaffine_step((x0, y0), p1, l, t1, dgamma);
                assert!(
                    (gx - dx).abs() < 1e-12 && (gy - dy).abs() < 1e-12,
                    "({gx}, {gy}) vs ({dx}, {dy}) from ({x0}, {y0})"
                );
            }
        }
    }
}
