//! What the two field analyzers share: for each scalar field on the
//! oblique grid, the latest map, the frame-averaged correlation `C(R)` and
//! power spectrum `S(k)` on one rectangular grid, their cuts, the
//! correlation length and power-law exponents, as generic results (so a
//! viewer shows them as images and plots with no special code).

use super::summary::{Correlation, FieldSummary, Fields, Pairs};

use crate::framework::Emitter;
use crate::oblique_grid::ObliqueGrid;
use crate::rectangular::{MapMean, SpectrumMean, half, mean_square, ray};
use crate::spectra::{Fft2, correlation_of, correlation_pair_of};
use crate::stats::{first_minimum, interpolate, power_law_fit};
use durian_schema::v1::{self, Curve, Field2D};
use rustfft::num_complex::Complex;
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, FRAC_PI_8};

/// The rotated-shear angles of the thesis (Figs 3.12-3.13, 4.15-4.16).
pub const TAU_ANGLES: [(&str, f64); 3] = [
    ("tau_0", 0.0),
    ("tau_pi8", FRAC_PI_8),
    ("tau_pi4", FRAC_PI_4),
];

/// The rotated shear at theta = 0 is eps itself: `-psi * 0 + eps * 1`
/// is `eps` for every finite float, to the bit but for the sign of a zero
/// (eps = -0 with a negative psi gives +0, which no spectrum, correlation or fit
/// can tell apart). So a set holding both gives tau_0 eps's accumulators
/// under its own name instead of making them again.
const SAME_AS: [(&str, &str); 1] = [("tau_0", "eps")];

/// The spectral cuts every field gets: along kx, the diagonal and ky.
const CUTS: [(&str, f64); 3] = [("kx", 0.0), ("diagonal", FRAC_PI_4), ("ky", FRAC_PI_2)];

/// One field's accumulators.
struct Field {
    name: String,
    correlate: bool,
    /// The field whose accumulators are this one's (see [`SAME_AS`]).
    same_as: Option<usize>,
    latest: Option<Field2D>,
    correlation: MapMean,
    /// The spectrum normalised frame by frame and, beside it, the power
    /// `|F|^2 / ng^2` averaged; with the sum over frames of `<f.f>` the
    /// latter gives the thesis's spectrum (appendix C, eqs. C.10-C.11),
    /// which averages the power first and normalises once.
    spectrum: SpectrumMean,
    mean_square: f64,
}

/// One field of a frame to add: its name, its values on the grid and, if
/// made already, its transform.
pub type Item<'a> = (&'a str, Vec<f64>, Option<Vec<Complex<f64>>>);

/// A named family of fields on the grid of one run (fixed `L` and `ng`).
pub struct FieldSet {
    ng: usize,
    l: f64,
    fft: Fft2,
    fields: Vec<Field>,
    /// `C(x)` is reported relative to `C(x = norm_at)`.
    norm_at: f64,
    fit_k: (f64, f64),
}

impl FieldSet {
    /// Fields named `names`; those in `correlated` also get correlations.
    pub fn new(
        ng: usize,
        l: f64,
        names: &[&str],
        correlated: &[&str],
        norm_at: f64,
        fit_k: (f64, f64),
    ) -> Self {
        let same_as = |n: &str| {
            let (_, source) = SAME_AS.iter().find(|(alias, _)| *alias == n)?;
            names.iter().position(|m| m == source)
        };
        let fields = names
            .iter()
            .map(|n| Field {
                name: n.to_string(),
                correlate: correlated.contains(n),
                same_as: same_as(n),
                latest: None,
                correlation: MapMean::new(ng * ng),
                spectrum: SpectrumMean::new(ng * ng),
                mean_square: 0.0,
            })
            .collect();
        Self {
            ng,
            l,
            fft: Fft2::new(ng),
            fields,
            norm_at,
            fit_k,
        }
    }

    /// The planned transform of this grid size, for fields made in k space.
    pub fn fft(&self) -> &Fft2 {
        &self.fft
    }

    pub fn ng(&self) -> usize {
        self.ng
    }

    pub fn frames(&self) -> u64 {
        self.fields.first().map_or(0, |f| f.spectrum.frames())
    }

