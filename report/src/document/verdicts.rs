//! The verdict table: each claim of the thesis with its value by durian's
//! protocol, by the thesis's, the thesis's own value, and whether it holds.
//!
//! The rule, the same for every row: a value holds when it is within two
//! of its errors of the thesis's plus a tolerance for how the thesis gives
//! it ("about": 10% of an amount; 0.05 of an exponent read off a log-log
//! plot). A fixed exponent holds when fixing it costs chi2 less than 4 over
//! the free fit (two standard errors, one degree of freedom). A flat T_eff
//! holds when its max/min over the rates is at most 1.2. A claim made over
//! several rates holds when it holds at each of them.

use super::fits::FamilyFits;
use super::protocol::{ProtocolFits, thesis_beta, thesis_sigma_y};
use crate::power_law;
use crate::runs::RatePoint;
use durian_schema::choices::Drag;
use std::fmt::Write as _;

/// A measured value with its error, or why there is none.
pub(super) type Measured = Result<(f64, f64), String>;

/// How a claim is given, which sets its tolerance.
#[derive(Clone, Copy)]
pub(super) enum Kind {
    Amount,
    Exponent,
}

pub(super) fn holds(v: &Measured, thesis: f64, kind: Kind) -> &'static str {
    match v {
        Err(_) => "cannot be tested",
        Ok((v, _)) if !v.is_finite() => "cannot be tested",
        Ok((v, e)) => {
            let tol = match kind {
                Kind::Amount => 0.1 * thesis.abs(),
                Kind::Exponent => 0.05,
            };
            if (v - thesis).abs() <= 2.0 * e.abs() + tol {
                "holds"
            } else {
                "does not hold"
            }
        }
    }
}

/// How far from the thesis, in errors.
fn tension(v: &Measured, thesis: f64) -> String {
    match v {
        Ok((v, e)) if v.is_finite() && *e > 0.0 => format!("{:+.1} errors", (v - thesis) / e),
        _ => "-".into(),
    }
}

fn cell(v: &Measured) -> String {
    match v {
        Ok((v, e)) if v.abs() < 0.1 && (*v != 0.0 || e.abs() < 0.1) => {
            format!("{v:.3e} +- {e:.1e}")
        }
        Ok((v, e)) => format!("{v:.3} +- {e:.3}"),
        Err(e) => format!("n/a ({e})"),
    }
}

fn exponent(f: &Result<power_law::Fit, String>) -> Measured {
    f.as_ref()
        .map(|f| (f.exponent, f.exponent_error))
        .map_err(|e| e.clone())
}

/// A claim made at several rates: each rate's (gdot, (value, error)).
pub(super) type PerRate = Result<Vec<(f64, (f64, f64))>, String>;

/// The measured values of the rates in `rates` (inclusive).
fn over_rates(values: &[(f64, Option<(f64, f64)>)], rates: (f64, f64)) -> PerRate {
    let v: Vec<(f64, (f64, f64))> = values
        .iter()
        .filter(|p| p.0 >= rates.0 * (1.0 - 1e-9) && p.0 <= rates.1 * (1.0 + 1e-9))
        .filter_map(|p| Some((p.0, p.1?)))
        .filter(|p| p.1.0.is_finite())
        .collect();
    if v.is_empty() {
        return Err(if rates.0 == rates.1 {
            format!("not measured at {:e}", rates.0)
        } else if rates.0 <= 0.0 {
            if rates.1.is_finite() {
                format!("no rate at or below {:e} has it", rates.1)
            } else {
                "no rate has it".into()
            }
        } else {
            format!("no rate in {:e} .. {:e} has it", rates.0, rates.1)
        });
    }
    Ok(v)
}

