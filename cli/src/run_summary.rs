//! The few lines a launch or replay ends with: what became of each process,
//! the run's headline numbers read back from the analyzers' summaries, and
//! where the results, plots and recording are.

use crate::supervise::{Report, describe};
use durian_sim::human::num;
use serde_json::Value;
use std::path::Path;

/// `value ± error`, each as people read it.
fn with_error(value: f64, error: f64) -> String {
    if error > 0.0 && error.is_finite() {
        format!("{} ± {}", num(value), num(error))
    } else {
        num(value)
    }
}

fn read(run_dir: &Path, analyzer: &str) -> Option<Value> {
    let text = std::fs::read_to_string(run_dir.join(format!("{analyzer}.json"))).ok()?;
    serde_json::from_str(&text).ok()
}

fn number(v: &Value, path: &[&str]) -> Option<f64> {
    path.iter().try_fold(v, |v, k| v.get(k))?.as_f64()
}

/// A block mean's `(mean, error)` under `key`.
fn mean_error(v: &Value, key: &str) -> Option<(f64, f64)> {
    Some((number(v, &[key, "mean"])?, number(v, &[key, "error"])?))
}

/// The headline numbers of the summaries present in `run_dir`, one line
/// each (none for an analyzer that did not run).
pub fn headlines(run_dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let window = |s: &Value| {
        s["window"]
            .as_array()
            .map(|w| format!("steady window, strain {} .. {}", w[0], w[1]))
            .unwrap_or_default()
    };
    // A run that ended before the steady window has nothing to average.
    let empty = |s: &Value, key: &str| number(s, &[key, "samples"]) == Some(0.0);
    if let Some(r) = read(run_dir, "rheology")
        && let Some((m, e)) = mean_error(&r, "sigma_xy")
    {
        out.push(if empty(&r, "sigma_xy") {
            format!("sigma_xy: no samples in the {}", window(&r))
        } else {
            format!("sigma_xy = {} k/D_S^2 ({})", with_error(m, e), window(&r))
        });
    }
    if let Some(d) = read(run_dir, "dissipation")
        && let Some((m, e)) = mean_error(&d, "gamma")
        && !empty(&d, "gamma")
    {
        let rule = match (
            number(&d, &["sum_rule_relative_difference"]),
            number(&d, &["sum_rule_error"]),
        ) {
            (Some(r), Some(e)) => format!(
                "; sum rule <Gamma>/(L^2 <sigma_xy>) - 1 = {}",
                with_error(r, e)
            ),
            _ => String::new(),
        };
        out.push(format!("<Gamma> = {} k{rule}", with_error(m, e)));
    }
    if let Some(v) = read(run_dir, "velocity_field")
        && let Some(xi) = number(&v, &["xi"])
    {
        out.push(format!(
            "xi = {} D_S (first minimum of C_vy along x)",
            num(xi)
        ));
    }
    if let Some(d) = read(run_dir, "diffusion")
        && let Some(de) = number(&d, &["d_e"])
    {
        out.push(format!(
            "D_e = {} D_S^2 per unit strain (plateau of <dy^2>/(2 dgamma))",
            with_error(de, number(&d, &["d_e_error"]).unwrap_or(0.0))
        ));
    }
    out
}

/// Prints the end-of-run summary.
pub fn print(reports: &[Report], run_dir: &Path) {
    // The source (started last, after its consumers) first.
    let outcome: Vec<String> = reports
        .iter()
        .rev()
        .take(1)
        .chain(reports.iter().take(reports.len().saturating_sub(1)))
        .map(|r| match r.status {
            Some(s) if s.success() => format!("{} ok", r.name),
            Some(s) => format!("{} FAILED ({})", r.name, describe(&s)),
            None => format!("{} did not exit", r.name),
        })
        .collect();
    eprintln!("durian: {}", outcome.join(", "));
    for line in headlines(run_dir) {
        eprintln!("  {line}");
    }
    eprintln!(
        "  results: {}/<analyzer>.json (summaries) and <analyzer>.mcap (every result)",
        run_dir.display()
    );
    let plots = run_dir.join("plots");
    if plots.is_dir() {
        eprintln!(
            "  plots: {}/ (PNG, the viewer's last rendering of each curve and map)",
            plots.display()
        );
    }
    let rrd = run_dir.join("view.rrd");
    if rrd.is_file() {
        eprintln!(
            "  recording: {} (open it with `rerun {}`)",
            rrd.display(),
            rrd.display()
        );
    }
    for r in reports {
        for n in &r.notices {
            eprintln!("  {n}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_value_and_its_error_read_short() {
        assert_eq!(with_error(4.123456e-3, 5.1e-5), "4.123e-3 ± 5.1e-5");
        assert_eq!(with_error(5.59, 0.0), "5.59");
    }

    #[test]
    fn headlines_come_from_the_summaries_present() {
        let dir = std::env::temp_dir().join(format!("durian-summary-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(
            dir.join("rheology.json"),
            r#"{"window": [0.5, 1.5], "sigma_xy": {"mean": 0.004123, "error": 0.00005}}"#,
        )
        .unwrap();
        std::fs::write(dir.join("velocity_field.json"), r#"{"xi": 5.25}"#).unwrap();
        let h = headlines(&dir);
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(
            h,
            vec![
                "sigma_xy = 4.123e-3 ± 5e-5 k/D_S^2 (steady window, strain 0.5 .. 1.5)".to_string(),
                "xi = 5.25 D_S (first minimum of C_vy along x)".to_string(),
            ]
        );
    }
}
