//! A field as a colour map on its own axes, with a colour bar: the
//! viewer's images of maps, correlations and spectra.

use super::{render_png, tick};
use crate::colormap::ColourScale;
use plotters::coord::Shift;
use plotters::prelude::*;

/// A scalar field on a grid that may be oblique: node `(i, j)` sits at
/// `origin + i e1 + j e2`, `values[j * nx + i]`; each node is drawn as its
/// cell (the parallelogram of half steps around it).
pub struct Map<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    /// What the colour bar shows.
    pub value_label: &'a str,
    pub nx: usize,
    pub ny: usize,
    pub values: &'a [f64],
    pub origin: (f64, f64),
    pub e1: (f64, f64),
    pub e2: (f64, f64),
}

fn draw_map<DB: DrawingBackend>(area: DrawingArea<DB, Shift>, m: &Map) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    area.fill(&WHITE).map_err(err)?;
    let scale = ColourScale::of(m.values);
    let (w, _) = area.dim_in_pixel();
    let (main, bar) = area.split_horizontally(w.saturating_sub(125));
    let at = |i: f64, j: f64| {
        (
            m.origin.0 + i * m.e1.0 + j * m.e2.0,
            m.origin.1 + i * m.e1.1 + j * m.e2.1,
        )
    };
    let (nx, ny) = (m.nx as f64, m.ny as f64);
    let corners = [
        at(-0.5, -0.5),
        at(nx - 0.5, -0.5),
        at(-0.5, ny - 0.5),
        at(nx - 0.5, ny - 0.5),
    ];
    let (x0, x1) = range_exact(corners.iter().map(|c| c.0));
    let (y0, y1) = range_exact(corners.iter().map(|c| c.1));
    let mut chart = ChartBuilder::on(&main)
        .caption(m.title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(m.x_label)
        .y_desc(m.y_label)
        .label_style(("sans-serif", 13))
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .draw()
        .map_err(err)?;
    let colour = |v: f64| {
        let c = scale.colour(v);
        (c[3] > 0).then(|| RGBColor(c[0], c[1], c[2]).filled())
    };
    let cells = (0..m.ny).flat_map(|j| (0..m.nx).map(move |i| (i, j)));
    let value = |i: usize, j: usize| m.values.get(j * m.nx + i).copied().unwrap_or(f64::NAN);
    if m.e1.1 == 0.0 && m.e2.0 == 0.0 {
        // Rectangles tile without the seams that filled polygons leave.
        chart
            .draw_series(cells.filter_map(|(i, j)| {
                let (a, b) = (i as f64, j as f64);
                colour(value(i, j))
                    .map(|c| Rectangle::new([at(a - 0.5, b - 0.5), at(a + 0.5, b + 0.5)], c))
            }))
            .map_err(err)?;
    } else {
        chart
            .draw_series(cells.filter_map(|(i, j)| {
                let (a, b) = (i as f64, j as f64);
                colour(value(i, j)).map(|c| {
                    Polygon::new(
                        vec![
                            at(a - 0.5, b - 0.5),
                            at(a + 0.5, b - 0.5),
                            at(a + 0.5, b + 0.5),
                            at(a - 0.5, b + 0.5),
                        ],
                        c,
                    )
                })
            }))
            .map_err(err)?;
    }
    // The colour bar: the scale's range in 200 steps, its values as ticks.
    let (lo, hi) = scale.range();
    let log = matches!(scale, ColourScale::LogViridis { .. });
    let step = |k: usize| {
        let t = k as f64 / 200.0;
        if log {
            lo * (hi / lo).powf(t)
        } else {
            lo + (hi - lo) * t
        }
    };
    let mut builder = ChartBuilder::on(&bar);
    builder
        .margin_top(40)
        .margin_bottom(50)
        .margin_right(12)
        .y_label_area_size(75);
    macro_rules! colour_bar {
        ($chart:expr) => {{
            let mut c = $chart;
            c.configure_mesh()
                .disable_mesh()
                .disable_x_axis()
                .y_desc(if log {
                    format!("{} (log scale)", m.value_label)
                } else {
                    m.value_label.to_string()
                })
                .label_style(("sans-serif", 12))
                // The middle of a symmetric bar is 0, not a rounding residue.
                .y_label_formatter(&|v| {
                    if v.abs() < 1e-9 * (hi - lo) {
                        "0".into()
                    } else {
                        tick(*v)
                    }
                })
                .draw()
                .map_err(err)?;
            c.draw_series((0..200).map(|k| {
                let mid = scale.colour(0.5 * (step(k) + step(k + 1)));
                Rectangle::new(
                    [(0.0, step(k)), (1.0, step(k + 1))],
                    RGBColor(mid[0], mid[1], mid[2]).filled(),
                )
            }))
            .map_err(err)?;
        }};
    }
    if log {
        colour_bar!(
            builder
                .build_cartesian_2d(0.0..1.0, (lo..hi).log_scale())
                .map_err(err)?
        );
    } else {
        colour_bar!(builder.build_cartesian_2d(0.0..1.0, lo..hi).map_err(err)?);
    }
    area.present().map_err(err)?;
    Ok(())
}

/// The smallest and largest of the values (a unit range if there are none).
fn range_exact(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if lo < hi { (lo, hi) } else { (0.0, 1.0) }
}

/// The map as PNG bytes, `size` pixels.
pub fn map_png(m: &Map, size: (u32, u32)) -> Result<Vec<u8>, String> {
    render_png(size, |area| draw_map(area, m))
}
