//! `durian report DIR`: the run directories of a sweep reduced to the
//! thesis's across-run results: the flow curve with its weighted
//! Herschel-Bulkley fit, power laws of xi and D_e against the shear rate
//! (each with its rate range and chi2), T_eff = D_e (sigma - sigma_y), the
//! finite-size collapses, per rate dgamma* and the spectral exponents
//! beside the thesis's values, the fits of every size side by side, and
//! the families of P(Gamma), C_vy, <dy^2>/2dgamma, S_vy(kx), P(|dv_y|) and
//! its gdot^(2/3) collapse, and C'_vy, as PNG + SVG plots and a Markdown
//! report.
//!
//! `fits` fits each (drag, N) family, `tables` writes its text and the
//! table across sizes, `figures` its series against the rate,
//! `curve_families` the curves of the largest size, `costs` what the
//! runs cost. Each run is read
//! through its digest (`runs`), so a study whose logs are gone reports the
//! same.

mod costs;
mod curve_families;
mod figures;
mod fits;
mod protocol;
mod tables;
mod verdicts;

pub use fits::BOX_LIMIT;

use crate::runs::{families, read};
use durian_schema::choices::Drag;
use serde_json::{Value, json};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The plots of series against the rate (stems; each as .png and .svg).
const RATE_PLOTS: [&str; 6] = [
    "flow_curve",
    "xi",
    "d_e",
    "t_eff",
    "collapse_xi",
    "collapse_d_e",
];

/// Every plot the report writes whatever its runs hold (stems; each as
/// .png and .svg); the thesis protocol's come on top where their curves exist.
pub fn plots() -> Vec<&'static str> {
    RATE_PLOTS
        .into_iter()
        .chain(curve_families::PLOTS.iter().map(|p| p.0))
        .collect()
}

/// A plot of the report: its file stem, title, axis labels, whether its
/// (x, y) axes are logarithmic, and its curves.
type Figure<'a> = (
    &'a str,
    &'a str,
    &'a str,
    &'a str,
    (bool, bool),
    Vec<crate::plots::Series>,
);

/// Writes each figure as `out/<stem>.svg` and `.png`.
fn write_figures(out: &Path, figures: Vec<Figure>) -> Result<(), String> {
    for (stem, title, x_label, y_label, (log_x, log_y), series) in figures {
        crate::plots::write(
            &out.join(stem),
            &crate::plots::Plot {
                title,
                x_label,
                y_label,
                log_x,
                log_y,
                series,
            },
        )?;
    }
    Ok(())
}

fn label(drag: Drag, n: u64) -> String {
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
    let mut by_drag: std::collections::BTreeMap<Drag, Vec<(u64, f64, fits::FamilyFits)>> =
        Default::default();
    let mut thesis_md = String::new();
    let mut thesis_json = Vec::new();
    let mut protocols = Vec::new();
    for (&(drag, n), points) in &fams {
        let name = label(drag, n);
        let l = runs
            .iter()
            .find(|r| r.drag == drag && r.n == n)
            .map_or(f64::NAN, |r| r.l);
        let fits = fits::fit_family(points, l, options.fit_rates);
        figures.add(&name, drag, l, points, &fits);
        tables::family(&mut md, &name, drag, l, points, &fits);
        summary.push(fits.json(drag, n, l, points));
        let family_runs: Vec<&crate::runs::RunSummary> =
            runs.iter().filter(|r| r.drag == drag && r.n == n).collect();
        let thesis = protocol::fit_family(drag, l, points, &family_runs, options.fit_rates);
        protocol::section(&mut thesis_md, &name, drag, l, points, &fits, &thesis);
        thesis_json.push(thesis.json(drag, n, l));
        protocols.push((drag, n, l, points.as_slice(), fits.clone(), thesis));
        by_drag.entry(drag).or_default().push((n, l, fits));
    }
    for (drag, rows) in &by_drag {
        let rows: Vec<(u64, f64, &fits::FamilyFits)> =
            rows.iter().map(|(n, l, f)| (*n, *l, f)).collect();
        tables::sizes(&mut md, *drag, &rows);
    }
    let _ = writeln!(
        md,
        "## The thesis's protocol

         The same runs measured the way the thesis measured them, each choice with the passage it follows;          durian's own protocol is the sections above.

{thesis_md}"
    );
    let families: Vec<verdicts::Family> = protocols
        .iter()
        .map(|(drag, n, l, points, f, p)| (*drag, *n, *l, *points, f, p))
        .collect();
    verdicts::table(&mut md, &families);
    let cost = costs::section(&mut md, &runs);
    figures.write(out)?;
    let protocol_plots = curve_families::write_families(&runs, out)?;
    let _ = writeln!(md, "## Plots\n");
    for p in plots().into_iter().chain(protocol_plots) {
        let _ = writeln!(md, "![{p}]({p}.png)");
    }
    let md_path: PathBuf = out.join("report.md");
    std::fs::write(&md_path, md).map_err(|e| format!("{}: {e}", md_path.display()))?;
    let value = json!({
        "dir": dir.display().to_string(), "runs": runs.len(), "families": summary,
        "thesis_protocol": thesis_json, "cost": cost,
    });
    let json_path = out.join("report.json");
    std::fs::write(
        &json_path,
        serde_json::to_string_pretty(&value).expect("serialises") + "\n",
    )
    .map_err(|e| format!("{}: {e}", json_path.display()))?;
    Ok(value)
}
