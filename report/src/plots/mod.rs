//! Line and point plots on linear or log axes, and colour maps of fields
//! with a colour bar, each written as SVG and PNG files (the report) or
//! rendered to PNG bytes in memory (the viewer) from the same drawing code.

use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

mod map;
pub use map::{Map, map_png};

/// One curve of a plot.
#[derive(Default)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    /// Markers (data) instead of a line (fits, dense curves).
    pub markers: bool,
    /// Its own colour (else the next of the palette).
    pub color: Option<(u8, u8, u8)>,
    /// A dashed line (a second family beside a solid one).
    pub dashed: bool,
}

/// `k` of `n` along viridis, so that curves ordered by a parameter read
/// as ordered.
pub fn ramp(k: usize, n: usize) -> (u8, u8, u8) {
    let t = if n > 1 {
        k as f64 / (n - 1) as f64
    } else {
        0.0
    };
    let [r, g, b, _] = crate::colormap::viridis(t, 0.0, 1.0);
    (r, g, b)
}

pub struct Plot<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    pub log_x: bool,
    pub log_y: bool,
    pub series: Vec<Series>,
}

/// Registers a TrueType font for the text (once): the usual system places.
fn font() -> Result<(), String> {
    static DONE: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    DONE.get_or_init(|| {
        let candidates = [
            "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
            "/usr/share/fonts/TTF/DejaVuSans.ttf",
            "/usr/share/fonts/dejavu/DejaVuSans.ttf",
            "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
            "/System/Library/Fonts/Supplemental/Arial.ttf",
        ];
        let path = std::env::var("DURIAN_FONT")
            .ok()
            .into_iter()
            .chain(candidates.iter().map(|s| s.to_string()))
            .find(|p| Path::new(p).exists());
        let path = path.ok_or(
            "no TrueType font found for the plots (install fonts-dejavu-core or set DURIAN_FONT)",
        )?;
        let bytes: &'static [u8] = Box::leak(
            std::fs::read(&path)
                .map_err(|e| format!("{path}: {e}"))?
                .into_boxed_slice(),
        );
        plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
            .map_err(|_| format!("{path}: not a usable font"))
    })
    .clone()
}

const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

fn range(values: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite() && (!log || *v > 0.0))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return if log { (0.1, 10.0) } else { (0.0, 1.0) };
    }
    if log {
        (lo / 1.5, hi * 1.5)
    } else {
        let pad = ((hi - lo) * 0.05).max(1e-12);
        (lo - pad, hi + pad)
    }
}

/// The ticks of a log axis over `lo .. hi`: labelled ones (decades; with
/// 2 and 5 between where fewer than three decades fall inside, and every
/// digit where even those are fewer than three) and light grid lines at
/// every digit of each decade. plotters' own log ticks, over a range of
/// about two decades, label a value twice and crowd grid lines about it.
fn log_ticks(lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
    let (first, last) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    let with = |digits: &[u32]| -> Vec<f64> {
        (first..=last)
            .flat_map(|d| digits.iter().map(move |&m| f64::from(m) * 10f64.powi(d)))
            .filter(|v| (lo..=hi).contains(v))
            .collect()
    };
    let every: Vec<u32> = (1..=9).collect();
    let bold = [&[1][..], &[1, 2, 5], &every]
        .into_iter()
        .map(&with)
        .find(|b| b.len() >= 3)
        .unwrap_or_else(|| with(&every));
    (bold, with(&every))
}

/// A tick label at three significant digits: 0.3, not 0.30000000000000004.
fn tick(v: f64) -> String {
    let r: f64 = format!("{v:.2e}").parse().unwrap_or(v);
    if r == 0.0 || (1e-3..1e4).contains(&r.abs()) {
        format!("{r}")
    } else {
        format!("{r:e}")
    }
}

/// The corner with the fewest data points, for the legend.
fn emptiest_corner(p: &Plot, x: (f64, f64), y: (f64, f64)) -> SeriesLabelPosition {
    let unit = |v: f64, (lo, hi): (f64, f64), log: bool| {
        if log {
            (v.ln() - lo.ln()) / (hi.ln() - lo.ln())
        } else {
            (v - lo) / (hi - lo)
        }
    };
    let mut count = [0usize; 4];
    for &(px, py) in p.series.iter().flat_map(|s| &s.points) {
        let (u, v) = (unit(px, x, p.log_x), unit(py, y, p.log_y));
        if !(u.is_finite() && v.is_finite()) {
            continue;
        }
        // The legend takes about the outer 45% x 40% of a corner.
        let (right, left, top, bottom) = (u > 0.55, u < 0.45, v > 0.6, v < 0.4);
        count[0] += usize::from(right && top);
        count[1] += usize::from(left && top);
        count[2] += usize::from(right && bottom);
        count[3] += usize::from(left && bottom);
    }
    let best = (0..4).min_by_key(|&k| count[k]).unwrap_or(0);
    [
        SeriesLabelPosition::UpperRight,
        SeriesLabelPosition::UpperLeft,
        SeriesLabelPosition::LowerRight,
        SeriesLabelPosition::LowerLeft,
    ][best]
        .clone()
}