    /// Adds one frame's fields `(name, values on grid, transform if made
    /// already)`: the same transform is not made twice. The transforms
    /// still missing and the correlations are made two fields per complex
    /// FFT (the fields are real), and the fields take theirs in in
    /// parallel; the result does not depend on the thread count. A field
    /// that is another's (tau_0, eps) takes no item: its item is dropped.
    pub fn add(&mut self, items: Vec<Item<'_>>, grid: &ObliqueGrid) {
        use rayon::prelude::*;
        assert_eq!(grid.ng, self.ng, "one grid size per run");
        let (fft, ng, l) = (&self.fft, self.ng, self.l);
        let fields = &self.fields;
        let index = |name: &str| {
            fields
                .iter()
                .position(|f| f.name == name)
                .unwrap_or_else(|| panic!("field {name} not declared"))
        };
        let items: Vec<Item<'_>> = items
            .into_iter()
            .filter(|item| fields[index(item.0)].same_as.is_none())
            .collect();
        let ks: Vec<usize> = items.iter().map(|item| index(item.0)).collect();
        let (values, mut transforms): (Vec<Vec<f64>>, Vec<_>) =
            items.into_iter().map(|(_, v, t)| (v, t)).unzip();
        let missing: Vec<usize> = (0..ks.len()).filter(|&i| transforms[i].is_none()).collect();
        let made = in_pairs(
            &missing,
            |a, b| fft.forward_pair(&values[a], &values[b]),
            |a| fft.forward(&values[a]),
        );
        for (i, f) in made {
            transforms[i] = Some(f);
        }
        let transforms: Vec<Vec<Complex<f64>>> = transforms
            .into_iter()
            .map(|t| t.expect("every transform made"))
            .collect();
        let correlated: Vec<usize> = (0..ks.len()).filter(|&i| fields[ks[i]].correlate).collect();
        let mut correlations: Vec<Option<Vec<f64>>> = vec![None; ks.len()];
        let made = in_pairs(
            &correlated,
            |a, b| correlation_pair_of(fft, &transforms[a], &transforms[b]),
            |a| correlation_of(fft, &transforms[a]),
        );
        for (i, c) in made {
            correlations[i] = Some(c);
        }
        // Each field takes its item in, in parallel (a field has one item
        // per frame).
        let mut work: Vec<Option<_>> = (0..fields.len()).map(|_| None).collect();
        for (((k, values), transform), c) in
            ks.into_iter().zip(values).zip(transforms).zip(correlations)
        {
            assert!(
                work[k].is_none(),
                "field {} twice in one frame",
                fields[k].name
            );
            work[k] = Some((values, transform, c));
        }
        let tilt = grid.tilt;
        let take = |(field, work): (&mut Field, Option<FieldWork>)| {
            let Some((values, transform, c)) = work else {
                return;
            };
            if let Some(c) = c {
                field.correlation.add_correlation(&c, ng, l, tilt);
            }
            let ms = mean_square(&values);
            field.spectrum.add(&transform, ms, ng, l, tilt);
            field.mean_square += ms;
            field.latest = Some(grid.field2d(values, &field.name));
        };
        if one_thread() {
            self.fields.iter_mut().zip(work).for_each(take);
        } else {
            self.fields.par_iter_mut().zip(work).for_each(take);
        }
    }

