//! Log-log plots of the scaling runs (plotters): SVG with text, and PNG
//! with text where a TrueType font is found on the system.

use std::path::Path;

use super::Series;
use crate::error::Result;

/// Draws `series` as a log-log plot into an SVG file and a PNG file. The
/// PNG has text only where a TrueType font is found on the system (DejaVu
/// Sans, the usual Linux paths).
///
/// # Errors
/// [`crate::Error::Output`] when a file cannot be drawn or written.
pub fn plot(series: &[Series], title: &str, x_label: &str, svg: &Path, png: &Path) -> Result<()> {
    use plotters::prelude::*;
    let fail = |path: &Path, e: &dyn std::fmt::Display| crate::Error::Output {
        path: path.into(),
        message: e.to_string(),
    };
    let all: Vec<(f64, f64)> = series.iter().flat_map(|s| s.points.clone()).collect();
    if all.is_empty() {
        return Ok(());
    }
    let (x0, x1) = all.iter().fold((f64::INFINITY, 0.0f64), |(a, b), p| {
        (a.min(p.0), b.max(p.0))
    });
    let (y0, y1) = all.iter().fold((f64::INFINITY, 0.0f64), |(a, b), p| {
        (a.min(p.1), b.max(p.1))
    });
    let colours = [RED, BLUE, GREEN, MAGENTA];
    let font = font_available();
    fn draw<DB: DrawingBackend>(
        root: DrawingArea<DB, plotters::coord::Shift>,
        series: &[Series],
        title: &str,
        x_label: &str,
        ranges: (f64, f64, f64, f64),
        colours: &[RGBColor],
        text: bool,
    ) -> std::result::Result<(), String> {
        let e = |e: &dyn std::fmt::Display| e.to_string();
        root.fill(&WHITE).map_err(|x| e(&x))?;
        let (x0, x1, y0, y1) = ranges;
        let mut b = ChartBuilder::on(&root);
        b.margin(16);
        if text {
            b.caption(title, ("sans-serif", 22))
                .x_label_area_size(40)
                .y_label_area_size(60);
        } else {
            b.x_label_area_size(8).y_label_area_size(8);
        }
        // Ticks at the measured x values, and at 1, 2 and 5 times the
        // powers of ten on the time axis.
        let mut xs: Vec<f64> = series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.0))
            .collect();
        xs.sort_by(f64::total_cmp);
        xs.dedup();
        let ys = time_ticks(y0 / 1.5, y1 * 1.5);
        let mut chart = b
            .build_cartesian_2d(
                (x0 / 1.5..x1 * 1.5).log_scale().with_key_points(xs),
                (y0 / 1.5..y1 * 1.5).log_scale().with_key_points(ys),
            )
            .map_err(|x| e(&x))?;
        let mut mesh = chart.configure_mesh();
        mesh.light_line_style(WHITE)
            .x_label_formatter(&axis_label)
            .y_label_formatter(&|v| format!("{v}"));
        if text {
            mesh.x_desc(x_label).y_desc("time (ms)");
        } else {
            mesh.x_labels(0).y_labels(0);
        }
        mesh.draw().map_err(|x| e(&x))?;
        for (s, &c) in series.iter().zip(colours) {
            let line = chart
                .draw_series(LineSeries::new(s.points.clone(), c.stroke_width(2)))
                .map_err(|x| e(&x))?;
            if text {
                line.label(format!("{} (slope {:.2})", s.label, s.slope))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
            }
            chart
                .draw_series(s.points.iter().map(|&p| Circle::new(p, 4, c.filled())))
                .map_err(|x| e(&x))?;
        }
        if text {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .position(SeriesLabelPosition::LowerRight)
                .draw()
                .map_err(|x| e(&x))?;
        }
        root.present().map_err(|x| e(&x))?;
        Ok(())
    }
    let ranges = (x0, x1, y0, y1);
    let mut svg_text = String::new();
    draw(
        SVGBackend::with_string(&mut svg_text, (800, 560)).into_drawing_area(),
        series,
        title,
        x_label,
        ranges,
        &colours,
        true,
    )
    .map_err(|e| fail(svg, &e))?;
    crate::output::write_atomic(svg, svg_text.as_bytes())?;
    let (w, h) = (800u32, 560u32);
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    draw(
        BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area(),
        series,
        title,
        x_label,
        ranges,
        &colours,
        font,
    )
    .map_err(|e| fail(png, &e))?;
    let bytes = crate::output::encode_png_rgb(w, h, &rgb).map_err(|e| fail(png, &e))?;
    crate::output::write_atomic(png, &bytes)
}

/// A measured value as an axis label: a power of two of 16384 or more as
/// `2^k` (the high triangle counts), anything else as a whole number.
fn axis_label(v: &f64) -> String {
    let k = v.log2().round();
    if *v >= 16384.0 && (v - k.exp2()).abs() < 0.5 {
        format!("2^{k}")
    } else {
        format!("{v:.0}")
    }
}

/// 1, 2 and 5 times the powers of ten within `lo..hi`.
fn time_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let mut ticks = Vec::new();
    let mut decade = 10f64.powf(lo.log10().floor());
    while decade <= hi {
        for m in [1.0, 2.0, 5.0] {
            let t = m * decade;
            if (lo..=hi).contains(&t) {
                ticks.push(t);
            }
        }
        decade *= 10.0;
    }
    ticks
}

/// Registers a system TrueType font for the bitmap plots, once; whether
/// one was found.
fn font_available() -> bool {
    use std::sync::OnceLock;
    static FOUND: OnceLock<bool> = OnceLock::new();
    *FOUND.get_or_init(|| {
        for path in [
            "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
            "/usr/share/fonts/TTF/DejaVuSans.ttf",
            "/usr/share/fonts/dejavu/DejaVuSans.ttf",
        ] {
            if let Ok(bytes) = std::fs::read(path) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font(
                    "sans-serif",
                    plotters::style::FontStyle::Normal,
                    bytes,
                )
                .is_ok()
                {
                    return true;
                }
            }
        }
        false
    })
}
