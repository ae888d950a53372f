//! `kestrel calibrate --noise`: the noise model of a static recording (the method is
//! [`kestrel_method::noise`]), written as the calibration's `[noise]` section, printed as a
//! table per axis, drawn as the log-log figure imu_utils and allan_variance_ros users know,
//! and optionally written as the curves' CSV.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use kestrel_method::Calibration;
use kestrel_method::noise::{AxisNoise, NoiseInput, NoiseReport, NotReached, Reading, analyse};
use nalgebra::Vector3;

use super::{Args, allan_plot, existing_calibration};
use crate::imu_files;

/// A static recording in SI units.
struct Still {
    t_s: Vec<f64>,
    gyro: Vec<Vector3<f64>>,
    accel: Vec<Vector3<f64>>,
}

fn read(args: &Args) -> Result<Still> {
    if let Some(path) = &args.recording {
        let channel = crate::recording_cli::read_imu_channel(path, args.allow_truncated)?;
        if let Some(seq) = channel.first_non_finite_seq {
            bail!(
                "{}: IMU sample seq {seq} holds a value that is not a finite number ({} such samples): the Allan deviation needs every sample, and nothing non-finite goes into a calibration",
                path.display(),
                channel.non_finite
            );
        }
        let imu = channel.samples;
        let missing: u64 = imu.windows(2).map(|w| w[1].seq.saturating_sub(w[0].seq + 1)).sum();
        if missing > 0 {
            eprintln!(
                "kestrel: warning: {}: {missing} IMU samples missing by seq; the rest are taken as evenly spaced",
                path.display()
            );
        }
        return Ok(Still {
            t_s: imu.iter().map(|s| s.stamp_ns as f64 * 1e-9).collect(),
            gyro: imu.iter().map(|s| Vector3::from(s.gyro_rad_s)).collect(),
            accel: imu.iter().map(|s| Vector3::from(s.accel_m_s2)).collect(),
        });
    }
    let Some(path) = &args.csv else { bail!("--noise reads --csv or --recording") };
    let csv = imu_files::read_imu_csv(path)?;
    if let Some(line) = csv.non_finite.first_line {
        bail!(
            "{}:{line}: a value is not a finite number ({} such rows): the Allan deviation needs every sample, and nothing non-finite goes into a calibration",
            path.display(),
            csv.non_finite.rows
        );
    }
    let samples = csv.samples(args.gyro_unit, args.accel_unit).with_context(|| format!("{}", path.display()))?;
    Ok(Still {
        t_s: csv.rows.iter().map(|r| r.t_s).collect(),
        gyro: samples.iter().map(|s| Vector3::from(s.gyro_rad_s)).collect(),
        accel: samples.iter().map(|s| Vector3::from(s.accel_m_s2)).collect(),
    })
}

/// Units of the three coefficients of one sensor, as printed.
struct Units {
    white: &'static str,
    bias: &'static str,
    walk: &'static str,
}

const GYRO_UNITS: Units = Units { white: "rad/s/√Hz", bias: "rad/s", walk: "rad/s²/√Hz" };
const ACCEL_UNITS: Units = Units { white: "m/s²/√Hz", bias: "m/s²", walk: "m/s³/√Hz" };

fn cell(r: &Result<Reading, NotReached>) -> String {
    match r {
        Ok(r) => format!("{:.3e}", r.value),
        Err(_) => "not reached".to_string(),
    }
}