    /// Emits every field's results under `prefix/<field>/` (the 2D maps
    /// only with `maps`: they are most of the bytes) and returns the
    /// summary: xi for correlated fields, exponents along each cut.
    pub fn emit(&self, prefix: &str, out: &mut Emitter, maps: bool) -> Fields {
        let mut summary = Fields::new();
        let ng = self.ng;
        let d = self.l / ng as f64;
        let dk = std::f64::consts::TAU / self.l;
        for named in &self.fields {
            // `f` holds the numbers, `named` the name and what to report.
            let f = named.same_as.map_or(named, |k| &self.fields[k]);
            if f.spectrum.frames() == 0 {
                continue;
            }
            let name = &named.name;
            let path = |what: &str| format!("{prefix}{name}/{what}");
            let mut correlation = None;
            let mut cuts: Vec<(Option<crate::stats::PowerLaw>, Pairs)> = Vec::new();
            if let Some(map) = f.latest.as_ref().filter(|_| maps) {
                out.field(
                    &path("map"),
                    Field2D {
                        label: name.clone(),
                        ..map.clone()
                    },
                );
            }
            if named.correlate {
                let c = f.correlation.mean();
                if maps {
                    out.field(
                        &path("correlation"),
                        rect_field(
                            c.clone(),
                            ng,
                            d,
                            "rectangular",
                            &format!("C_{}", name),
                            ("x [D_S]", "y [D_S]"),
                        ),
                    );
                }
                for (axis, theta) in [("x", 0.0), ("y", FRAC_PI_2)] {
                    let cut: Vec<(f64, f64)> = ray(&c, ng, theta, 0)
                        .into_iter()
                        .map(|(r, v)| (r * d, v))
                        .collect();
                    // The thesis's normalisation C(x = norm_at); where that is
                    // not positive (fast shear: C crosses zero before it),
                    // C(0), which always is, so that the curve keeps its sign.
                    let at = interpolate(&cut, self.norm_at).unwrap_or(f64::NAN);
                    let (norm, norm_at) = if at > 0.0 {
                        (at, self.norm_at)
                    } else {
                        (cut[0].1, 0.0)
                    };
                    let scaled: Vec<(f64, f64)> = cut.iter().map(|&(r, v)| (r, v / norm)).collect();
                    out.curve(
                        &path(&format!("correlation_{axis}")),
                        curve(
                            &scaled,
                            &format!("{axis} [D_S]"),
                            &format!("C_{0}({axis})/C_{0}({norm_at})", name),
                            false,
                        ),
                    );
                    if axis == "x" {
                        // Of C itself: a minimum of a curve divided by a
                        // negative C(norm_at) would be a maximum of C.
                        let xi = first_minimum(&cut[1..]);
                        if let Some(xi) = xi {
                            out.scalar(&path("xi"), xi, d, "xi");
                        }
                        correlation = Some(Correlation {
                            xi,
                            correlation_x: pairs(&scaled),
                        });
                    }
                }
            }
            let s = f.spectrum.mean();
            // Nodes no frame covered (high |k| at large tilt) stay NaN.
            if maps {
                out.field(
                    &path("spectrum"),
                    rect_field(
                        s.clone(),
                        ng,
                        dk,
                        "reciprocal",
                        &format!("S_{}", name),
                        ("k_x [1/D_S]", "k_y [1/D_S]"),
                    ),
                );
            }
            for (cut, theta) in CUTS {
                let points: Vec<(f64, f64)> = ray(&s, ng, theta, 1)
                    .into_iter()
                    .map(|(r, v)| (r * dk, v))
                    .collect();
                let fit = power_law_fit(&points, self.fit_k.0, self.fit_k.1);
                out.curve(
                    &path(&format!("spectrum_{cut}")),
                    Curve {
                        fit: fit.map(|f| v1::PowerLawFit {
                            exponent: f.exponent,
                            error: f.error,
                            prefactor: f.prefactor,
                            x_min: f.x_min,
                            x_max: f.x_max,
                        }),
                        ..curve(
                            &points,
                            "k [1/D_S]",
                            &format!("S_{}(k) along {cut}", name),
                            true,
                        )
                    },
                );
                if let Some(fit) = fit {
                    out.scalar(
                        &path(&format!("exponent_{cut}")),
                        fit.exponent,
                        fit.error,
                        &format!("S_{} ~ k^a along {cut}", name),
                    );
                }
                cuts.push((fit, pairs(&points)));
            }
            let mean_square = f.mean_square / f.spectrum.frames() as f64;
            let pooled: Vec<f64> = f.spectrum.power().iter().map(|p| p / mean_square).collect();
            let spectrum_kx_pooled = pairs(
                &ray(&pooled, ng, 0.0, 1)
                    .into_iter()
                    .map(|(r, v)| (r * dk, v))
                    .collect::<Vec<_>>(),
            );
            let [
                (exponent_kx, spectrum_kx),
                (exponent_diagonal, spectrum_diagonal),
                (exponent_ky, spectrum_ky),
            ]: [_; 3] = cuts.try_into().expect("one entry per cut");
            summary.insert(
                name.clone(),
                FieldSummary {
                    correlation,
                    exponent_kx,
                    exponent_diagonal,
                    exponent_ky,
                    spectrum_kx,
                    spectrum_diagonal,
                    spectrum_ky,
                    spectrum_kx_pooled,
                    frames: f.spectrum.frames(),
                },
            );
        }
        summary
    }
}

