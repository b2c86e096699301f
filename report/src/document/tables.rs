//! report.md's text: the header, and per family the table of rates and the
//! table of fits beside the thesis's values.

use super::fits::{BOX_LIMIT, FamilyFits};
use crate::power_law;
use crate::runs::RatePoint;
use durian_schema::choices::Drag;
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
        "# durian report: {}\n\n{} in {}.{}{}\n",
        dir.display(),
        counted(runs, "run", "runs"),
        counted(families, "family", "families"),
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

/// A power law's exponent with the rates it rests on and its chi2, or why
/// there is none.
pub(super) fn fitted(f: &Result<power_law::Fit, String>) -> String {
    f.as_ref().map_or_else(
        |e| format!("n/a ({e})"),
        |f| {
            format!(
                "{:.3} +- {:.3} ({} rates, gdot {:e} .. {:e}, chi2 {:.2} / {})",
                f.exponent,
                f.exponent_error,
                f.points,
                f.x_min,
                f.x_max,
                f.chi2,
                f.points.saturating_sub(2)
            )
        },
    )
}

/// T_eff's spread over the rates: "lo .. hi (max/min r)".
pub(super) fn t_eff_spread(t_eff: &[(f64, f64)]) -> String {
    let t: Vec<f64> = t_eff
        .iter()
        .map(|p| p.1)
        .filter(|v| v.is_finite())
        .collect();
    if t.is_empty() {
        return "n/a (needs the HB fit)".into();
    }
    let (lo, hi) = t
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    format!("{lo:.3e} .. {hi:.3e} (max/min {:.2})", hi / lo)
}

/// The per-rate spectral exponents and dgamma* of a family, each column
/// headed by the thesis's value.
fn spectra(md: &mut String, drag: Drag, points: &[RatePoint]) {
    let cell = |v: Option<(f64, f64)>| match v {
        None => "-".to_string(),
        Some((v, _)) if v.is_nan() => "n/a".to_string(),
        Some((v, e)) => format!("{v:.2} +- {e:.2}"),
    };
    let star = |p: &RatePoint| match (p.dgamma_star, p.first_lag) {
        (None, _) => "-".to_string(),
        (Some((v, _)), _) if v.is_nan() => "beyond the longest window".to_string(),
        // C'_vy is below 1/e already at the first lag: not resolved.
        (Some((v, _)), Some(lag)) if v < lag => format!("< {lag:.0e} (first lag)"),
        (Some((v, e)), _) => format!("{v:.2e} +- {e:.1e}"),
    };
    let at_1pct = |v: Option<(f64, f64)>| match v {
        None => "-".to_string(),
        Some((v, e)) => format!("{v:.2} +- {e:.2}"),
    };
    let thesis = if drag == Drag::Pair {
        ["", "", "", "-2.7 (below xi)", "", ""]
    } else {
        [
            "1e-2 (gdot <= 1e-4)",
            "1/e (gdot <= 1e-4)",
            "-2",
            "-2.7",
            "0",
            "-0.7",
        ]
    };
    let _ = writeln!(
        md,
        "| gdot | dgamma* (C'_vy = 1/e) | C'_vy(1e-2) | S_vy(kx) | S_uy(kx), 1% | S_eps(kx), 0.1% | S_eps(kx), 1% |\n\
         | --- | --- | --- | --- | --- | --- | --- |\n\
         | thesis | {} | {} | {} | {} | {} | {} |",
        thesis[0], thesis[1], thesis[2], thesis[3], thesis[4], thesis[5]
    );
    for p in points {
        let _ = writeln!(
            md,
            "| {:e} | {} | {} | {} | {} | {} | {} |",
            p.rate,
            star(p),
            at_1pct(p.c_prime_at_1pct),
            cell(p.vy_kx),
            cell(p.uy_kx),
            cell(p.eps_kx_small),
            cell(p.eps_kx),
        );
    }
    let _ = writeln!(
        md,
        "\nExponents are fits of each run's spectrum over the analyzers' k range (fit_kmin .. fit_kmax), combined over seeds. \
         dgamma* reads \"< lag (first lag)\" where C'_vy is below 1/e already at the shortest lag the frames give \
         (an interpolation from C'_vy(0) = 1 would be no measurement); C'_vy(1e-2) tests the thesis's \
         dgamma* = 1e-2 without a threshold (1/e = 0.37 there).\n"
    );
}