/// A row of a claim that holds at every rate or does not: the range of the
/// values, and the rate furthest from the thesis in errors.
fn rates_row(claim: &str, thesis: f64, kind: Kind, durian: PerRate, protocol: PerRate) -> Row {
    let show = |v: &PerRate| match v {
        Err(e) => format!("n/a ({e})"),
        Ok(v) if v.len() == 1 => cell(&Ok(v[0].1)),
        Ok(v) => {
            let (lo, hi) = v
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                    (a.min(p.1.0), b.max(p.1.0))
                });
            let f = |x: f64| {
                if x.abs() < 0.1 {
                    format!("{x:.2e}")
                } else {
                    format!("{x:.2}")
                }
            };
            format!("{} .. {} over {} rates", f(lo), f(hi), v.len())
        }
    };
    let verdict = |v: &PerRate| match v {
        Err(_) => "cannot be tested",
        Ok(v) if v.iter().all(|p| holds(&Ok(p.1), thesis, kind) == "holds") => "holds",
        Ok(_) => "does not hold",
    };
    let worst = |v: &PerRate| match v {
        Ok(v) => v
            .iter()
            .filter(|p| p.1.1 > 0.0)
            .max_by(|a, b| {
                ((a.1.0 - thesis) / a.1.1)
                    .abs()
                    .total_cmp(&((b.1.0 - thesis) / b.1.1).abs())
            })
            .map_or("-".into(), |p| match kind {
                // An amount's errors can be tiny beside how far it is: say how far.
                Kind::Amount => format!("{:+.0}% at {:e}", (p.1.0 / thesis - 1.0) * 100.0, p.0),
                Kind::Exponent => format!("{} at {:e}", tension(&Ok(p.1), thesis), p.0),
            }),
        Err(_) => "-".into(),
    };
    Row {
        claim: claim.into(),
        thesis: match kind {
            Kind::Amount => format!("{thesis:.1e}"),
            Kind::Exponent => format!("{thesis:.2}"),
        },
        durian: show(&durian),
        protocol: show(&protocol),
        verdict: format!("{} / {}", verdict(&durian), verdict(&protocol)),
        tension: format!("{} / {}", worst(&durian), worst(&protocol)),
    }
}

/// A measurement durian's own protocol does not make.
fn not_durian() -> Measured {
    Err("not in durian's protocol".into())
}

/// The thesis's protocol as far as a digest allows: the first of `ways`
/// that was measured (version 1 digests lack the pooled spectra).
fn first_of(ways: &[Option<(f64, f64)>]) -> Option<(f64, f64)> {
    ways.iter().flatten().next().copied()
}

/// One row: the claim, the thesis's value, and each protocol's value.
struct Row {
    claim: String,
    thesis: String,
    durian: String,
    protocol: String,
    verdict: String,
    tension: String,
}

/// A row of a value against the thesis's number.
fn value_row(claim: &str, thesis: f64, kind: Kind, durian: Measured, protocol: Measured) -> Row {
    Row {
        claim: claim.into(),
        thesis: match kind {
            Kind::Amount => format!("{thesis:.1e}"),
            Kind::Exponent => format!("{thesis:.2}"),
        },
        verdict: format!(
            "{} / {}",
            holds(&durian, thesis, kind),
            holds(&protocol, thesis, kind)
        ),
        tension: format!(
            "{} / {}",
            tension(&durian, thesis),
            tension(&protocol, thesis)
        ),
        durian: cell(&durian),
        protocol: cell(&protocol),
    }
}

