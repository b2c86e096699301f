//! `durian report DIR`: the run directories of a sweep reduced to the
//! thesis's across-run results: the flow curve with its weighted
//! Herschel-Bulkley fit, power laws of xi and D_e against the shear rate,
//! T_eff = D_e (sigma - sigma_y), the finite-size collapses, the families
//! of P(Gamma), C_vy, <dy^2>/2dgamma and S_vy(kx), as PNG + SVG plots and a
//! Markdown report with the fits beside the thesis's values.
//!
//! `fits` fits each (drag, N) family, `tables` writes its text, `figures`
//! its series against the rate, `curve_families` the curves of the largest
//! size.

mod curve_families;
mod figures;
mod fits;
mod tables;

pub use fits::BOX_LIMIT;

use crate::runs::{families, read};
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

/// A plot of the report: its file stem, title, axis labels, whether both
/// axes are logarithmic, and its curves.
type Figure<'a> = (
    &'a str,
    &'a str,
    &'a str,
    &'a str,
    bool,
    Vec<crate::plots::Series>,
);

/// Writes each figure as `out/<stem>.svg` and `.png`.
fn write_figures(out: &Path, figures: Vec<Figure>) -> Result<(), String> {
    for (stem, title, x_label, y_label, log, series) in figures {
        crate::plots::write(
            &out.join(stem),
            &crate::plots::Plot {
                title,
                x_label,
                y_label,
                log_x: log,
                log_y: log,
                series,
            },
        )?;
    }
    Ok(())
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
    let crate::runs::Runs {
        finished: runs,
        unfinished,
        degraded,
    } = read(dir)?;
    let fams = families(&runs);
    let mut md = String::new();
    tables::header(
        &mut md,
        dir,
        runs.len(),
        fams.len(),
        &unfinished,
        &degraded,
        options.fit_rates,
    );
    let mut summary = Vec::new();
    let mut figures = figures::RateFigures::default();
    for ((drag, n), points) in &fams {
        let name = label(drag, *n);
        let l = runs
            .iter()
            .find(|r| &r.drag == drag && r.n == *n)
            .map_or(f64::NAN, |r| r.l);
        let fits = fits::fit_family(points, l, options.fit_rates);
        figures.add(&name, drag, l, points, &fits);
        tables::family(&mut md, &name, drag, l, points, &fits);
        summary.push(fits.json(drag, *n, l, points));
    }
    figures.write(out)?;
    curve_families::write_families(&runs, out)?;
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
