//! report.md's text: the header, and per family the table of rates and the
//! table of fits beside the thesis's values.

use super::fits::{BOX_LIMIT, FamilyFits};
use crate::power_law;
use crate::runs::RatePoint;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The title, what was read and what was left out, the fit range.
pub(super) fn header(
    md: &mut String,
    dir: &Path,
    runs: usize,
    families: usize,
    unfinished: &[PathBuf],
    degraded: &[PathBuf],
    fit_rates: Option<(f64, f64)>,
) {
    let left_out = |why: &str, dirs: &[PathBuf]| {
        if dirs.is_empty() {
            String::new()
        } else {
            format!(
                " Left out, {why}: {}.",
                dirs.iter()
                    .map(|p| p.file_name().unwrap_or_default().to_string_lossy())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        }
    };
    let _ = writeln!(
        md,
        "# durian report: {}\n\n{} runs in {} families.{}{}\n",
        dir.display(),
        runs,
        families,
        left_out("unfinished", unfinished),
        left_out(
            "degraded (an analyzer missed items of the live stream: see its summary's `missed`)",
            degraded
        ),
    );
    if let Some((lo, hi)) = fit_rates {
        let _ = writeln!(
            md,
            "Fits over gdot {lo:e} .. {hi:e} only (the tables show every rate).\n"
        );
    }
}

/// One family's section: its rates, then its fits.
pub(super) fn family(
    md: &mut String,
    name: &str,
    drag: &str,
    l: f64,
    points: &[RatePoint],
    fits: &FamilyFits,
) {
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
    match &fits.hb {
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
        ranged(&fits.xi_v),
        thesis.2
    );
    let _ = writeln!(
        md,
        "| xi (C_uy, 1%) ~ gdot^a | {} | {} |",
        ranged(&fits.xi_u),
        thesis.2
    );
    let _ = writeln!(md, "| D_e ~ gdot^a | {} | {} |", exp(&fits.d_e), thesis.3);
    let t: Vec<f64> = fits
        .t_eff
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
}