/// A field's part of a frame: its values, their transform, and their
/// correlation if it is correlated.
type FieldWork = (Vec<f64>, Vec<Complex<f64>>, Option<Vec<f64>>);

/// `two(a, b)` for the items of `indices` two by two (one FFT makes two
/// fields' transforms or correlations), `one` for an odd one left over, in
/// parallel: `(index, result)` in the order of `indices`.
fn in_pairs<T: Send>(
    indices: &[usize],
    two: impl Fn(usize, usize) -> (T, T) + Sync,
    one: impl Fn(usize) -> T + Sync,
) -> Vec<(usize, T)> {
    use rayon::prelude::*;
    let make = |pair: &[usize]| match *pair {
        [a, b] => {
            let (ta, tb) = two(a, b);
            vec![(a, ta), (b, tb)]
        }
        _ => vec![(pair[0], one(pair[0]))],
    };
    if one_thread() {
        indices.chunks(2).flat_map(make).collect()
    } else {
        indices.par_chunks(2).flat_map_iter(make).collect()
    }
}

/// Whether the analyzer has one thread (`--threads 1`, as a sweep gives
/// each run's analyzers on a small machine): then a frame's work stays on
/// the calling thread. Handed to rayon's one worker instead, each frame
/// paid a wake-up and the worker's idle spinning after it (displacement_field's
/// replay took 4.6 s of CPU that way, 3.75 s now). The same results either way.
fn one_thread() -> bool {
    rayon::current_num_threads() == 1
}

/// `[[x, y], ...]`, with non-finite values as null.
fn pairs(points: &[(f64, f64)]) -> Pairs {
    points
        .iter()
        .map(|&(x, y)| (x, y.is_finite().then_some(y)))
        .collect()
}

fn curve(points: &[(f64, f64)], x_label: &str, y_label: &str, log: bool) -> Curve {
    Curve {
        x: points.iter().map(|p| p.0).collect(),
        y: points.iter().map(|p| p.1).collect(),
        x_label: x_label.into(),
        y_label: y_label.into(),
        log_x: log,
        log_y: log,
        ..Default::default()
    }
}

/// A centred rectangular map (see [`crate::rectangular`]) as a result.
fn rect_field(
    values: Vec<f64>,
    ng: usize,
    step: f64,
    basis: &str,
    label: &str,
    axes: (&str, &str),
) -> Field2D {
    let o = -(half(ng) as f64) * step;
    Field2D {
        nx: ng as u32,
        ny: ng as u32,
        values,
        basis: basis.into(),
        origin_x: o,
        origin_y: o,
        e1_x: step,
        e1_y: 0.0,
        e2_x: 0.0,
        e2_y: step,
        label: label.into(),
        x_label: axes.0.into(),
        y_label: axes.1.into(),
    }
}

