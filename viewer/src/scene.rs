//! The particles and the cell of a frame, and the frame's scalars as time
//! series. Display coordinates are (x, -y): Rerun's 2D views point y down,
//! and the shear must read as "top moves right".

use durian_report::colormap::{Rgba, diverging, quantile, viridis};
use durian_schema::v1::Frame;

pub use durian_schema::viewer_options::ColorBy;

/// Colours for every particle and the legend text saying what they mean.
pub fn colors(f: &Frame, by: ColorBy) -> (Vec<Rgba>, String) {
    let n = f.x.len();
    let value = |i: usize| match by {
        ColorBy::Vx => f.vx.get(i).copied().unwrap_or(0.0),
        ColorBy::Vy => f.vy.get(i).copied().unwrap_or(0.0),
        ColorBy::Speed => {
            f.vx.get(i)
                .copied()
                .unwrap_or(0.0)
                .hypot(f.vy.get(i).copied().unwrap_or(0.0))
        }
        ColorBy::Radius => f.radius.get(i).copied().unwrap_or(0.0),
    };
    match by {
        ColorBy::Vx | ColorBy::Vy => {
            // A robust symmetric range: the 98th percentile of |v|.
            let scale = quantile((0..n).map(|i| value(i).abs()), 0.98);
            let name = if by == ColorBy::Vx { "v_x" } else { "v_y" };
            (
                (0..n).map(|i| diverging(value(i), scale)).collect(),
                format!(
                    "**Colour: non-affine {name}** (diverging): blue = -{scale:.3e}, white = 0, red = +{scale:.3e} (98th percentile of |{name}| in this frame)"
                ),
            )
        }
        ColorBy::Speed | ColorBy::Radius => {
            let lo = quantile((0..n).map(value), 0.0);
            let hi = quantile(
                (0..n).map(value),
                if by == ColorBy::Speed { 0.98 } else { 1.0 },
            );
            let name = if by == ColorBy::Speed {
                "|v| (non-affine)"
            } else {
                "radius"
            };
            (
                (0..n).map(|i| viridis(value(i), lo, hi)).collect(),
                format!("**Colour: {name}** (viridis): purple = {lo:.3e}, yellow = {hi:.3e}"),
            )
        }
    }
}

/// Logs the particles (true radii) and the sheared cell.
pub fn log_particles(
    rec: &rerun::RecordingStream,
    f: &Frame,
    by: ColorBy,
) -> rerun::RecordingStreamResult<()> {
    let positions: Vec<[f32; 2]> =
        f.x.iter()
            .zip(&f.y)
            .map(|(&x, &y)| [x as f32, -y as f32])
            .collect();
    let (colors, legend) = colors(f, by);
    rec.log(
        "particles",
        &rerun::Points2D::new(positions)
            .with_radii(f.radius.iter().map(|&r| r as f32))
            .with_colors(colors),
    )?;
    let corner = |s1: f64, s2: f64| [(s1 * f.lx + s2 * f.tilt) as f32, -(s2 * f.ly) as f32];
    let cell = [
        corner(-0.5, -0.5),
        corner(0.5, -0.5),
        corner(0.5, 0.5),
        corner(-0.5, 0.5),
        corner(-0.5, -0.5),
    ];
    rec.log(
        "cell",
        &rerun::LineStrips2D::new([cell]).with_colors([[40u8, 40, 40, 255]]),
    )?;
    rec.log(
        "legend",
        &rerun::TextDocument::from_markdown(format!(
            "{legend}\n\nN = {}, shear rate {:e}, strain {:.4}, tilt {:.3}, drag {}",
            f.x.len(),
            f.shear_rate,
            f.strain,
            f.tilt,
            f.drag
        )),
    )?;
    Ok(())
}

/// The series' names and colours, once (distinguishable lines in one plot).
pub fn style_series(rec: &rerun::RecordingStream) -> rerun::RecordingStreamResult<()> {
    for (path, name, color) in [
        ("stress/sigma_xy", "sigma_xy", [214u8, 39, 40, 255]),
        ("stress/pressure", "pressure", [31, 119, 180, 255]),
        ("energy/U", "U", [148, 103, 189, 255]),
        ("dissipation/Gamma", "Gamma = Q / gdot", [44, 160, 44, 255]),
    ] {
        rec.log_static(
            path,
            &rerun::SeriesLines::new()
                .with_names([name])
                .with_colors([color]),
        )?;
    }
    Ok(())
}

/// The frame's scalars as time series.
pub fn log_series(rec: &rerun::RecordingStream, f: &Frame) -> rerun::RecordingStreamResult<()> {
    for (path, v) in [
        ("stress/sigma_xy", f.sigma_xy),
        ("stress/pressure", -(f.sigma_xx + f.sigma_yy) / 2.0),
        ("energy/U", f.energy),
        (
            "dissipation/Gamma",
            if f.shear_rate != 0.0 {
                f.dissipation / f.shear_rate
            } else {
                f.dissipation
            },
        ),
    ] {
        rec.log(path, &rerun::Scalars::single(v))?;
    }
    Ok(())
}