fn draw<DB: DrawingBackend>(area: DrawingArea<DB, Shift>, p: &Plot) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    area.fill(&WHITE).map_err(err)?;
    let all = || p.series.iter().flat_map(|s| s.points.iter().copied());
    let (x0, x1) = range(all().map(|q| q.0), p.log_x);
    let (y0, y1) = range(all().map(|q| q.1), p.log_y);
    let mut builder = ChartBuilder::on(&area);
    builder
        .caption(p.title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70);
    macro_rules! body {
        ($chart:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .x_desc(p.x_label)
                .y_desc(p.y_label)
                .label_style(("sans-serif", 14))
                .x_label_formatter(&|v| tick(*v))
                .y_label_formatter(&|v| tick(*v))
                .draw()
                .map_err(err)?;
            let mut k = 0;
            for (i, s) in p.series.iter().enumerate() {
                // A line right after a data series is its fit: same colour.
                let fit = !s.markers && i > 0 && p.series[i - 1].markers;
                if i > 0 && !fit {
                    k += 1;
                }
                let color = s
                    .color
                    .map_or(COLORS[k % COLORS.len()], |(r, g, b)| RGBColor(r, g, b));
                let pts: Vec<(f64, f64)> = s
                    .points
                    .iter()
                    .copied()
                    .filter(|q| {
                        q.0.is_finite()
                            && q.1.is_finite()
                            && (!p.log_x || q.0 > 0.0)
                            && (!p.log_y || q.1 > 0.0)
                    })
                    .collect();
                let drawn = if s.markers {
                    chart
                        .draw_series(pts.iter().map(|&q| Circle::new(q, 4, color.filled())))
                        .map_err(err)?
                } else if s.dashed {
                    chart
                        .draw_series(DashedLineSeries::new(pts, 8, 5, color.stroke_width(2)))
                        .map_err(err)?
                } else {
                    chart
                        .draw_series(LineSeries::new(pts, color.stroke_width(2)))
                        .map_err(err)?
                };
                let (markers, dashed) = (s.markers, s.dashed);
                drawn.label(s.label.clone()).legend(move |(x, y)| {
                    // A dot for data, a line for fits and curves (in two
                    // pieces, with a gap when dashed).
                    let (r, first, second) = match (markers, dashed) {
                        (true, _) => (4, vec![], vec![]),
                        (false, false) => (0, vec![(0, 0), (10, 0)], vec![(10, 0), (20, 0)]),
                        (false, true) => (0, vec![(0, 0), (8, 0)], vec![(13, 0), (20, 0)]),
                    };
                    EmptyElement::at((x, y))
                        + Circle::new((10, 0), r, color.filled())
                        + PathElement::new(first, color.stroke_width(2))
                        + PathElement::new(second, color.stroke_width(2))
                });
            }
            chart
                .configure_series_labels()
                .position(emptiest_corner(p, (x0, x1), (y0, y1)))
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 13))
                .draw()
                .map_err(err)?;
        }};
    }
    let log_axis = |lo: f64, hi: f64| {
        let (bold, light) = log_ticks(lo, hi);
        (lo..hi)
            .log_scale()
            .with_key_points(bold)
            .with_light_points(light)
    };
    match (p.log_x, p.log_y) {
        (true, true) => body!(
            builder
                .build_cartesian_2d(log_axis(x0, x1), log_axis(y0, y1))
                .map_err(err)?
        ),
        (true, false) => body!(
            builder
                .build_cartesian_2d(log_axis(x0, x1), y0..y1)
                .map_err(err)?
        ),
        (false, true) => body!(
            builder
                .build_cartesian_2d(x0..x1, log_axis(y0, y1))
                .map_err(err)?
        ),
        (false, false) => body!(builder.build_cartesian_2d(x0..x1, y0..y1).map_err(err)?),
    }
    area.present().map_err(err)?;
    Ok(())
}

/// The plot as PNG bytes, `size` pixels (the viewer logs these).
pub fn plot_png(p: &Plot, size: (u32, u32)) -> Result<Vec<u8>, String> {
    render_png(size, |area| draw(area, p))
}

fn render_png(
    size: (u32, u32),
    paint: impl FnOnce(DrawingArea<BitMapBackend, Shift>) -> Result<(), String>,
) -> Result<Vec<u8>, String> {
    font()?;
    let mut rgb = vec![0u8; size.0 as usize * size.1 as usize * 3];
    paint(BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area())?;
    let mut bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut bytes, size.0, size.1);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    // Plots are flat colours: the best compression is several times smaller
    // than the default, and they are written into every recording.
    encoder.set_compression(png::Compression::Best);
    encoder.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
    encoder
        .write_header()
        .and_then(|mut w| w.write_image_data(&rgb))
        .map_err(|e| format!("encoding a PNG: {e}"))?;
    Ok(bytes)
}