/// The printout: what was measured, a table per axis, and why a value was not reached.
pub fn table(report: &NoiseReport) -> String {
    let mut s = String::new();
    let tau = |i: usize| report.tau_s.get(i).copied().unwrap_or(f64::NAN);
    let _ = writeln!(
        s,
        "{} samples, {:.1} s; sample period {:.6} s (the mean of the stamps; largest step {:.6} s)",
        report.samples,
        report.duration_s(),
        report.sample_period_s,
        report.largest_step_s
    );
    let _ = writeln!(
        s,
        "overlapping Allan deviation at {} τ from {:.4} s to {:.1} s (10 per decade, up to n/9 samples)",
        report.tau_s.len(),
        tau(0),
        tau(report.tau_s.len().saturating_sub(1))
    );
    // Why a value was not reached, each reason once with the values it holds for.
    let mut reasons: Vec<(String, Vec<String>)> = Vec::new();
    for (sensor, axes, units) in [("gyro", &report.gyro, GYRO_UNITS), ("accel", &report.accel, ACCEL_UNITS)] {
        let _ = writeln!(
            s,
            "\n{sensor:<8}{:>16}{:>14}{:>10}{:>16}",
            format!("N {}", units.white),
            format!("B {}", units.bias),
            "τ(B) s",
            format!("K {}", units.walk)
        );
        for (name, axis) in ["x", "y", "z"].iter().zip(axes.iter()) {
            let AxisNoise { fit, .. } = axis;
            let tau_b = fit.bias_instability.map(|r| format!("{:.3}", r.tau_s[0])).unwrap_or_else(|_| "–".into());
            let _ = writeln!(
                s,
                "  {name:<6}{:>16}{:>14}{:>10}{:>16}",
                cell(&fit.white),
                cell(&fit.bias_instability),
                tau_b,
                cell(&fit.random_walk)
            );
            for (what, r) in [("N", &fit.white), ("B", &fit.bias_instability), ("K", &fit.random_walk)] {
                if let Err(why) = r {
                    let why = why.to_string();
                    let label = format!("{sensor} {name} {what}");
                    match reasons.iter_mut().find(|(w, _)| *w == why) {
                        Some((_, labels)) => labels.push(label),
                        None => reasons.push((why, vec![label])),
                    }
                }
            }
        }
    }
    if !reasons.is_empty() {
        s.push('\n');
        for (why, labels) in reasons {
            let _ = writeln!(s, "{}: {why}", labels.join(", "));
        }
        let _ = writeln!(s, "(a value not reached on every axis of a sensor is left out of [noise])");
    }
    s
}

/// The curves as CSV: `tau_s` and the six deviations, full precision.
pub fn curve_csv(report: &NoiseReport) -> String {
    let mut s = String::from("tau_s,gyro_x_rad_s,gyro_y_rad_s,gyro_z_rad_s,accel_x_m_s2,accel_y_m_s2,accel_z_m_s2\n");
    for (i, tau) in report.tau_s.iter().enumerate() {
        let _ = write!(s, "{tau:?}");
        for axis in report.gyro.iter().chain(&report.accel) {
            let _ = write!(s, ",{:?}", axis.adev[i]);
        }
        s.push('\n');
    }
    s
}

/// `<out stem>-allan.png` beside `out`.
fn default_plot(out: &Path) -> PathBuf {
    let stem = out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "calibration".into());
    out.with_file_name(format!("{stem}-allan.png"))
}

fn write(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

/// Runs `kestrel calibrate --noise`.
pub fn run(args: &Args) -> Result<()> {
    let still = read(args)?;
    let input = NoiseInput { t_s: &still.t_s, gyro_rad_s: &still.gyro, accel_m_s2: &still.accel };
    let report = analyse(input).context("noise model")?;
    let model = report.model();
    // Before anything is written: an existing file that is not a calibration stays as it is.
    let calibration = match &args.out {
        Some(path) => {
            let base = existing_calibration(path)?.unwrap_or_default();
            Some(Calibration { noise: Some(model.clone()), ..base })
        }
        None => None,
    };
    if let Some(key) = calibration.as_ref().and_then(Calibration::invalid_key) {
        bail!("the noise model's {key} is not finite and positive: nothing was written");
    }
    if let Some(path) = &args.curve {
        write(path, &curve_csv(&report))?;
    }
    let plot = args.plot.clone().or_else(|| args.out.as_deref().map(default_plot));
    if let Some(path) = &plot {
        allan_plot::draw(path, &report)?;
    }
    let printout = table(&report);
    let mut wrote: Vec<&Path> = plot.iter().chain(&args.curve).map(PathBuf::as_path).collect();
    match (&args.out, calibration) {
        (Some(path), Some(calibration)) => {
            write(path, &calibration.to_toml())?;
            println!("{printout}");
            wrote.insert(0, path);
            for path in wrote {
                println!("wrote {}", path.display());
            }
        }
        // The TOML alone on stdout, so that it can be redirected into a file.
        _ => {
            print!("{}", model.to_toml());
            eprintln!("{printout}");
            for path in wrote {
                eprintln!("wrote {}", path.display());
            }
        }
    }
    Ok(())
}