/// The rows of one drag law's family (its largest size).
fn rows(drag: Drag, points: &[RatePoint], durian: &FamilyFits, p: &ProtocolFits) -> Vec<Row> {
    let sy = thesis_sigma_y(drag);
    let beta = thesis_beta(drag);
    let sigma = |f: &Result<crate::herschel_bulkley::HbFit, String>| -> Measured {
        f.as_ref()
            .map(|f| (f.sigma_y, f.sigma_y_error))
            .map_err(|e| e.clone())
    };
    let halve = |m: Measured| m.map(|(v, e)| (v / 2.0, e / 2.0));
    // Pair drag's thesis flow curve is the whole stress where measured.
    let stress = p.total.as_ref().unwrap_or(&p.elastic);
    let flat = stress
        .flattest
        .as_ref()
        .map(|f| (f.sigma_y, f.sigma_y_error))
        .map_err(|e| e.clone());
    let mut out = vec![
        value_row(
            "sigma_y",
            sy,
            Kind::Amount,
            sigma(&durian.hb),
            sigma(&stress.fixed),
        ),
        value_row(
            "sigma_y, k/2 reading (our sigma_y / 2)",
            sy,
            Kind::Amount,
            halve(sigma(&durian.hb)),
            halve(sigma(&stress.fixed)),
        ),
        value_row(
            "sigma_y from the flattest T_eff",
            sy,
            Kind::Amount,
            not_durian(),
            flat.clone(),
        ),
        value_row(
            "sigma_y from the flattest T_eff, k/2 reading",
            sy,
            Kind::Amount,
            not_durian(),
            halve(flat),
        ),
    ];
    let free_beta: Measured = stress
        .free
        .as_ref()
        .map(|f| (f.beta, f.beta_error))
        .map_err(|e| e.clone());
    let durian_beta: Measured = durian
        .hb
        .as_ref()
        .map(|f| (f.beta, f.beta_error))
        .map_err(|e| e.clone());
    out.push(Row {
        claim: "beta".into(),
        thesis: format!("{beta:.2}"),
        durian: cell(&durian_beta),
        protocol: format!(
            "{} (fixing {beta:.2}: chi2 {})",
            cell(&free_beta),
            stress.delta_chi2.map_or("-".into(), |d| format!("+{d:.1}"))
        ),
        verdict: format!(
            "{} / {}",
            holds(&durian_beta, beta, Kind::Exponent),
            match stress.delta_chi2 {
                None => "cannot be tested",
                Some(d) if d < 4.0 => "holds",
                Some(_) => "does not hold",
            }
        ),
        tension: format!(
            "{} / chi2 +{}",
            tension(&durian_beta, beta),
            stress.delta_chi2.map_or("-".into(), |d| format!("{d:.1}"))
        ),
    });
    let xi_exp = if drag == Drag::Pair { -0.5 } else { -1.0 / 3.0 };
    if drag != Drag::Pair {
        out.push(value_row(
            "xi (C_vy) ~ gdot^a",
            xi_exp,
            Kind::Exponent,
            exponent(&durian.xi_v),
            exponent(&p.xi_v),
        ));
    }
    out.push(value_row(
        "xi (C_uy, 1%) ~ gdot^a",
        xi_exp,
        Kind::Exponent,
        exponent(&durian.xi_u),
        exponent(&p.xi_u),
    ));
    out.push(value_row(
        "D_e ~ gdot^a",
        xi_exp,
        Kind::Exponent,
        exponent(&durian.d_e),
        exponent(&p.d_e),
    ));
    let spread_durian = {
        let t: Vec<f64> = durian
            .t_eff
            .iter()
            .map(|p| p.1)
            .filter(|v| v.is_finite())
            .collect();
        let (lo, hi) = t
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        (!t.is_empty()).then(|| if lo > 0.0 { hi / lo } else { f64::INFINITY })
    };
    let spread_protocol = stress.flattest.as_ref().ok().map(|f| f.spread);
    let flat_verdict = |s: Option<f64>| match s {
        None => "cannot be tested",
        Some(s) if s <= 1.2 => "holds",
        Some(_) => "does not hold",
    };
    let spread_cell = |s: Option<f64>| s.map_or("-".into(), |s| format!("max/min {s:.2}"));
    out.push(Row {
        claim: "T_eff = D_e (sigma - sigma_y) constant".into(),
        thesis: "constant".into(),
        durian: format!("{} (free HB sigma_y)", spread_cell(spread_durian)),
        protocol: format!("{} (flattest sigma_y)", spread_cell(spread_protocol)),
        verdict: format!(
            "{} / {}",
            flat_verdict(spread_durian),
            flat_verdict(spread_protocol)
        ),
        tension: "-".into(),
    });
    if drag != Drag::Pair {
        let slow = (0.0, 1e-4);
        let per_rate = |f: fn(&RatePoint) -> Option<(f64, f64)>| -> Vec<(f64, Option<(f64, f64)>)> {
            points.iter().map(|q| (q.rate, f(q))).collect()
        };
        out.push(rates_row(
            "dgamma* = 1e-2 (gdot <= 1e-4)",
            1e-2,
            Kind::Amount,
            over_rates(&per_rate(|q| q.dgamma_star), slow),
            over_rates(&per_rate(|q| q.dgamma_star_eulerian), slow),
        ));
        let spectra = |pick: fn(&super::protocol::SpectrumRow) -> Option<(f64, f64)>,
                       rates: (f64, f64)| {
            over_rates(
                &p.spectra
                    .iter()
                    .map(|r| (r.rate, pick(r)))
                    .collect::<Vec<_>>(),
                rates,
            )
        };
        out.push(rates_row(
            "S_vy(kx) ~ k^-2 (gdot <= 1e-4)",
            -2.0,
            Kind::Exponent,
            spectra(|r| r.vy[0], slow),
            spectra(|r| first_of(&[r.vy[2], r.vy[1]]), slow),
        ));
        out.push(rates_row(
            "S_uy(kx) ~ k^-2.7, 1% (gdot <= 1e-4)",
            -2.7,
            Kind::Exponent,
            spectra(|r| r.uy[0], slow),
            spectra(|r| first_of(&[r.uy[2], r.uy[1]]), slow),
        ));
        // Fig 4.14a, at gdot = 1e-5: "from zero at dgamma = 0.1% to 0.7 at 1%".
        let at = (1e-5, 1e-5);
        out.push(rates_row(
            "S_eps(kx) flat (exponent 0), 0.1% (gdot = 1e-5)",
            0.0,
            Kind::Exponent,
            spectra(|r| r.eps_small[0], at),
            spectra(|r| first_of(&[r.eps_small[3], r.eps_small[2]]), at),
        ));
        out.push(rates_row(
            "S_eps(kx) ~ k^-0.7, 1% (gdot = 1e-5)",
            -0.7,
            Kind::Exponent,
            spectra(|r| r.eps[0], at),
            spectra(|r| first_of(&[r.eps[3], r.eps[2]]), at),
        ));
    } else {
        let all = (0.0, f64::INFINITY);
        let spectra = |pick: fn(&super::protocol::SpectrumRow) -> Option<(f64, f64)>| {
            over_rates(
                &p.spectra
                    .iter()
                    .map(|r| (r.rate, pick(r)))
                    .collect::<Vec<_>>(),
                all,
            )
        };
        out.push(rates_row(
            "S_uy(kx) ~ k^-2.7 below xi, 1%",
            -2.7,
            Kind::Exponent,
            spectra(|r| r.uy[0]),
            spectra(|r| first_of(&[r.uy[2], r.uy[1]])),
        ));
    }
    out
}

