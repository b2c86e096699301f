//! The few lines a launch or replay ends with: what became of each process,
//! the run's headline numbers read back from the analyzers' summaries, and
//! where the results, plots and recording are.

use crate::supervise::{Degraded, Report, describe};
use anyhow::anyhow;
use durian_analyzers::framework::{Analyzer, summary};
use durian_sim::terminal_numbers::num;
use std::path::Path;

/// `value ± error`, each as people read it.
fn with_error(value: f64, error: f64) -> String {
    if error > 0.0 && error.is_finite() {
        format!("{} ± {}", num(value), num(error))
    } else {
        num(value)
    }
}

/// Analyzer `A`'s summary in `run_dir`, if it ran (and its file reads).
fn read<A: Analyzer>(run_dir: &Path) -> Option<A::Summary> {
    Some(summary::read::<A>(run_dir).ok()??.summary)
}

/// The headline numbers of the summaries present in `run_dir`, one line
/// each (none for an analyzer that did not run).
pub fn headlines(run_dir: &Path) -> Vec<String> {
    use durian_analyzers::diffusion::Diffusion;
    use durian_analyzers::dissipation::Dissipation;
    use durian_analyzers::rheology::Rheology;
    use durian_analyzers::velocity_field::VelocityField;
    let mut out = Vec::new();
    let window = |w: [f64; 2]| {
        let (from, to) = (
            durian_sim::terminal_numbers::strain(w[0]),
            durian_sim::terminal_numbers::strain(w[1]),
        );
        format!("steady window, strain {from} .. {to}")
    };
    // A run that ended before the steady window has nothing to average.
    if let Some(r) = read::<Rheology>(run_dir) {
        let s = r.sigma_xy;
        out.push(if s.samples == 0 {
            format!("sigma_xy: no samples in the {}", window(r.window))
        } else {
            format!(
                "sigma_xy = {} k/D_S^2 ({})",
                with_error(s.mean, s.error),
                window(r.window)
            )
        });
    }
    if let Some(d) = read::<Dissipation>(run_dir)
        && d.gamma.samples > 0
    {
        let rule = if d.sum_rule_relative_difference.is_finite() {
            format!(
                "; sum rule <Gamma>/(L^2 <sigma_xy>) - 1 = {}",
                with_error(d.sum_rule_relative_difference, d.sum_rule_error)
            )
        } else {
            String::new()
        };
        out.push(format!(
            "<Gamma> = {} k{rule}",
            with_error(d.gamma.mean, d.gamma.error)
        ));
    }
    if let Some(xi) = read::<VelocityField>(run_dir).and_then(|v| v.xi) {
        out.push(format!(
            "xi = {} D_S (first minimum of C_vy along x)",
            num(xi)
        ));
    }
    if let Some(d) = read::<Diffusion>(run_dir)
        && d.d_e.is_finite()
    {
        out.push(format!(
            "D_e = {} D_S^2 per unit strain (plateau of <dy^2>/(2 dgamma))",
            with_error(
                d.d_e,
                if d.d_e_error.is_finite() {
                    d.d_e_error
                } else {
                    0.0
                }
            )
        ));
    }
    out
}

