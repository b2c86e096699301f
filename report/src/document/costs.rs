//! report.md's section on what the runs cost: per family and rate the wall
//! time of a run's pipeline and the simulator's work per unit strain, and
//! for the whole sweep its wall time (the union of its runs' sittings), the
//! sum of its runs' wall times and the disk they keep.

use crate::cost::{Cost, union_seconds};
use crate::runs::RunSummary;
use durian_schema::choices::Drag;
use serde_json::{Value, json};
use std::cmp::Reverse;
use std::collections::BTreeMap;
use std::fmt::Write as _;

fn mean(values: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = values.collect();
    v.iter().sum::<f64>() / v.len() as f64
}

fn hours(seconds: f64) -> String {
    format!("{:.2} h", seconds / 3600.0)
}

/// Writes the section and returns its numbers for report.json (Null when
/// no run has a cost record: digests older than it).
pub(super) fn section(md: &mut String, runs: &[RunSummary]) -> Value {
    let with: Vec<(&RunSummary, &Cost)> = runs
        .iter()
        .filter_map(|r| Some((r, r.cost.as_ref()?)))
        .collect();
    let _ = writeln!(md, "## What the runs cost\n");
    if with.is_empty() {
        let _ = writeln!(
            md,
            "Not recorded: these digests are older than the cost record.\n"
        );
        return Value::Null;
    }
    // One row per (drag, N, rate), slow rates last within a family (a
    // positive rate's bits order as the rate does).
    let mut rows: BTreeMap<(Drag, u64, Reverse<u64>), Vec<&Cost>> = BTreeMap::new();
    for (r, c) in &with {
        rows.entry((r.drag, r.n, Reverse(r.rate.to_bits())))
            .or_default()
            .push(c);
    }
    let spans: Vec<(u64, f64)> = with
        .iter()
        .flat_map(|(_, c)| c.sitting_spans.iter().copied())
        .collect();
    let timed: Vec<f64> = with.iter().filter_map(|(_, c)| c.wall_seconds).collect();
    let run_seconds: f64 = timed.iter().sum();
    let wall = union_seconds(&spans);
    let disk: u64 = with.iter().map(|(_, c)| c.disk_bytes).sum();
    let _ = writeln!(
        md,
        "{} of {} runs recorded their wall time. The sweep ran for {} of wall time (the union of its runs' sittings), its runs for {} in all ({:.2} runs at once on average); they keep {:.2} GB on disk. Per run: the wall time of its whole pipeline (packing, shear, analyses) and the simulator's work per unit strain.\n",
        timed.len(),
        runs.len(),
        hours(wall),
        hours(run_seconds),
        if wall > 0.0 {
            run_seconds / wall
        } else {
            f64::NAN
        },
        disk as f64 / 1e9,
    );
    let _ = writeln!(
        md,
        "| drag | N | gdot | runs | integrator, threads | wall per run | evaluations / strain | velocity solves / strain |\n| --- | --- | --- | --- | --- | --- | --- | --- |"
    );
    let mut json_rows = Vec::new();
    let mut families: BTreeMap<(Drag, u64), f64> = BTreeMap::new();
    for (&(drag, n, Reverse(bits)), costs) in &rows {
        let rate = f64::from_bits(bits);
        let per_strain = |f: fn(&Cost) -> f64| {
            mean(
                costs
                    .iter()
                    .filter(|c| c.strain > 0.0)
                    .map(|c| f(c) / c.strain),
            )
        };
        let evals = per_strain(|c| c.evaluations() as f64);
        let solves = per_strain(|c| c.velocity_solves as f64);
        let walls: Vec<f64> = costs.iter().filter_map(|c| c.wall_seconds).collect();
        // NaN where no run of the row recorded its wall time.
        let per_run = mean(walls.iter().copied());
        *families.entry((drag, n)).or_default() += walls.iter().sum::<f64>();
        let first = costs[0];
        let _ = writeln!(
            md,
            "| {} | {} | {:e} | {} | {}, {} | {} | {:.3e} | {} |",
            drag,
            n,
            rate,
            costs.len(),
            first.integrator,
            first.threads,
            if per_run.is_finite() {
                format!("{per_run:.0} s")
            } else {
                "-".into()
            },
            evals,
            if solves > 0.0 {
                format!("{solves:.3e}")
            } else {
                "-".into()
            },
        );
        json_rows.push(json!({
            "drag": drag, "n": n, "rate": rate, "runs": costs.len(),
            "integrator": first.integrator, "threads": first.threads,
            "wall_seconds_per_run": per_run.is_finite().then_some(per_run),
            "evaluations_per_strain": evals,
            "velocity_solves_per_strain": (solves > 0.0).then_some(solves),
        }));
    }
    let _ = writeln!(md, "\nPer family, the wall time of its runs in all:\n");
    for ((drag, n), seconds) in &families {
        let _ = writeln!(md, "- {drag} drag, N = {n}: {}", hours(*seconds));
    }
    let _ = writeln!(md);
    json!({
        "wall_seconds": wall, "run_seconds": run_seconds, "disk_bytes": disk,
        "runs_timed": timed.len(), "rows": json_rows,
        "families": families.iter().map(|((d, n), s)| json!({"drag": d, "n": n, "run_seconds": s})).collect::<Vec<_>>(),
    })
}