/// One family for the verdicts: (drag, N, L, rates, durian's fits, the
/// thesis protocol's fits).
pub(super) type Family<'a> = (
    Drag,
    u64,
    f64,
    &'a [RatePoint],
    &'a FamilyFits,
    &'a ProtocolFits,
);

/// One size's series: (L, [(gdot, y, error)]).
pub(super) type SizeSeries = (f64, Vec<(f64, f64, f64)>);

/// How well `y / L` against `x = L gdot^(-z)` of several sizes falls on one
/// curve: every point of a larger size inside a smaller size's x range is
/// compared with that size's curve there (log-log interpolation); the
/// answer is the worst relative deviation, in units of "10% plus two
/// relative errors" (at most 1 holds, as for an amount), with the number of
/// points compared. `sizes`: (L, [(gdot, y, error)]).
pub(super) fn collapse(sizes: &[SizeSeries], z: f64) -> Result<(f64, usize), String> {
    let scaled: Vec<Vec<(f64, f64, f64)>> = sizes
        .iter()
        .map(|(l, pts)| {
            let mut v: Vec<(f64, f64, f64)> = pts
                .iter()
                .filter(|p| p.1.is_finite() && p.1 > 0.0)
                .map(|&(g, y, e)| (l * g.powf(-z), y / l, e / l))
                .collect();
            v.sort_by(|a, b| a.0.total_cmp(&b.0));
            v
        })
        .collect();
    let (mut worst, mut compared) = (0.0f64, 0);
    for (a, small) in scaled.iter().enumerate() {
        for large in scaled.iter().skip(a + 1) {
            for &(x, y, e) in large {
                let Some(i) = small.iter().position(|p| p.0 >= x) else {
                    continue;
                };
                let (x1, y1, e1) = small[i];
                let (y0, e0) = if x1 == x {
                    (y1, e1)
                } else if i == 0 {
                    continue;
                } else {
                    let (xa, ya, ea) = small[i - 1];
                    let t = (x.ln() - xa.ln()) / (x1.ln() - xa.ln());
                    (
                        (ya.ln() + t * (y1.ln() - ya.ln())).exp(),
                        ea + t * (e1 - ea),
                    )
                };
                let relative = (y / y0 - 1.0).abs();
                let allowed = 0.1 + 2.0 * ((e / y).powi(2) + (e0 / y0).powi(2)).sqrt();
                worst = worst.max(relative / allowed);
                compared += 1;
            }
        }
    }
    if compared == 0 {
        return Err("no two sizes overlap in L gdot^-z".into());
    }
    Ok((worst, compared))
}