/// Writes `<stem>.svg` and `<stem>.png`.
pub fn write(stem: &Path, p: &Plot) -> Result<(), String> {
    font()?;
    let svg = stem.with_extension("svg");
    draw(SVGBackend::new(&svg, (900, 600)).into_drawing_area(), p)
        .map_err(|e| format!("{}: {e}", svg.display()))?;
    let png = stem.with_extension("png");
    draw(BitMapBackend::new(&png, (900, 600)).into_drawing_area(), p)
        .map_err(|e| format!("{}: {e}", png.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_log_axis_labels_each_value_once_and_enough_of_them() {
        use super::log_ticks;
        let close = |a: &[f64], b: &[f64]| {
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x / y - 1.0).abs() < 1e-12)
        };
        // D_e's range in the study's report: labels 2 and 5 between decades.
        let (bold, light) = log_ticks(0.035, 2.4);
        assert!(close(&bold, &[0.05, 0.1, 0.2, 0.5, 1.0, 2.0]), "{bold:?}");
        assert_eq!(light.len(), 6 + 9 + 2);
        assert!(light.windows(2).all(|w| w[0] < w[1]), "{light:?}");
        // Six decades of shear rate: decades only.
        let (bold, _) = log_ticks(6.7e-7, 0.15);
        assert!(
            close(&bold, &[1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 0.1]),
            "{bold:?}"
        );
        // Less than half a decade: every digit.
        let (bold, _) = log_ticks(2.5, 8.5);
        assert!(close(&bold, &[3.0, 4.0, 5.0, 6.0, 7.0, 8.0]), "{bold:?}");
    }

    use super::{Map, Plot, Series};

    /// The PNG's pixels (RGB) and width.
    fn decode(png: &[u8]) -> (Vec<u8>, usize) {
        let mut reader = png::Decoder::new(std::io::Cursor::new(png))
            .read_info()
            .unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!(info.color_type, png::ColorType::Rgb);
        buf.truncate(info.buffer_size());
        (buf, info.width as usize)
    }

    /// How many pixels in columns `cols` have (about) the colour `c`.
    fn count(rgb: &[u8], width: usize, cols: std::ops::Range<usize>, c: [u8; 3]) -> usize {
        rgb.chunks(3)
            .enumerate()
            .filter(|(k, p)| {
                cols.contains(&(k % width)) && p.iter().zip(c).all(|(&a, b)| a.abs_diff(b) < 8)
            })
            .count()
    }

    #[test]
    fn a_map_is_drawn_where_its_values_are_with_a_colour_bar_beside_it() {
        // -1 on the left half of the grid, +1 on the right.
        let (nx, ny) = (20, 20);
        let values: Vec<f64> = (0..nx * ny)
            .map(|k| if k % nx < nx / 2 { -1.0 } else { 1.0 })
            .collect();
        let m = Map {
            title: "test",
            x_label: "x [D_S]",
            y_label: "y [D_S]",
            value_label: "v",
            nx,
            ny,
            values: &values,
            origin: (0.0, 0.0),
            e1: (1.0, 0.0),
            e2: (0.0, 1.0),
        };
        let (rgb, w) = decode(&super::map_png(&m, (640, 520)).unwrap());
        assert_eq!(w, 640);
        let (blue, red) = ([33, 102, 172], [178, 24, 43]);
        // The plot area spans about x = 70..505; the bar is right of 515.
        assert!(count(&rgb, w, 100..250, blue) > 20_000);
        assert_eq!(count(&rgb, w, 100..250, red), 0);
        assert!(count(&rgb, w, 330..480, red) > 20_000);
        assert_eq!(count(&rgb, w, 330..480, blue), 0);
        assert!(count(&rgb, w, 515..640, blue) > 100 && count(&rgb, w, 515..640, red) > 100);
    }

    #[test]
    fn a_plot_renders_to_a_png_of_its_size_with_its_curve() {
        let p = Plot {
            title: "S(k)",
            x_label: "k [1/D_S]",
            y_label: "S",
            log_x: true,
            log_y: true,
            series: vec![Series {
                label: "S".into(),
                points: (1..50)
                    .map(|k| (k as f64 * 0.1, (k as f64 * 0.1).powi(-2)))
                    .collect(),
                ..Default::default()
            }],
        };
        let (rgb, w) = decode(&super::plot_png(&p, (720, 480)).unwrap());
        assert_eq!((w, rgb.len()), (720, 720 * 480 * 3));
        assert!(count(&rgb, w, 0..720, [31, 119, 180]) > 500);
    }

    #[test]
    fn the_ramp_runs_from_its_first_to_its_last_stop_and_ticks_read_short() {
        assert_eq!(super::ramp(0, 7), (68, 1, 84));
        assert_eq!(super::ramp(6, 7), (253, 231, 37));
        assert_eq!(super::ramp(0, 1), (68, 1, 84));
        // Green rises along the ramp: the order of the rates is visible.
        let greens: Vec<u8> = (0..7).map(|k| super::ramp(k, 7).1).collect();
        assert!(greens.windows(2).all(|w| w[0] < w[1]), "{greens:?}");
        assert_eq!(super::tick(0.30000000000000004), "0.3");
        assert_eq!(super::tick(1e-5), "1e-5");
        assert_eq!(super::tick(20.0), "20");
    }
}
