//! `durian report DIR`: the run directories of a sweep reduced to the
//! thesis's across-run results: the flow curve with its weighted
//! Herschel-Bulkley fit, power laws of xi and D_e against the shear rate,
//! T_eff = D_e (sigma - sigma_y), the finite-size collapses, the families
//! of P(Gamma), C_vy, <dy^2>/2dgamma and S_vy(kx), as PNG + SVG plots and a
//! Markdown report with the fits beside the thesis's values.

use crate::herschel_bulkley::{self, FlowPoint, HbFit};
use crate::plots::{Plot, Series, write};
use crate::power_law;
use crate::runs::{RatePoint, RunSummary, families, read};
use serde_json::{Value, json};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Every file the report writes (stems; each plot as .png and .svg).
pub const PLOTS: [&str; 10] = [
    "flow_curve",
    "xi",
    "d_e",
    "t_eff",
    "collapse_xi",
    "collapse_d_e",
    "p_gamma",
    "c_vy",
    "msd",
    "spectra",
];

fn json_of(path: &Path) -> Value {
    crate::runs::json(path).unwrap_or(Value::Null)
}

fn pairs(v: &Value) -> Vec<(f64, f64)> {
    v.as_array()
        .map(|a| {
            a.iter()
                .filter_map(|p| Some((p.get(0)?.as_f64()?, p.get(1)?.as_f64()?)))
                .collect()
        })
        .unwrap_or_default()
}

/// The final P(Gamma) of a run, from its dissipation results.
fn p_gamma(dir: &Path) -> Vec<(f64, f64)> {
    use durian_schema::mcap_log::{LogMessage, LogReader};
    use durian_schema::v1::result::Value as R;
    let Ok(reader) = LogReader::open(dir.join("dissipation.mcap")) else {
        return Vec::new();
    };
    let mut last = Vec::new();
    for e in reader.flatten() {
        if let LogMessage::Result(r) = e.message
            && r.path == "dissipation/p_gamma"
            && let Some(R::Histogram(h)) = r.value
        {
            last = h
                .edges
                .windows(2)
                .zip(&h.counts)
                .map(|(e, &c)| ((e[0] * e[1]).sqrt(), c))
                .collect();
        }
    }
    last
}

/// A correlation length at or above this fraction of L is box-limited: its
/// first minimum sits where C(x) is already flattened by the periodic images
/// (at most L/2), so it measures the box, not the rate; such rates are shown
/// but left out of the xi fits (the thesis's quasi-static plateau xi ~ L).
pub const BOX_LIMIT: f64 = 1.0 / 3.0;

/// A power law of xi against the rate over the rates where xi is measured
/// and below the box limit; the error is the seeds' spread, else 5%.
fn xi_fit(points: &[(f64, Option<(f64, f64)>)], l: f64) -> Result<power_law::Fit, String> {
    let points: Vec<(f64, (f64, f64))> = points
        .iter()
        .filter_map(|&(g, xi)| Some((g, xi?)))
        .collect();
    if points.is_empty() {
        return Err("no run has this analyzer's results".into());
    }
    let usable: Vec<(f64, f64, f64)> = points
        .iter()
        .filter(|p| p.1.0.is_finite() && p.1.0 > 0.0 && p.1.0 < BOX_LIMIT * l)
        .map(|&(g, (xi, e))| (g, xi, if e > 0.0 { e } else { 0.05 * xi }))
        .collect();
    if usable.len() < 3 {
        return Err(format!(
            "only {} of {} rates have a minimum below L/3 = {:.1}: box-limited at this L",
            usable.len(),
            points.len(),
            BOX_LIMIT * l
        ));
    }
    power_law::fit(&usable)
}