/// The row of a collapse by each protocol.
fn collapse_row(
    claim: &str,
    durian: Result<(f64, usize), String>,
    protocol: Result<(f64, usize), String>,
) -> Row {
    let show = |c: &Result<(f64, usize), String>| match c {
        Ok((w, n)) => format!("worst {w:.2} of allowed over {n} points"),
        Err(e) => format!("n/a ({e})"),
    };
    let verdict = |c: &Result<(f64, usize), String>| match c {
        Ok((w, _)) if *w <= 1.0 => "holds",
        Ok(_) => "does not hold",
        Err(_) => "cannot be tested",
    };
    Row {
        claim: claim.into(),
        thesis: "one curve".into(),
        durian: show(&durian),
        protocol: show(&protocol),
        verdict: format!("{} / {}", verdict(&durian), verdict(&protocol)),
        tension: "-".into(),
    }
}

/// The verdict table of each drag law at its largest size, with the
/// collapses from every size of `families`.
pub(super) fn table(md: &mut String, families: &[Family]) {
    let _ = writeln!(
        md,
        "## Verdicts\n\n\
         Each claim of the thesis at the largest size of each drag law here, by durian's protocol and by the thesis's \
         (\"a / b\" in the verdict and tension columns: durian's / the thesis's protocol). A value holds when it is within two \
         of its errors of the thesis's plus 10% of an amount or 0.05 of an exponent; a fixed beta holds when fixing it costs \
         chi2 < 4 over the free fit; T_eff is constant when its max/min is at most 1.2; a claim over several rates holds when it holds at each (its tension: the rate furthest off). Spectra by the thesis's protocol are pooled, in its window, \
         S_eps by spectral derivatives; where a digest predates the pooled spectra (version 1), the per-frame ones in that window. A collapse (plots collapse_xi, \
         collapse_d_e) holds when every point of a larger size lies within 10% plus two errors of a smaller size's curve at \
         the same L gdot^(1/3) (mean drag) or L gdot^(1/2) (pair drag); \"worst\" is the largest deviation in units of that.\n"
    );
    let largest = families
        .iter()
        .filter(|f| !families.iter().any(|g| g.0 == f.0 && g.1 > f.1));
    for (drag, n, l, points, durian, p) in largest {
        let z = if *drag == Drag::Pair {
            -0.5
        } else {
            -1.0 / 3.0
        };
        // Each size's (L, [(gdot, y, error)]) of one quantity, points kept by `keep`.
        let sizes = |value: fn(&RatePoint) -> Option<(f64, f64)>, keep: &dyn Fn(f64) -> bool| {
            families
                .iter()
                .filter(|f| f.0 == *drag)
                .map(|f| {
                    let pts =
                        f.3.iter()
                            .filter_map(|q| value(q).map(|(v, e)| (q.rate, v, e)))
                            .filter(|p| keep(p.1))
                            .collect();
                    (f.2, pts)
                })
                .collect::<Vec<_>>()
        };
        let any = |_: f64| true;
        let long = |xi: f64| xi >= super::protocol::XI_MIN;
        let mut collapses = Vec::new();
        if *drag != Drag::Pair {
            collapses.push(collapse_row(
                "xi (C_vy) / L is one curve of L gdot^(1/3)",
                collapse(&sizes(|q| q.xi, &any), z),
                collapse(&sizes(|q| q.xi, &long), z),
            ));
        }
        let d_e = |q: &RatePoint| Some((q.d_e, q.d_e_error));
        let c = collapse(&sizes(d_e, &any), z);
        collapses.push(collapse_row(
            if *drag == Drag::Pair {
                "D_e / L is one curve of L gdot^(1/2)"
            } else {
                "D_e / L is one curve of L gdot^(1/3)"
            },
            c.clone(),
            c,
        ));
        let _ = writeln!(
            md,
            "### {drag} drag, N = {n} (L = {l:.0})\n\n\
             | claim | thesis | durian's protocol | the thesis's protocol | holds? | tension |\n\
             | --- | --- | --- | --- | --- | --- |"
        );
        for r in rows(*drag, points, durian, p).into_iter().chain(collapses) {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} |",
                r.claim, r.thesis, r.durian, r.protocol, r.verdict, r.tension
            );
        }
        md.push('\n');
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_value_holds_within_two_errors_and_the_thesis_s_tolerance() {
        assert_eq!(holds(&Ok((1.2e-3, 0.02e-3)), 1.1e-3, Kind::Amount), "holds");
        assert_eq!(
            holds(&Ok((2.2e-3, 0.1e-3)), 1.1e-3, Kind::Amount),
            "does not hold"
        );
        assert_eq!(
            holds(&Ok((-0.42, 0.01)), -1.0 / 3.0, Kind::Exponent),
            "does not hold"
        );
        assert_eq!(
            holds(&Ok((-0.36, 0.01)), -1.0 / 3.0, Kind::Exponent),
            "holds"
        );
        assert_eq!(
            holds(&Ok((-0.40, 0.01)), -0.5, Kind::Exponent),
            "does not hold"
        );
        assert_eq!(
            holds(&Err("none".into()), -0.5, Kind::Exponent),
            "cannot be tested"
        );
        assert_eq!(
            holds(&Ok((f64::NAN, 0.1)), -0.5, Kind::Exponent),
            "cannot be tested"
        );
    }

    #[test]
    fn lengths_of_one_scaling_function_collapse_and_a_wrong_exponent_does_not() {
        // xi = L f(L gdot^(1/3)), f(x) = 1 / (1 / 0.45 + x): the box plateau
        // 0.45 L at slow rates, gdot^(-1/3) at fast ones.
        let rates = [1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 3e-6, 1e-6];
        let family = |l: f64| {
            let pts = rates
                .iter()
                .map(|&g: &f64| (g, l / (1.0 / 0.45 + l * g.powf(1.0 / 3.0)), 0.001 * l))
                .collect();
            (l, pts)
        };
        let one = [family(40.0), family(80.0), family(160.0)];
        let (worst, n) = collapse(&one, -1.0 / 3.0).unwrap();
        // (Interpolating a curved f between rates costs a little.)
        assert!(worst < 0.1 && n > 10, "{worst} over {n}");
        // Scaled with the wrong exponent the sizes spread apart.
        let (worst, _) = collapse(&one, -0.5).unwrap();
        assert!(worst > 1.0, "{worst}");
        assert!(collapse(&one[..1], -1.0 / 3.0).is_err());
    }

    #[test]
    fn a_claim_over_rates_reads_only_those_rates_and_holds_only_at_every_one() {
        let v = [
            (1e-2, Some((5.0, 0.1))),
            (1e-4, Some((1.0, 0.1))),
            (1e-5, Some((3.0, 0.1))),
            (1e-6, None),
        ];
        let got = over_rates(&v, (0.0, 1e-4)).unwrap();
        assert_eq!(got, vec![(1e-4, (1.0, 0.1)), (1e-5, (3.0, 0.1))]);
        // Every rate must hold: one that does not decides the claim.
        let row = rates_row(
            "x",
            1.0,
            Kind::Amount,
            Ok(got),
            Ok(vec![(1e-4, (1.05, 0.1))]),
        );
        assert_eq!(row.verdict, "does not hold / holds");
        assert!(row.tension.starts_with("+200% at 1e-5"), "{}", row.tension);
        assert!(over_rates(&v, (1e-7, 1e-7)).is_err());
    }
}
