//! The families of curves: one curve per rate (the mean over its seeds) of
//! each drag law at its largest size, fast to slow, of P(Gamma), C_vy(x),
//! <dy^2>/(2 dgamma) and S_vy(kx); a rate has one colour (a ramp over the
//! rates), pair drag is dashed.

use crate::plots::Series;
use crate::runs::{RunSummary, summary_of};
use durian_analyzers::field_stats::Pairs;
use durian_analyzers::{diffusion, velocity_field};
use std::collections::BTreeMap;
use std::path::Path;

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

/// A summary's curve without its missing points.
fn measured(points: &Pairs) -> Vec<(f64, f64)> {
    points.iter().filter_map(|&(x, y)| Some((x, y?))).collect()
}

/// A run's four curves: P(Gamma), C_vy(x), S_vy(kx), <dy^2>/(2 dgamma).
fn curves_of(dir: &Path) -> [Vec<(f64, f64)>; 4] {
    let vy = summary_of::<velocity_field::Summary>(dir, "velocity_field")
        .and_then(|v| v.fields?.remove("vy"));
    let correlation = vy
        .as_ref()
        .and_then(|f| f.correlation.as_ref())
        .map_or_else(Vec::new, |c| measured(&c.correlation_x));
    let spectrum = vy
        .as_ref()
        .map_or_else(Vec::new, |f| measured(&f.spectrum_kx));
    let msd = summary_of::<diffusion::Summary>(dir, "diffusion").map_or_else(Vec::new, |d| {
        d.windows
            .iter()
            .zip(&d.msd_over_2dgamma)
            .filter(|(_, m)| m.is_finite())
            .map(|(&w, &m)| (w, m))
            .collect()
    });
    [p_gamma(dir), correlation, spectrum, msd]
}

/// Writes the four family plots of `runs` into `out`.
pub(super) fn write_families(runs: &[RunSummary], out: &Path) -> Result<(), String> {
    let (mut pg, mut cvy, mut msd, mut spec) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let largest = |drag: &str| runs.iter().filter(|r| r.drag == drag).map(|r| r.n).max();
    let mut groups: BTreeMap<(String, u64), Vec<&RunSummary>> = BTreeMap::new();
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
        let curves: Vec<[Vec<(f64, f64)>; 4]> = seeds.iter().map(|r| curves_of(&r.dir)).collect();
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
    let plots = [
        ("p_gamma", "P(Gamma)", "Gamma", "P(Gamma)", true, pg),
        (
            "c_vy",
            "C_vy(x) / C_vy(1)",
            "x",
            "C_vy(x) / C_vy(1)",
            false,
            cvy,
        ),
        (
            "msd",
            "<dy^2> / (2 dgamma)",
            "dgamma",
            "<dy^2> / (2 dgamma)",
            true,
            msd,
        ),
        ("spectra", "S_vy along kx", "kx", "S_vy", true, spec),
    ];
    super::write_figures(out, plots.into())
}

#[cfg(test)]
mod tests {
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
}