/// The pointwise mean of the seeds' curves where they share one x grid
/// (same size and analyzer settings), else the first seed's curve.
fn mean_curve(curves: &[Vec<(f64, f64)>]) -> Vec<(f64, f64)> {
    let curves: Vec<&Vec<(f64, f64)>> = curves.iter().filter(|c| !c.is_empty()).collect();
    let Some(first) = curves.first() else {
        return Vec::new();
    };
    let same_grid = curves.iter().all(|c| {
        c.len() == first.len()
            && c.iter()
                .zip(first.iter())
                .all(|(a, b)| (a.0 - b.0).abs() <= 1e-9 * b.0.abs().max(1.0))
    });
    if !same_grid {
        return first.to_vec();
    }
    (0..first.len())
        .map(|k| {
            let y = curves.iter().map(|c| c[k].1).sum::<f64>() / curves.len() as f64;
            (first[k].0, y)
        })
        .collect()
}

fn label(drag: &str, n: u64) -> String {
    format!("{drag} drag, N = {n}")
}

/// What a report may be asked beyond its directory.
#[derive(Clone, Debug, Default)]
pub struct Options {
    /// Fit only the rates in `[lo, hi]` (every rate stays in the tables and
    /// plots): e.g. the decade over which the thesis quotes beta.
    pub fit_rates: Option<(f64, f64)>,
}

/// Writes the report into `out`; returns its machine-readable summary.
pub fn report(dir: &Path, out: &Path) -> Result<Value, String> {
    report_with(dir, out, &Options::default())
}

