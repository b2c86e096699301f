//! The plots against the shear rate, one series per family: the flow curve
//! with its Herschel-Bulkley fit, xi, D_e, T_eff and the finite-size
//! collapses of xi and D_e.

use super::fits::FamilyFits;
use crate::plots::Series;
use crate::runs::RatePoint;
use durian_schema::choices::Drag;
use std::path::Path;

/// The series of every family so far.
#[derive(Default)]
pub(super) struct RateFigures {
    flow: Vec<Series>,
    xis: Vec<Series>,
    des: Vec<Series>,
    teffs: Vec<Series>,
    collapse: Vec<Series>,
    collapse_de: Vec<Series>,
}

impl RateFigures {
    /// Adds a family (`name`, of drag law `drag` and box side `l`).
    pub fn add(&mut self, name: &str, drag: Drag, l: f64, points: &[RatePoint], fits: &FamilyFits) {
        let xi_value = |xi: Option<(f64, f64)>| xi.map_or(f64::NAN, |x| x.0);
        self.flow.push(Series {
            label: name.to_owned(),
            points: points.iter().map(|p| (p.rate, p.sigma)).collect(),
            markers: true,
            ..Default::default()
        });
        if points
            .iter()
            .any(|p| p.sigma_total.is_finite() && p.sigma_total != p.sigma)
        {
            self.flow.push(Series {
                label: format!("{name}, sigma_xy + sigma_drag_xy"),
                points: points.iter().map(|p| (p.rate, p.sigma_total)).collect(),
                markers: true,
                ..Default::default()
            });
        }
        if let Ok(f) = &fits.hb {
            let (lo, hi) = (f.rate_min.ln(), f.rate_max.ln());
            let curve = (0..=60)
                .map(|k| (lo + (hi - lo) * k as f64 / 60.0).exp())
                .map(|g| (g, f.sigma_y + f.a * g.powf(f.beta)))
                .collect();
            self.flow.push(Series {
                label: format!("HB fit, beta = {:.2}", f.beta),
                points: curve,
                markers: false,
                ..Default::default()
            });
        }
        self.xis.push(Series {
            label: format!("{name}, C_vy"),
            points: points.iter().map(|p| (p.rate, xi_value(p.xi))).collect(),
            markers: true,
            ..Default::default()
        });
        if points.iter().any(|p| p.xi_u.is_some()) {
            self.xis.push(Series {
                label: format!("{name}, C_uy (1%)"),
                points: points.iter().map(|p| (p.rate, xi_value(p.xi_u))).collect(),
                markers: true,
                ..Default::default()
            });
        }
        self.des.push(Series {
            label: name.to_owned(),
            points: points.iter().map(|p| (p.rate, p.d_e)).collect(),
            markers: true,
            ..Default::default()
        });
        self.teffs.push(Series {
            label: name.to_owned(),
            points: fits.t_eff.clone(),
            markers: true,
            ..Default::default()
        });
        let z = if drag == Drag::Pair { 0.5 } else { 1.0 / 3.0 };
        self.collapse.push(Series {
            label: format!("{name} (L gdot^{z:.2})"),
            points: points
                .iter()
                .map(|p| (l * p.rate.powf(z), xi_value(p.xi) / l))
                .collect(),
            markers: true,
            ..Default::default()
        });
        // D_e ~ xi (the thesis's kinematic relation), so it collapses alike.
        self.collapse_de.push(Series {
            label: format!("{name} (L gdot^{z:.2})"),
            points: points
                .iter()
                .map(|p| (l * p.rate.powf(z), p.d_e / l))
                .collect(),
            markers: true,
            ..Default::default()
        });
    }

    /// Writes the six plots into `out`.
    pub fn write(self, out: &Path) -> Result<(), String> {
        let collapse_x = "L gdot^(1/3) (MD), L gdot^(1/2) (PD)";
        let plots = [
            (
                "flow_curve",
                "flow curve",
                "shear rate",
                "sigma_xy (k)",
                self.flow,
            ),
            ("xi", "correlation length", "shear rate", "xi", self.xis),
            ("d_e", "effective diffusion", "shear rate", "D_e", self.des),
            (
                "t_eff",
                "T_eff = D_e (sigma - sigma_y)",
                "shear rate",
                "T_eff",
                self.teffs,
            ),
            (
                "collapse_xi",
                "finite-size collapse",
                collapse_x,
                "xi / L",
                self.collapse,
            ),
            (
                "collapse_d_e",
                "finite-size collapse of D_e",
                collapse_x,
                "D_e / L",
                self.collapse_de,
            ),
        ];
        super::write_figures(
            out,
            plots
                .into_iter()
                .map(|(stem, title, x, y, series)| (stem, title, x, y, (true, true), series))
                .collect(),
        )
    }
}