/// The end-of-run summary; an error if any process failed.
pub fn conclude(reports: &[Report], run_dir: &Path) -> anyhow::Result<()> {
    print(reports, run_dir);
    let names = |keep: fn(&Report) -> bool| -> Vec<&str> {
        reports
            .iter()
            .filter(|r| keep(r))
            .map(|r| r.name.as_str())
            .collect()
    };
    let failed = names(|r| !r.ok() && !r.degraded());
    let degraded = names(Report::degraded);
    eprintln!("durian: run directory {}", run_dir.display());
    if failed.is_empty() && !degraded.is_empty() {
        return Err(Degraded {
            names: degraded.join(", "),
            logs: run_dir.join("logs").display().to_string(),
        }
        .into());
    }
    if failed.is_empty() {
        return Ok(());
    }
    let stopped = names(Report::interrupted);
    if stopped.len() == failed.len() {
        let resume = if run_dir.join("checkpoint.bin").exists() {
            format!(
                "; `durian launch --resume --run-dir {}` continues it from its last checkpoint",
                run_dir.display()
            )
        } else {
            String::new()
        };
        return Err(anyhow!(
            "interrupted before its end: {} (what was recorded is kept in {}{resume})",
            stopped.join(", "),
            run_dir.display(),
        ));
    }
    Err(anyhow!(
        "{} process(es) failed: {} (their output is in {})",
        failed.len(),
        failed.join(", "),
        run_dir.join("logs").display()
    ))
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
            Some(_) if r.degraded() => {
                format!("{} DEGRADED (missed items of the live run)", r.name)
            }
            Some(s) if r.interrupted() => format!("{} INTERRUPTED ({})", r.name, describe(&s)),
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
    fn a_process_stopped_by_a_signal_to_stop_is_interrupted_not_failed() {
        use std::os::unix::process::ExitStatusExt;
        use std::process::ExitStatus;
        // Wait statuses as the kernel gives them: a signal in the low bits,
        // an exit code in the second byte.
        let (int, term, kill, code) = (
            ExitStatus::from_raw(libc::SIGINT),
            ExitStatus::from_raw(libc::SIGTERM),
            ExitStatus::from_raw(libc::SIGKILL),
            ExitStatus::from_raw(1 << 8),
        );
        use crate::supervise::interrupted;
        assert!(interrupted(&int) && interrupted(&term));
        assert!(!interrupted(&kill) && !interrupted(&code));
        assert_eq!(describe(&int), "stopped by SIGINT (Ctrl-C) before its end");
        assert_eq!(describe(&kill), "killed by signal 9");
        assert_eq!(describe(&code), "exit code 1");
        let dir = std::env::temp_dir().join(format!("durian-stopped-{}", std::process::id()));
        let report = |name: &str, status, stopped| Report {
            name: name.into(),
            status: Some(status),
            notices: Vec::new(),
            stopped,
        };
        let ok = ExitStatus::from_raw(0);
        // Ctrl-C in the relaxation: the simulator died of it.
        let e = conclude(
            &[report("rheology", ok, false), report("sim", int, false)],
            &dir,
        )
        .unwrap_err();
        assert!(
            e.to_string().starts_with("interrupted before its end: sim"),
            "{e}"
        );
        // Ctrl-C in the shear: the simulator ends its log and exits 1, the
        // analyzers find no steady window; all of it the stop's doing.
        let no_data =
            ExitStatus::from_raw(i32::from(durian_analyzers::framework::EXIT_NO_DATA) << 8);
        let e = conclude(
            &[report("rheology", no_data, true), report("sim", code, true)],
            &dir,
        )
        .unwrap_err();
        assert!(
            e.to_string()
                .starts_with("interrupted before its end: rheology, sim"),
            "{e}"
        );
        // One that failed before the stop, of its own doing, is a failure.
        let e = conclude(
            &[report("rheology", kill, false), report("sim", int, false)],
            &dir,
        )
        .unwrap_err();
        assert!(
            e.to_string()
                .starts_with("2 process(es) failed: rheology, sim"),
            "{e}"
        );
        // Finished before the stop came: fine whatever the stop did later.
        assert!(
            conclude(
                &[report("rheology", ok, true), report("sim", ok, true)],
                &dir
            )
            .is_ok()
        );
    }

    #[test]
    fn a_value_and_its_error_read_short() {
        assert_eq!(with_error(4.123456e-3, 5.1e-5), "4.123e-3 ± 5.1e-5");
        assert_eq!(with_error(5.59, 0.0), "5.59");
    }

    #[test]
    fn headlines_come_from_the_summaries_present() {
        let dir = std::env::temp_dir().join(format!("durian-summary-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // Summaries as the analyzers write them: the typed struct inside
        // the framework's envelope.
        fn write<A: Analyzer>(dir: &Path, summary: A::Summary) {
            let mut v = serde_json::json!({
                "analyzer": A::NAME, "run_id": "r", "complete": true, "units": {}
            });
            let own = serde_json::to_value(summary).unwrap();
            v.as_object_mut()
                .unwrap()
                .extend(own.as_object().unwrap().clone());
            std::fs::write(summary::path::<A>(dir), v.to_string()).unwrap();
        }
        let mean = |mean: f64, error: f64| durian_analyzers::stats::BlockMean {
            mean,
            error,
            block: 4,
            blocks: 16,
            tau: 1.0,
            samples: 64,
        };
        let nothing = mean(f64::NAN, f64::NAN);
        write::<durian_analyzers::rheology::Rheology>(
            &dir,
            durian_analyzers::rheology::Summary {
                window: [0.5, 1.5],
                shear_rate: 1e-3,
                sigma_xy: mean(0.004123, 0.00005),
                sigma_xx: nothing,
                sigma_yy: nothing,
                pressure: nothing,
                energy: nothing,
                sigma_drag_xy: nothing,
                sigma_total_xy: None,
            },
        );
        write::<durian_analyzers::velocity_field::VelocityField>(
            &dir,
            durian_analyzers::velocity_field::Summary {
                window: [0.5, 1.5],
                frames: 10,
                stride: 1,
                shear_rate: 1e-3,
                grid: durian_analyzers::fields::parameters::GridOptions {
                    spacing: 1.0,
                    margin: 0.1,
                    fit_k: (0.1, 1.0),
                },
                xi: Some(5.25),
                transverse_exponent_vy_kx: None,
                transverse_exponent_vx_ky: None,
                tau_angles: Vec::new(),
                fields: None,
                grid_failures: Vec::new(),
                c_prime_vy_eulerian: Vec::new(),
                dgamma_star_eulerian: None,
            },
        );
        let h = headlines(&dir);
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(
            h,
            vec![
                "sigma_xy = 4.123e-3 ± 5e-5 k/D_S^2 (steady window, strain 0.5000 .. 1.5000)"
                    .to_string(),
                "xi = 5.25 D_S (first minimum of C_vy along x)".to_string(),
            ]
        );
    }
}
