//! The figures: a deviation histogram with its colour scale (the paper's Fig. 7) and the
//! trajectories with and without drift removal against the truth (Fig. 4/5), as PNG.
//!
//! Text is drawn with DejaVu Sans compiled into the binary (plotters' `ab_glyph` backend), so
//! no system fonts or packages are needed.

use std::path::Path;
use std::sync::OnceLock;

use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::colormap;
use crate::deviation::{Percentiles, histogram};
use crate::trajectory::Trajectory;

/// DejaVu Sans (Bitstream Vera licence, see `assets/DejaVuSans-LICENSE.txt`).
static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// A figure that could not be drawn or written.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{path}: {reason}")]
pub struct PlotError {
    /// The file.
    pub path: String,
    /// Why.
    pub reason: String,
}

/// Registers the built-in DejaVu Sans as plotters' `"sans-serif"` (once; later calls return
/// the first call's result). Every kestrel figure calls it before it draws text, so that no
/// system font is looked for.
pub fn register_font() -> Result<(), String> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
                .map_err(|_| "the built-in font is invalid".to_string())
        })
        .clone()
}

fn rgb(c: [u8; 3]) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

/// Fig. 7: the histogram of deviations (cm) with bars in the colour scale, the percentile
/// marks, and the colour bar under it.
pub fn deviation_histogram(
    path: &Path,
    deviations: &[f64],
    percentiles: &Percentiles,
    title: &str,
) -> Result<(), PlotError> {
    draw_histogram(path, deviations, percentiles, title)
        .map_err(|reason| PlotError { path: path.display().to_string(), reason })
}

fn draw_histogram(path: &Path, deviations: &[f64], p: &Percentiles, title: &str) -> Result<(), String> {
    register_font()?;
    let max_m = colormap::scale_max(p.p95);
    let bins = 60;
    let counts = histogram(deviations, max_m, bins);
    let top = counts.iter().copied().max().unwrap_or(1).max(1);
    let max_cm = max_m * 100.0;
    let width_cm = max_cm / bins as f64;
    let root = BitMapBackend::new(path, (1000, 640)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let (upper, lower) = root.split_vertically(560);
    let mut chart = ChartBuilder::on(&upper)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..max_cm, 0u64..(top + top / 10 + 1))
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("deviation from the ground truth (cm); the last bar holds everything beyond")
        .y_desc("points")
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 16))
        .draw()
        .map_err(|e| e.to_string())?;
    chart
        .draw_series(counts.iter().enumerate().map(|(i, &c)| {
            let x0 = i as f64 * width_cm;
            let colour = rgb(colormap::colour((x0 + 0.5 * width_cm) / 100.0, max_m));
            Rectangle::new([(x0, 0), (x0 + width_cm, c)], colour.filled())
        }))
        .map_err(|e| e.to_string())?;
    for (label, value) in [("50 %", p.p50), ("70 %", p.p70), ("90 %", p.p90), ("95 %", p.p95)] {
        let x = (value * 100.0).min(max_cm);
        chart
            .draw_series(std::iter::once(PathElement::new(vec![(x, 0), (x, top)], BLACK.stroke_width(1))))
            .map_err(|e| e.to_string())?
            .label(format!("{label} < {:.2} cm", value * 100.0))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
        chart
            .draw_series(std::iter::once(Text::new(label.to_string(), (x, top), ("sans-serif", 14).into_font())))
            .map_err(|e| e.to_string())?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(("sans-serif", 15))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())?;
    // The colour bar, aligned with the plot's x axis.
    let (w, _) = lower.dim_in_pixel();
    let (left, right) = (12 + 70, w as i32 - 12);
    for x in left..right {
        let d = (x - left) as f64 / (right - left) as f64 * max_m;
        lower
            .draw(&Rectangle::new([(x, 8), (x + 1, 38)], rgb(colormap::colour(d, max_m)).filled()))
            .map_err(|e| e.to_string())?;
    }
    lower
        .draw(&Text::new(format!("0 cm … {max_cm:.0} cm"), (left, 48), ("sans-serif", 15).into_font()))
        .map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())
}