/// [`report`] with options.
pub fn report_with(dir: &Path, out: &Path, options: &Options) -> Result<Value, String> {
    if let Some((lo, hi)) = options.fit_rates
        && !(lo > 0.0 && hi >= lo)
    {
        return Err(format!("fit rates {lo:e}..{hi:e}: need 0 < low <= high"));
    }
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let (runs, unfinished) = read(dir)?;
    let fams = families(&runs);
    let mut summary = Vec::new();
    let (mut flow, mut xis, mut des, mut teffs, mut collapse, mut collapse_de) = (
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
    );
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# durian report: {}\n\n{} runs in {} families.{}\n",
        dir.display(),
        runs.len(),
        fams.len(),
        if unfinished.is_empty() {
            String::new()
        } else {
            format!(
                " Left out, unfinished: {}.",
                unfinished
                    .iter()
                    .map(|p| p.file_name().unwrap_or_default().to_string_lossy())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        }
    );
    if let Some((lo, hi)) = options.fit_rates {
        let _ = writeln!(
            md,
            "Fits over gdot {lo:e} .. {hi:e} only (the tables show every rate).\n"
        );
    }
    for ((drag, n), points) in &fams {
        let name = label(drag, *n);
        let l = runs
            .iter()
            .find(|r| &r.drag == drag && r.n == *n)
            .map_or(f64::NAN, |r| r.l);
        // The fits see the chosen rates (a tiny tolerance: rates are decimals).
        let fitted: Vec<RatePoint> = points
            .iter()
            .filter(|p| {
                options.fit_rates.is_none_or(|(lo, hi)| {
                    p.rate >= lo * (1.0 - 1e-9) && p.rate <= hi * (1.0 + 1e-9)
                })
            })
            .cloned()
            .collect();
        let flow_pts: Vec<FlowPoint> = fitted
            .iter()
            .filter(|p| p.sigma.is_finite() && p.sigma_error > 0.0)
            .map(|p| FlowPoint {
                rate: p.rate,
                stress: p.sigma,
                error: p.sigma_error,
            })
            .collect();
        let hb = herschel_bulkley::fit(&flow_pts);
        let xi_v_fit = xi_fit(
            &fitted.iter().map(|p| (p.rate, p.xi)).collect::<Vec<_>>(),
            l,
        );
        let xi_u_fit = xi_fit(
            &fitted.iter().map(|p| (p.rate, p.xi_u)).collect::<Vec<_>>(),
            l,
        );
        let xi_value = |xi: Option<(f64, f64)>| xi.map_or(f64::NAN, |x| x.0);
        let de_fit = power_law::fit(
            &fitted
                .iter()
                .map(|p| (p.rate, p.d_e, p.d_e_error))
                .filter(|q| q.1 > 0.0 && q.2 > 0.0)
                .collect::<Vec<_>>(),
        );
        flow.push(Series {
            label: name.clone(),
            points: points.iter().map(|p| (p.rate, p.sigma)).collect(),
            markers: true,
            ..Default::default()
        });
        if let Ok(f) = &hb {
            let (lo, hi) = (f.rate_min.ln(), f.rate_max.ln());
            let curve = (0..=60)
                .map(|k| (lo + (hi - lo) * k as f64 / 60.0).exp())
                .map(|g| (g, f.sigma_y + f.a * g.powf(f.beta)))
                .collect();
            flow.push(Series {
                label: format!("HB fit, beta = {:.2}", f.beta),
                points: curve,
                markers: false,
                ..Default::default()
            });
        }
        xis.push(Series {
            label: format!("{name}, C_vy"),
            points: points.iter().map(|p| (p.rate, xi_value(p.xi))).collect(),
            markers: true,
            ..Default::default()
        });
        if points.iter().any(|p| p.xi_u.is_some()) {
            xis.push(Series {
                label: format!("{name}, C_uy (1%)"),
                points: points.iter().map(|p| (p.rate, xi_value(p.xi_u))).collect(),
                markers: true,
                ..Default::default()
            });
        }
        des.push(Series {
            label: name.clone(),
            points: points.iter().map(|p| (p.rate, p.d_e)).collect(),
            markers: true,
            ..Default::default()
        });
        let t_eff: Vec<(f64, f64)> = match &hb {
            Ok(f) => points
                .iter()
                .map(|p| (p.rate, p.d_e * (p.sigma - f.sigma_y)))
                .collect(),
            Err(_) => Vec::new(),
        };
        teffs.push(Series {
            label: name.clone(),
            points: t_eff.clone(),
            markers: true,
            ..Default::default()
        });
        let z = if drag == "pair" { 0.5 } else { 1.0 / 3.0 };
        collapse.push(Series {
            label: format!("{name} (L gdot^{z:.2})"),
            points: points
                .iter()
                .map(|p| (l * p.rate.powf(z), xi_value(p.xi) / l))
                .collect(),
            markers: true,
            ..Default::default()
        });
        // D_e ~ xi (the thesis's kinematic relation), so it collapses alike.
        collapse_de.push(Series {
            label: format!("{name} (L gdot^{z:.2})"),
            points: points
                .iter()
                .map(|p| (l * p.rate.powf(z), p.d_e / l))
                .collect(),
            markers: true,
            ..Default::default()
        });
        let fmt = |v: f64, e: f64| format!("{v:.4e} +- {e:.1e}");
        let _ = writeln!(md, "## {name} (L = {l:.2})\n");
        let _ = writeln!(
            md,
            "| gdot | seeds | sigma_xy | D_e | xi (C_vy) | xi (C_uy, 1%) |\n| --- | --- | --- | --- | --- | --- |"
        );
        let length = |xi: Option<(f64, f64)>| match xi {
            None => "-".to_string(),
            Some((xi, _)) if xi.is_nan() => "no minimum *".to_string(),
            Some((xi, e)) => {
                let mark = if xi >= BOX_LIMIT * l { " *" } else { "" };
                format!("{xi:.2} +- {e:.2}{mark}")
            }
        };
        for p in points {
            let _ = writeln!(
                md,
                "| {:e} | {} | {} | {} | {} | {} |",
                p.rate,
                p.seeds,
                fmt(p.sigma, p.sigma_error),
                fmt(p.d_e, p.d_e_error),
                length(p.xi),
                length(p.xi_u),
            );
        }
        let _ = writeln!(
            md,
            "\n\\* box-limited: no first minimum of C(x) inside L/2 for some seed, or one at or above L/3 = {:.1}; shown, not fitted.",
            BOX_LIMIT * l
        );
        let thesis = if drag == "pair" {
            ("about 1.2e-3", "about 1/2", "-1/2", "-1/2")
        } else {
            ("about 1.1e-3", "about 1/3", "-1/3", "-1/3")
        };
        let _ = writeln!(md, "\n| fit | here | thesis |\n| --- | --- | --- |");
        match &hb {
            Ok(f) => {
                let _ = writeln!(
                    md,
                    "| sigma_y (k) | {} | {} |",
                    fmt(f.sigma_y, f.sigma_y_error),
                    thesis.0
                );
                let _ = writeln!(md, "| A | {} | |", fmt(f.a, f.a_error));
                let _ = writeln!(
                    md,
                    "| beta | {:.3} +- {:.3} | {} |",
                    f.beta, f.beta_error, thesis.1
                );
                let _ = writeln!(
                    md,
                    "| HB chi2 / dof | {:.2} / {} (gdot {:e} .. {:e}) | |",
                    f.chi2, f.dof, f.rate_min, f.rate_max
                );
            }
            Err(e) => {
                let _ = writeln!(
                    md,
                    "| Herschel-Bulkley | not fitted: {e} | {} , beta {} |",
                    thesis.0, thesis.1
                );
            }
        }
        let exp = |f: &Result<power_law::Fit, String>| {
            f.as_ref().map_or_else(
                |e| format!("n/a ({e})"),
                |f| format!("{:.3} +- {:.3}", f.exponent, f.exponent_error),
            )
        };
        let ranged = |f: &Result<power_law::Fit, String>| {
            f.as_ref().map_or_else(
                |e| format!("n/a ({e})"),
                |f| {
                    format!(
                        "{:.3} +- {:.3} ({} rates)",
                        f.exponent, f.exponent_error, f.points
                    )
                },
            )
        };
        let _ = writeln!(
            md,
            "| xi (C_vy) ~ gdot^a | {} | {} |",
            ranged(&xi_v_fit),
            thesis.2
        );
        let _ = writeln!(
            md,
            "| xi (C_uy, 1%) ~ gdot^a | {} | {} |",
            ranged(&xi_u_fit),
            thesis.2
        );
        let _ = writeln!(md, "| D_e ~ gdot^a | {} | {} |", exp(&de_fit), thesis.3);
        let t: Vec<f64> = t_eff
            .iter()
            .map(|p| p.1)
            .filter(|v| v.is_finite())
            .collect();
        let spread = if t.is_empty() {
            "n/a (needs the HB fit)".into()
        } else {
            let (lo, hi) = t
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                    (a.min(v), b.max(v))
                });
            format!("{lo:.3e} .. {hi:.3e} (max/min {:.2})", hi / lo)
        };
        let _ = writeln!(
            md,
            "| T_eff = D_e (sigma - sigma_y) | {spread} | constant |\n"
        );
        summary.push(json!({
            "drag": drag, "n": n, "l": l, "points": points,
            "herschel_bulkley": hb.as_ref().ok().map(|f: &HbFit| serde_json::to_value(f).expect("serialises")),
            "herschel_bulkley_error": hb.as_ref().err(),
            "xi_exponent": xi_v_fit.as_ref().ok().map(|f| serde_json::to_value(f).expect("serialises")),
            "xi_exponent_error": xi_v_fit.as_ref().err(),
            "xi_u_exponent": xi_u_fit.as_ref().ok().map(|f| serde_json::to_value(f).expect("serialises")),
            "xi_u_exponent_error": xi_u_fit.as_ref().err(),
            "box_limit": BOX_LIMIT * l,
            "d_e_exponent": de_fit.as_ref().ok().map(|f| serde_json::to_value(f).expect("serialises")),
            "t_eff": t_eff,
        }));
    }
    let plot = |stem: &str, p: Plot| write(&out.join(stem), &p);
    plot(
        "flow_curve",
        Plot {
            title: "flow curve",
            x_label: "shear rate",
            y_label: "sigma_xy (k)",
            log_x: true,
            log_y: true,
            series: flow,
        },
    )?;
    plot(
        "xi",
        Plot {
            title: "correlation length",
            x_label: "shear rate",
            y_label: "xi",
            log_x: true,
            log_y: true,
            series: xis,
        },
    )?;
    plot(
        "d_e",
        Plot {
            title: "effective diffusion",
            x_label: "shear rate",
            y_label: "D_e",
            log_x: true,
            log_y: true,
            series: des,
        },
    )?;
    plot(
        "t_eff",
        Plot {
            title: "T_eff = D_e (sigma - sigma_y)",
            x_label: "shear rate",
            y_label: "T_eff",
            log_x: true,
            log_y: true,
            series: teffs,
        },
    )?;
    plot(
        "collapse_xi",
        Plot {
            title: "finite-size collapse",
            x_label: "L gdot^(1/3) (MD), L gdot^(1/2) (PD)",
            y_label: "xi / L",
            log_x: true,
            log_y: true,
            series: collapse,
        },
    )?;
    plot(
        "collapse_d_e",
        Plot {
            title: "finite-size collapse of D_e",
            x_label: "L gdot^(1/3) (MD), L gdot^(1/2) (PD)",
            y_label: "D_e / L",
            log_x: true,
            log_y: true,
            series: collapse_de,
        },
    )?;
    // The families: one curve per rate (the mean over its seeds) of each
    // drag law at its largest size, fast to slow; a rate has one colour (a
    // ramp over the rates), pair drag is dashed.
    let (mut pg, mut cvy, mut msd, mut spec) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let largest = |drag: &str| runs.iter().filter(|r| r.drag == drag).map(|r| r.n).max();
    let mut groups: std::collections::BTreeMap<(String, u64), Vec<&RunSummary>> =
        std::collections::BTreeMap::new();
    for r in runs.iter().filter(|r| Some(r.n) == largest(&r.drag)) {
        groups
            .entry((r.drag.clone(), r.rate.to_bits()))
            .or_default()
            .push(r);
    }
    let mut groups: Vec<Vec<&RunSummary>> = groups.into_values().collect();
    groups.sort_by(|a, b| {
        a[0].drag
            .cmp(&b[0].drag)
            .then(b[0].rate.total_cmp(&a[0].rate))
    });
    let mut rates: Vec<f64> = groups.iter().map(|g| g[0].rate).collect();
    rates.sort_by(|a, b| b.total_cmp(a));
    rates.dedup();
    for seeds in &groups {
        let r = seeds[0];
        let style = Series {
            label: format!(
                "{} N{} gdot {:e} ({} seeds)",
                r.drag,
                r.n,
                r.rate,
                seeds.len()
            ),
            color: Some(crate::plots::ramp(
                rates.iter().position(|&g| g == r.rate).unwrap_or(0),
                rates.len(),
            )),
            dashed: r.drag == "pair",
            ..Default::default()
        };
        // Each seed's four curves, its files read once.
        let curves: Vec<[Vec<(f64, f64)>; 4]> = seeds
            .iter()
            .map(|r| {
                let vf = json_of(&r.dir.join("velocity_field.json"));
                let df = json_of(&r.dir.join("diffusion.json"));
                let (w, m) = (&df["windows"], &df["msd_over_2dgamma"]);
                [
                    p_gamma(&r.dir),
                    pairs(&vf["fields"]["vy"]["correlation_x"]),
                    pairs(&vf["fields"]["vy"]["spectrum_kx"]),
                    (0..w.as_array().map_or(0, Vec::len))
                        .filter_map(|k| Some((w[k].as_f64()?, m[k].as_f64()?)))
                        .collect(),
                ]
            })
            .collect();
        for (k, family) in [&mut pg, &mut cvy, &mut spec, &mut msd]
            .into_iter()
            .enumerate()
        {
            family.push(Series {
                points: mean_curve(&curves.iter().map(|c| c[k].clone()).collect::<Vec<_>>()),
                label: style.label.clone(),
                ..style
            });
        }
    }
    plot(
        "p_gamma",
        Plot {
            title: "P(Gamma)",
            x_label: "Gamma",
            y_label: "P(Gamma)",
            log_x: true,
            log_y: true,
            series: pg,
        },
    )?;
    plot(
        "c_vy",
        Plot {
            title: "C_vy(x) / C_vy(1)",
            x_label: "x",
            y_label: "C_vy(x) / C_vy(1)",
            log_x: false,
            log_y: false,
            series: cvy,
        },
    )?;
    plot(
        "msd",
        Plot {
            title: "<dy^2> / (2 dgamma)",
            x_label: "dgamma",
            y_label: "<dy^2> / (2 dgamma)",
            log_x: true,
            log_y: true,
            series: msd,
        },
    )?;
    plot(
        "spectra",
        Plot {
            title: "S_vy along kx",
            x_label: "kx",
            y_label: "S_vy",
            log_x: true,
            log_y: true,
            series: spec,
        },
    )?;
    let _ = writeln!(md, "## Plots\n");
    for p in PLOTS {
        let _ = writeln!(md, "![{p}]({p}.png)");
    }
    let md_path: PathBuf = out.join("report.md");
    std::fs::write(&md_path, md).map_err(|e| format!("{}: {e}", md_path.display()))?;
    let value =
        json!({ "dir": dir.display().to_string(), "runs": runs.len(), "families": summary });
    let json_path = out.join("report.json");
    std::fs::write(
        &json_path,
        serde_json::to_string_pretty(&value).expect("serialises") + "\n",
    )
    .map_err(|e| format!("{}: {e}", json_path.display()))?;
    Ok(value)
}

