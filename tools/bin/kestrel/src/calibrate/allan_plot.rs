//! The figure of `kestrel calibrate --noise`: two log-log panels (gyro, accelerometer), each
//! with the Allan deviation of x, y and z, the fitted −½ (white noise) and +½ (random walk)
//! lines dashed in the axis's colour, and a ring on each curve's minimum (bias
//! instability), as imu_utils and allan_variance_ros draw them.

use std::path::Path;

use plotters::prelude::*;

use kestrel_eval::plot::PlotError;
use kestrel_method::noise::{AxisNoise, NoiseReport};

const COLOURS: [RGBColor; 3] = [RGBColor(214, 39, 40), RGBColor(44, 160, 44), RGBColor(31, 119, 180)];

/// `(τ, σ)` of a power-law line `value · (τ / at)^slope` at the curve's τ, within `y`.
fn line(tau_s: &[f64], value: f64, at_s: f64, slope: f64, y: &std::ops::Range<f64>) -> Vec<(f64, f64)> {
    tau_s.iter().map(|&t| (t, value * (t / at_s).powf(slope))).filter(|(_, s)| y.contains(s)).collect()
}

/// A tick's label: the powers of ten only (the log axes put a tick at every 1–9 × 10ⁿ).
fn decade(v: &f64) -> String {
    let exponent = v.log10();
    if (exponent - exponent.round()).abs() < 1e-6 { format!("1e{}", exponent.round()) } else { String::new() }
}

/// A τ tick's label: the powers of ten, as plain numbers of seconds.
fn seconds(v: &f64) -> String {
    match decade(v) {
        label if label.is_empty() => label,
        _ => format!("{}", 10f64.powi(v.log10().round() as i32)),
    }
}

/// `[min, max]` of the panel's curves, widened so that the lines have room.
fn y_range(axes: &[AxisNoise; 3]) -> std::ops::Range<f64> {
    let values = axes.iter().flat_map(|a| a.adev.iter().copied()).filter(|v| *v > 0.0 && v.is_finite());
    let (lo, hi) = values.fold((f64::INFINITY, 0.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if !(lo.is_finite() && hi > 0.0) {
        return 1e-9..1.0;
    }
    lo / 3.0..hi * 3.0
}

fn panel(
    area: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    title: &str,
    unit: &str,
    tau_s: &[f64],
    axes: &[AxisNoise; 3],
) -> Result<(), String> {
    let x = match (tau_s.first(), tau_s.last()) {
        (Some(a), Some(b)) if b > a => a / 1.5..b * 1.5,
        _ => return Err("the curve has fewer than two averaging times".into()),
    };
    let y = y_range(axes);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 20))
        .margin(14)
        .x_label_area_size(45)
        .y_label_area_size(80)
        .build_cartesian_2d(x.log_scale(), y.clone().log_scale())
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("τ (s)")
        .y_desc(format!("Allan deviation σ(τ) ({unit})"))
        .x_label_formatter(&seconds)
        .y_label_formatter(&decade)
        .light_line_style(WHITE)
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 15))
        .draw()
        .map_err(|e| e.to_string())?;
    for ((name, axis), colour) in ["x", "y", "z"].iter().zip(axes).zip(COLOURS) {
        let points: Vec<(f64, f64)> =
            tau_s.iter().copied().zip(axis.adev.iter().copied()).filter(|(_, s)| *s > 0.0 && s.is_finite()).collect();
        chart
            .draw_series(LineSeries::new(points, colour.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label(*name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
        let fits = [(axis.fit.white, 1.0, -0.5), (axis.fit.random_walk, 3.0, 0.5)];
        for (reading, at_s, slope) in fits {
            if let Ok(r) = reading {
                let l = line(tau_s, r.value, at_s, slope, &y);
                chart
                    .draw_series(DashedLineSeries::new(l, 6, 4, colour.mix(0.8).stroke_width(1)))
                    .map_err(|e| e.to_string())?;
            }
        }
        if let Ok(b) = axis.fit.bias_instability {
            let sigma = b.value * kestrel_method::noise::fit::BIAS_INSTABILITY_FACTOR;
            chart
                .draw_series(std::iter::once(Circle::new((b.tau_s[0], sigma), 7, colour.stroke_width(2))))
                .map_err(|e| e.to_string())?;
        }
    }
    // Legend entries for the marks, in black.
    chart
        .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
        .map_err(|e| e.to_string())?
        .label("dashed: −½ line (N at τ = 1 s), +½ line (K at τ = 3 s)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(1)));
    chart
        .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
        .map_err(|e| e.to_string())?
        .label("ring: minimum = 0.664 B")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, BLACK.stroke_width(2)));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(("sans-serif", 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())
}

/// Draws the report's curves and fits into a PNG at `path`.
pub fn draw(path: &Path, report: &NoiseReport) -> Result<(), PlotError> {
    draw_panels(path, report).map_err(|reason| PlotError { path: path.display().to_string(), reason })
}

fn draw_panels(path: &Path, report: &NoiseReport) -> Result<(), String> {
    kestrel_eval::plot::register_font()?;
    let root = BitMapBackend::new(path, (1500, 640)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let title = format!(
        "kestrel calibrate --noise: overlapping Allan deviation, {:.1} s at {:.0} Hz",
        report.duration_s(),
        1.0 / report.sample_period_s
    );
    let root = root.titled(&title, ("sans-serif", 22)).map_err(|e| e.to_string())?;
    let panels = root.split_evenly((1, 2));
    panel(&panels[0], "gyro", "rad/s", &report.tau_s, &report.gyro)?;
    panel(&panels[1], "accelerometer", "m/s²", &report.tau_s, &report.accel)?;
    root.present().map_err(|e| e.to_string())
}