/// The fits of every size of one drag law side by side, with the thesis's
/// values (at L = 160) in the last row.
pub(super) fn sizes(md: &mut String, drag: Drag, rows: &[(u64, f64, &FamilyFits)]) {
    let _ = writeln!(
        md,
        "## {drag} drag across sizes\n\n\
         | N (L) | sigma_y | A | beta | xi (C_vy) ~ gdot^a | xi (C_uy, 1%) ~ gdot^a | D_e ~ gdot^a | T_eff |\n\
         | --- | --- | --- | --- | --- | --- | --- | --- |"
    );
    for (n, l, fits) in rows {
        let (sy, a, beta) = match &fits.hb {
            Ok(f) => (
                format!("{:.3e} +- {:.1e}", f.sigma_y, f.sigma_y_error),
                format!("{:.3} +- {:.3}", f.a, f.a_error),
                format!(
                    "{:.3} +- {:.3} (chi2 {:.2} / {}, gdot {:e} .. {:e})",
                    f.beta, f.beta_error, f.chi2, f.dof, f.rate_min, f.rate_max
                ),
            ),
            Err(e) => (format!("n/a ({e})"), "-".into(), "-".into()),
        };
        let _ = writeln!(
            md,
            "| {n} ({l:.0}) | {sy} | {a} | {beta} | {} | {} | {} | {} |",
            fitted(&fits.xi_v),
            fitted(&fits.xi_u),
            fitted(&fits.d_e),
            t_eff_spread(&fits.t_eff),
        );
    }
    let thesis = if drag == Drag::Pair {
        "| thesis (L = 160) | about 1.2e-3 | | about 1/2 | | -1/2 (intermediate rates) | -1/2 above 1e-4 | nearly constant |"
    } else {
        "| thesis (L = 160) | about 1.1e-3 | | about 1/3 | -1/3 | -1/3 (1e-6 .. 1e-4) | -1/3 | constant |"
    };
    let _ = writeln!(md, "{thesis}\n");
}

/// One family's section: its rates, then its fits.
pub(super) fn family(
    md: &mut String,
    name: &str,
    drag: Drag,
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
    let thesis = if drag == Drag::Pair {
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
    let _ = writeln!(
        md,
        "| xi (C_vy) ~ gdot^a | {} | {} |",
        fitted(&fits.xi_v),
        thesis.2
    );
    let _ = writeln!(
        md,
        "| xi (C_uy, 1%) ~ gdot^a | {} | {} |",
        fitted(&fits.xi_u),
        thesis.2
    );
    let _ = writeln!(
        md,
        "| D_e ~ gdot^a | {} | {} |",
        fitted(&fits.d_e),
        thesis.3
    );
    let spread = t_eff_spread(&fits.t_eff);
    let _ = writeln!(
        md,
        "| T_eff = D_e (sigma - sigma_y) | {spread} | constant |\n"
    );
    spectra(md, drag, points);
}

/// `1 run`, `3 runs`.
fn counted(n: usize, one: &str, many: &str) -> String {
    format!("{n} {}", if n == 1 { one } else { many })
}

#[cfg(test)]
mod tests {
    use super::spectra;
    use crate::runs::RatePoint;

    fn point(dgamma_star: f64, first_lag: f64) -> RatePoint {
        RatePoint {
            dgamma_star: Some((dgamma_star, 1e-5)),
            first_lag: Some(first_lag),
            c_prime_at_1pct: Some((0.08, 0.01)),
            ..RatePoint::empty(1e-6)
        }
    }

    #[test]
    fn a_dgamma_star_below_the_first_lag_is_not_given_as_a_number() {
        let mut md = String::new();
        spectra(
            &mut md,
            durian_schema::choices::Drag::Mean,
            &[point(6.8e-4, 1e-3), point(1.09e-2, 1e-3)],
        );
        let rows: Vec<&str> = md.lines().filter(|l| l.starts_with("| 1e-6")).collect();
        assert!(
            rows[0].contains("| < 1e-3 (first lag) | 0.08 +- 0.01 |"),
            "{md}"
        );
        assert!(!rows[0].contains("6.80e-4"), "{md}");
        assert!(rows[1].contains("| 1.09e-2 +- 1.0e-5 |"), "{md}");
    }
}