#[cfg(test)]
mod tests {
    use super::{BOX_LIMIT, xi_fit};

    #[test]
    fn seeds_average_pointwise_on_one_grid_and_not_across_grids() {
        let a = vec![(1.0, 2.0), (2.0, 4.0)];
        let b = vec![(1.0, 4.0), (2.0, 8.0)];
        assert_eq!(
            super::mean_curve(&[a.clone(), b, vec![]]),
            vec![(1.0, 3.0), (2.0, 6.0)]
        );
        let other = vec![(1.5, 4.0), (2.0, 8.0)];
        assert_eq!(super::mean_curve(&[a.clone(), other]), a);
        assert!(super::mean_curve(&[]).is_empty());
    }

    #[test]
    fn box_limited_lengths_are_left_out_of_the_xi_fit() {
        let l = 40.0;
        // xi = 0.5 gdot^(-1/3) up to the box, then a plateau near L/2.
        let mut points: Vec<(f64, Option<(f64, f64)>)> = [1e-2, 3e-3, 1e-3, 3e-4, 1e-4]
            .iter()
            .map(|&g: &f64| (g, Some((0.5 * g.powf(-1.0 / 3.0), 0.0))))
            .collect();
        points.push((1e-5, Some((0.45 * l, 1.0))));
        points.push((3e-6, Some((f64::NAN, f64::NAN))));
        let fit = xi_fit(&points, l).unwrap();
        assert_eq!(fit.points, 5);
        assert!((fit.exponent + 1.0 / 3.0).abs() < 1e-9, "{fit:?}");
        // Were the plateau fitted, the slope would flatten.
        let all: Vec<(f64, f64, f64)> = points[..6]
            .iter()
            .map(|&(g, x)| (g, x.unwrap().0, 0.05 * x.unwrap().0))
            .collect();
        let flat = crate::power_law::fit(&all).unwrap().exponent;
        assert!(flat > fit.exponent + 0.01, "{flat}");

        let boxed: Vec<(f64, Option<(f64, f64)>)> = [1e-2, 1e-3, 1e-4]
            .iter()
            .map(|&g| (g, Some((BOX_LIMIT * l + 1.0, 0.5))))
            .collect();
        let err = xi_fit(&boxed, l).unwrap_err();
        assert!(err.contains("box-limited"), "{err}");
        assert!(xi_fit(&[(1e-3, None)], l).unwrap_err().contains("no run"));
    }
}