/// The strain(-rate) family of a vector field on the grid: `eps, psi,
/// omega` and the rotated shear at [`TAU_ANGLES`] but 0 (tau_0, which is
/// eps: see [`SAME_AS`]), by name, as items of
/// [`FieldSet::add`]: eps and psi with their transforms (made
/// by one FFT), tau's made from them (tau is linear in eps and psi), omega
/// without (the set makes it).
pub fn strain_family<'a>(ux: &[f64], uy: &[f64], grid: &ObliqueGrid, fft: &Fft2) -> Vec<Item<'a>> {
    use crate::gradients::rotated_shear;
    let [eps, psi, omega] = crate::gradients::strain_fields(ux, uy, grid.ng, grid.l, grid.tilt);
    let (fe, fp) = fft.forward_pair(&eps, &psi);
    let mut out: Vec<Item> = TAU_ANGLES
        .iter()
        // The set reports eps's numbers for tau_0.
        .filter(|(name, _)| !SAME_AS.iter().any(|(alias, _)| alias == name))
        .map(|&(name, theta)| {
            (
                name,
                rotated_shear(&eps, &psi, theta),
                Some(rotated_shear(&fe, &fp, theta)),
            )
        })
        .collect();
    out.extend([
        ("eps", eps, Some(fe)),
        ("psi", psi, Some(fp)),
        ("omega", omega, None),
    ]);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rectangular::correlation_map;
    use crate::spectra::wavevector;
    use durian_schema::rng::Rng;

    /// `n` points scattered uniformly over the square cell of side `l`.
    fn scattered(n: usize, l: f64, rng: &mut Rng) -> (Vec<f64>, Vec<f64>) {
        (0..n)
            .map(|_| ((rng.uniform() - 0.5) * l, (rng.uniform() - 0.5) * l))
            .unzip()
    }

    /// The displacement of one Eshelby inclusion (a point shear source, core
    /// smoothed over `a`) in an incompressible periodic medium, by its
    /// Fourier series on the cell: `u(k) ~ i k_perp (k_y^2 - k_x^2) / k^4`.
    fn eshelby(x: f64, y: f64, l: f64, tilt: f64, a: f64) -> (f64, f64) {
        let (mut ux, mut uy) = (0.0, 0.0);
        for p in -14i64..=14 {
            for q in -14i64..=14 {
                if p == 0 && q == 0 {
                    continue;
                }
                let (kx, ky) = wavevector(p, q, l, tilt);
                let k2 = kx * kx + ky * ky;
                let g = (-0.5 * k2 * a * a).exp() / (k2 * k2);
                let s = (kx * x + ky * y).sin();
                ux -= ky * (ky * ky - kx * kx) * g * s;
                uy -= kx * (kx * kx - ky * ky) * g * s;
            }
        }
        (ux, uy)
    }

    #[test]
    fn tau_0_is_eps_to_the_bit_so_it_reports_eps_numbers_under_its_own_name() {
        use crate::gradients::rotated_shear;
        // The identity SAME_AS rests on, over signs, zeros and magnitudes.
        let values = [0.0, -0.0, 1e-310, -3.5, 2.0e300, f64::MIN_POSITIVE, 7.25];
        let (eps, psi): (Vec<f64>, Vec<f64>) = values
            .iter()
            .flat_map(|&e| values.iter().map(move |&p| (e, p)))
            .unzip();
        let tau = rotated_shear(&eps, &psi, TAU_ANGLES[0].1);
        for ((t, e), p) in tau.iter().zip(&eps).zip(&psi) {
            let signed_zero = *e == 0.0 && e.is_sign_negative() && p.is_sign_negative();
            assert!(
                t.to_bits() == e.to_bits() || signed_zero && *t == 0.0,
                "{t} {e} {p}"
            );
        }
        // A set that declares tau_0 reports for it what a set of eps alone does.
        let (l, ng) = (16.0, 32);
        let mut rng = Rng::new(9);
        let (x, y) = scattered(800, l, &mut rng);
        let grid = ObliqueGrid::new(&x, &y, l, 0.0, ng, 0.1).unwrap();
        let fft = Fft2::new(ng);
        let ux: Vec<f64> = (0..x.len()).map(|_| rng.uniform()).collect();
        let uy: Vec<f64> = (0..x.len()).map(|_| rng.uniform()).collect();
        let (gx, gy) = (grid.interpolate(&ux), grid.interpolate(&uy));
        let eps = || {
            strain_family(&gx, &gy, &grid, &fft)
                .into_iter()
                .filter(|i| i.0 == "eps")
                .collect::<Vec<_>>()
        };
        let mut both = FieldSet::new(ng, l, &["eps", "tau_0"], &["eps"], 2.0, (0.5, 2.5));
        let mut alone = FieldSet::new(ng, l, &["eps"], &[], 2.0, (0.5, 2.5));
        both.add(eps(), &grid);
        alone.add(eps(), &grid);
        let mut out = Emitter::new("test");
        let (both, alone) = (
            both.emit("", &mut out, true),
            alone.emit("", &mut out, true),
        );
        let json = |f: &FieldSummary| serde_json::to_string(f).unwrap();
        assert!(
            both["tau_0"].correlation.is_none(),
            "tau_0 is not correlated"
        );
        assert_eq!(json(&both["tau_0"]), json(&alone["eps"]));
        assert_eq!(both["tau_0"].frames, 1);
    }

    #[test]
    fn one_thread_and_three_give_the_same_results_to_the_bit() {
        // One thread takes the sequential path (one_thread), three rayon's.
        let (l, ng) = (16.0, 32);
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                assert_eq!(one_thread(), threads == 1);
                let mut rng = Rng::new(4);
                let names = [
                    "ux", "uy", "eps", "psi", "omega", "tau_0", "tau_pi8", "tau_pi4",
                ];
                let correlated = ["ux", "uy", "eps", "psi", "omega"];
                let mut set = FieldSet::new(ng, l, &names, &correlated, 2.0, (0.5, 2.5));
                for frame in 0..3 {
                    let (x, y) = scattered(600, l, &mut rng);
                    let tilt = 0.25 * frame as f64;
                    let grid = ObliqueGrid::new(&x, &y, l, tilt, ng, 0.1).unwrap();
                    let ux: Vec<f64> = (0..x.len()).map(|_| rng.uniform() - 0.5).collect();
                    let uy: Vec<f64> = (0..x.len()).map(|_| rng.uniform() - 0.5).collect();
                    let (gx, gy) = (grid.interpolate(&ux), grid.interpolate(&uy));
                    let mut items = strain_family(&gx, &gy, &grid, set.fft());
                    // ux with its transform made already, uy (and omega)
                    // without; five correlations: two pairs and one alone.
                    let fx = set.fft().forward(&gx);
                    items.extend([("ux", gx, Some(fx)), ("uy", gy, None)]);
                    set.add(items, &grid);
                }
                let mut out = Emitter::new("test");
                let summary = set.emit("", &mut out, true);
                (
                    serde_json::to_string(&summary).unwrap(),
                    format!("{:?}", out.results),
                )
            })
        };
        let (one, three) = (run(1), run(3));
        assert!(one.0 == three.0, "summaries differ");
        assert!(one.1 == three.1, "emitted results differ");
    }

    #[test]
    fn xi_is_the_first_minimum_of_c_even_where_c_at_the_norm_is_negative() {
        // uy = cos(2 pi x / lambda): C(x) = cos(2 pi x / lambda) / 2, first
        // minimum at lambda / 2; C(2) < 0 for lambda = L / 7 = 24 / 7.
        let (l, ng) = (24.0, 48);
        let lambda = l / 7.0;
        let mut rng = Rng::new(5);
        let (x, y) = scattered(3000, l, &mut rng);
        let grid = ObliqueGrid::new(&x, &y, l, 0.0, ng, 0.1).unwrap();
        let uy = grid.interpolate_with(|image| {
            let (xi, _) = crate::oblique_grid::image_position(
                x[image.particle as usize],
                y[image.particle as usize],
                image,
                l,
                0.0,
            );
            (std::f64::consts::TAU * xi / lambda).cos()
        });
        let mut set = FieldSet::new(ng, l, &["uy"], &["uy"], 2.0, (0.5, 2.5));
        set.add(vec![("uy", uy, None)], &grid);
        let mut out = Emitter::new("test");
        let summary = set.emit("", &mut out, false);
        let uy = summary["uy"].correlation.as_ref().unwrap();
        let xi = uy.xi.unwrap();
        assert!(
            (xi - lambda / 2.0).abs() < 0.1,
            "xi = {xi}, want {}",
            lambda / 2.0
        );
        // The curve is normalised by C(0) there and starts at +1.
        let c = uy.correlation_x[0].1.unwrap();
        assert!((c - 1.0).abs() < 1e-12, "{c}");
    }

    #[test]
    fn the_pooled_spectrum_weights_frames_by_their_power_and_the_per_frame_one_does_not() {
        // Frame 1: a wave at p = 3 of mean square 1/2; frame 2: one at p = 5
        // of mean square 9/2. Normalised per frame, each frame counts alike
        // (S(5) / S(3) = 1); averaged first, frame 2 counts 9 times.
        let (l, ng) = (16.0, 32);
        let mut rng = Rng::new(3);
        let (x, y) = scattered(800, l, &mut rng);
        let grid = ObliqueGrid::new(&x, &y, l, 0.0, ng, 0.1).unwrap();
        let wave = |p: f64, a: f64| {
            crate::spectra::sample(ng, l, 0.0, |x, _| {
                a * (std::f64::consts::TAU * p * x / l).cos()
            })
        };
        let mut set = FieldSet::new(ng, l, &["uy"], &[], 2.0, (0.5, 2.5));
        set.add(vec![("uy", wave(3.0, 1.0), None)], &grid);
        set.add(vec![("uy", wave(5.0, 3.0), None)], &grid);
        let summary = set.emit("", &mut Emitter::new("test"), false);
        let uy = &summary["uy"];
        let at = |c: &Pairs, p: usize| c[p - 1].1.unwrap();
        let per_frame = at(&uy.spectrum_kx, 5) / at(&uy.spectrum_kx, 3);
        let pooled = at(&uy.spectrum_kx_pooled, 5) / at(&uy.spectrum_kx_pooled, 3);
        assert!((per_frame - 1.0).abs() < 1e-9, "{per_frame}");
        assert!((pooled - 9.0).abs() < 1e-9, "{pooled}");
        // Both keep Parseval's sum: ng^2 / 4 at each +k of the mean (pooled:
        // 1/2 * 1/2 / (5/2) of ng^2 at p = 3).
        let n2 = (ng * ng) as f64;
        assert!((at(&uy.spectrum_kx, 3) / n2 - 0.25).abs() < 1e-9);
        assert!((at(&uy.spectrum_kx_pooled, 3) / n2 - 0.05).abs() < 1e-9);
    }

    #[test]
    fn one_eshelby_inclusion_gives_the_quadrupolar_eps_correlation() {
        let l = 24.0;
        for tilt in [0.0, 0.25 * l, -0.5 * l] {
            let mut rng = Rng::new(2);
            let (x, y): (Vec<f64>, Vec<f64>) = (0..1500)
                .map(|_| {
                    let (s1, s2) = (rng.uniform() - 0.5, rng.uniform() - 0.5);
                    (s1 * l + s2 * tilt, s2 * l)
                })
                .unzip();
            let (ux, uy): (Vec<f64>, Vec<f64>) = x
                .iter()
                .zip(&y)
                .map(|(&x, &y)| eshelby(x, y, l, tilt, 0.8))
                .unzip();
            let grid = ObliqueGrid::new(&x, &y, l, tilt, 48, 0.1).unwrap();
            let (gx, gy) = (grid.interpolate(&ux), grid.interpolate(&uy));
            let fft = Fft2::new(48);
            let eps = &strain_family(&gx, &gy, &grid, &fft)
                .into_iter()
                .find(|f| f.0 == "eps")
                .unwrap()
                .1;
            let c = correlation_map(&correlation_of(&fft, &fft.forward(eps)), 48, l, tilt);
            // C_eps on a ring of radius 12 grid steps (6 length units, past the core).
            let at = |theta: f64| ray(&c, 48, theta, 12)[0].1;
            let angles: Vec<f64> = (0..=16).map(|k| k as f64 * FRAC_PI_2 / 16.0).collect();
            let ring: Vec<f64> = angles.iter().map(|&t| at(t)).collect();
            let (max, min) = (
                ring.iter().cloned().fold(f64::MIN, f64::max),
                ring.iter().cloned().fold(f64::MAX, f64::min),
            );
            let argmin = angles[ring.iter().position(|&v| v == min).unwrap()];
            assert!(
                ring[0] > 0.0 && ring[16] > 0.0 && ring[8] < 0.0,
                "tilt {tilt}: {ring:?}"
            );
            assert!(
                (argmin - FRAC_PI_4).abs() <= FRAC_PI_2 / 16.0 + 1e-12,
                "tilt {tilt}: min at {argmin}"
            );
            assert!(
                ring[0].max(ring[16]) > 0.8 * max,
                "tilt {tilt}: maxima off the axes {ring:?}"
            );
        }
    }
}