/// Ranges for an equal-aspect xy plot of `series` in a panel of `w` × `h` pixels.
fn equal_ranges(series: &[&[(f64, f64)]], w: f64, h: f64) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for s in series {
        for &(x, y) in s.iter() {
            if x.is_finite() && y.is_finite() {
                x0 = x0.min(x);
                x1 = x1.max(x);
                y0 = y0.min(y);
                y1 = y1.max(y);
            }
        }
    }
    if !x0.is_finite() {
        return (-1.0..1.0, -1.0..1.0);
    }
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let span = ((x1 - x0) / w).max((y1 - y0) / h).max(1e-3) * 1.08;
    (cx - 0.5 * span * w..cx + 0.5 * span * w, cy - 0.5 * span * h..cy + 0.5 * span * h)
}

/// A named, coloured line of xy points.
type Series<'a> = (&'a str, &'a [(f64, f64)], RGBColor);

fn xy(t: &Trajectory) -> Vec<(f64, f64)> {
    t.position.iter().map(|p| (p.x, p.y)).collect()
}

/// Fig. 4/5: the trajectories seen from above, each placed at the true start pose: left
/// the truth and the estimate with drift removal, right the same with the estimate without
/// drift removal added (on its own, usually much larger, scale). Without a truth (real data,
/// `kestrel process`) the estimates are drawn as they are, from their common start.
pub fn trajectories(
    path: &Path,
    truth: Option<&Trajectory>,
    estimate: (&str, &Trajectory),
    others: &[(&str, &Trajectory)],
    raw: Option<&Trajectory>,
    title: &str,
) -> Result<(), PlotError> {
    draw_trajectories(path, truth, estimate, others, raw, title)
        .map_err(|reason| PlotError { path: path.display().to_string(), reason })
}

fn draw_trajectories(
    path: &Path,
    truth: Option<&Trajectory>,
    (label, corrected): (&str, &Trajectory),
    others: &[(&str, &Trajectory)],
    raw: Option<&Trajectory>,
    title: &str,
) -> Result<(), String> {
    /// The other estimates' colours, in turn.
    const OTHERS: [RGBColor; 3] = [RGBColor(20, 160, 60), RGBColor(230, 140, 0), RGBColor(150, 60, 200)];
    register_font()?;
    let panels = if raw.is_some() { 2 } else { 1 };
    let root = BitMapBackend::new(path, (700 * panels, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let root = root.titled(title, ("sans-serif", 22)).map_err(|e| e.to_string())?;
    let areas = root.split_evenly((1, panels as usize));
    let (t, c) = (truth.map(xy), xy(corrected));
    let r = raw.map(xy);
    let o: Vec<(&str, Vec<(f64, f64)>)> = others.iter().map(|(name, t)| (*name, xy(t))).collect();
    for (k, area) in areas.iter().enumerate() {
        let mut series: Vec<Series<'_>> = Vec::with_capacity(3 + o.len());
        if let Some(t) = &t {
            series.push(("truth", t, BLACK));
        }
        series.push((label, &c, RGBColor(30, 90, 220)));
        // The other estimates beside it on the first panel.
        if k == 0 {
            for (i, (name, points)) in o.iter().enumerate() {
                series.push((name, points, OTHERS[i % OTHERS.len()]));
            }
        }
        if k == 1
            && let Some(r) = &r
        {
            series.push(("without drift removal", r, RGBColor(220, 40, 40)));
        }
        let all: Vec<&[(f64, f64)]> = series.iter().map(|s| s.1).collect();
        let (w, h) = area.dim_in_pixel();
        let (xr, yr) = equal_ranges(&all, f64::from(w) - 80.0, f64::from(h) - 70.0);
        let mut chart = ChartBuilder::on(area)
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(xr, yr)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("x (m)")
            .y_desc("y (m)")
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 15))
            .draw()
            .map_err(|e| e.to_string())?;
        for (name, points, colour) in series {
            chart
                .draw_series(LineSeries::new(points.iter().copied(), colour.stroke_width(2)))
                .map_err(|e| e.to_string())?
                .label(name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
            if let (Some(first), Some(last)) = (points.first(), points.last()) {
                chart
                    .draw_series([
                        Circle::new(*first, 5, colour.filled()),
                        Circle::new(*last, 5, colour.stroke_width(2)),
                    ])
                    .map_err(|e| e.to_string())?;
            }
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .label_font(("sans-serif", 15))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())?;
    }
    root.present().map_err(|e| e.to_string())
}
