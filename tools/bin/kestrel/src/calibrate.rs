//! `kestrel calibrate`: the IMU calibration of Tedaldi et al. (imu_tk) from a recording of
//! the IMU held still for an initial period and then in many orientations. Writes the
//! calibration TOML that `kestrel process` and the estimator apply, and prints its figures.
//!
//! Input: the IMU channel of a kestrel recording (`--recording FILE.mcap`), a kestrel IMU
//! CSV (`--csv`) or imu_tk's two ASCII files (`--imu-tk ACC GYRO`, raw counts).
//!
//! With `--noise` it measures the IMU's noise model from a static recording instead
//! ([`noise`]): the `[noise]` section of the same file, and the Allan deviation figure.

mod allan_plot;
mod noise;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use kestrel_method::Calibration;
use kestrel_method::calibration::{CalibrationInput, CalibrationReport, CalibrationSettings, calibrate};
use nalgebra::Vector3;

use crate::imu_files::{self, AccelUnit, GyroUnit};

/// Calibrate an IMU (accelerometer and gyro misalignment, scale, bias), or with --noise
/// measure its noise model (Allan deviation) from a static recording.
#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("input").required(true).args(["csv", "imu_tk", "recording"])))]
pub struct Args {
    /// IMU CSV `t_s,gx,gy,gz,ax,ay,az` (any units: raw counts work; header optional).
    #[arg(long, value_name = "FILE")]
    csv: Option<PathBuf>,
    /// imu_tk ASCII files, accelerometer then gyro, lines `t_s x y z` (raw counts).
    #[arg(long = "imu-tk", value_names = ["ACC", "GYRO"], num_args = 2)]
    imu_tk: Option<Vec<PathBuf>>,
    /// A kestrel MCAP recording: its lossless `imu/raw` channel.
    #[arg(long, value_name = "FILE.mcap")]
    recording: Option<PathBuf>,
    /// Use the complete part of a recording that is cut short (recorder killed).
    #[arg(long, requires = "recording")]
    allow_truncated: bool,
    /// Local gravity, m/s².
    #[arg(long, default_value_t = 9.80665)]
    gravity: f64,
    /// Length of the initial still period, s.
    #[arg(long = "init-static", value_name = "SECONDS", default_value_t = 30.0)]
    init_static: f64,
    /// Gyro scale guess, rad/s per input unit (for raw counts).
    #[arg(long = "gyro-scale-guess", value_name = "S", default_value_t = 1.0)]
    gyro_scale_guess: f64,
    /// Also refine the gyro bias (else the mean of the initial still period).
    #[arg(long = "optimise-gyro-bias")]
    optimise_gyro_bias: bool,
    /// Write the calibration TOML here (else it is printed). A [noise] section the file
    /// already has is kept.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Measure the noise model instead, from a static recording (the IMU lying still,
    /// minutes to hours; an hour or more shows the bias instability and random walk): the
    /// overlapping Allan deviation of every axis, and the white noise (τ = 1 s on the −½
    /// line), bias instability (the minimum / 0.664) and random walk (τ = 3 s on the +½
    /// line) read off it, as the calibration's [noise] section; a value the curve does not
    /// reach is left out and the printout says why. With --out, an existing calibration
    /// keeps its other sections and gets the new [noise] (so calibrate first, then add the
    /// noise); a missing file is created with an identity `[accel]` and `[gyro]`. Without
    /// --out the [noise] section is printed. Input in rad/s and m/s² (--gyro-unit,
    /// --accel-unit for a CSV in deg/s or g).
    #[arg(long, conflicts_with_all = ["imu_tk", "optimise_gyro_bias", "init_static", "gyro_scale_guess"])]
    noise: bool,
    /// With --noise: unit of the CSV's gyro columns.
    #[arg(long = "gyro-unit", value_enum, default_value = "auto", requires = "noise")]
    gyro_unit: GyroUnit,
    /// With --noise: unit of the CSV's accelerometer columns.
    #[arg(long = "accel-unit", value_enum, default_value = "auto", requires = "noise")]
    accel_unit: AccelUnit,
    /// With --noise: the log-log Allan deviation figure with the fitted lines (PNG); by
    /// default `<out stem>-allan.png` beside --out, none without --out.
    #[arg(long, value_name = "FILE.png", requires = "noise")]
    plot: Option<PathBuf>,
    /// With --noise: the curves as CSV, `tau_s` and the deviation of each axis (rad/s, m/s²).
    #[arg(long, value_name = "FILE.csv", requires = "noise")]
    curve: Option<PathBuf>,
}

/// Accelerometer and gyro series as read from the input.
struct Series {
    accel_t: Vec<f64>,
    accel: Vec<Vector3<f64>>,
    gyro_t: Vec<f64>,
    gyro: Vec<Vector3<f64>>,
}

fn read(args: &Args) -> Result<Series> {
    if let Some(path) = &args.recording {
        let imu = crate::recording_cli::read_imu(path, args.allow_truncated)?;
        let t: Vec<f64> = imu.iter().map(|s| s.stamp_ns as f64 * 1e-9).collect();
        return Ok(Series {
            accel_t: t.clone(),
            accel: imu.iter().map(|s| Vector3::from(s.accel_m_s2)).collect(),
            gyro_t: t,
            gyro: imu.iter().map(|s| Vector3::from(s.gyro_rad_s)).collect(),
        });
    }
    if let Some(path) = &args.csv {
        let csv = imu_files::read_imu_csv(path)?;
        csv.non_finite.warn(path);
        let t: Vec<f64> = csv.rows.iter().map(|r| r.t_s).collect();
        return Ok(Series {
            accel_t: t.clone(),
            accel: csv.rows.iter().map(|r| Vector3::from(r.accel)).collect(),
            gyro_t: t,
            gyro: csv.rows.iter().map(|r| Vector3::from(r.gyro)).collect(),
        });
    }
    let files = args.imu_tk.as_deref().unwrap_or_default();
    let [acc_path, gyro_path] = files else {
        anyhow::bail!("--imu-tk needs two files: ACC GYRO");
    };
    let acc = imu_files::read_imu_tk(acc_path)?;
    acc.non_finite.warn(acc_path);
    let gyro = imu_files::read_imu_tk(gyro_path)?;
    gyro.non_finite.warn(gyro_path);
    Ok(Series {
        accel_t: acc.t_s,
        accel: acc.values.into_iter().map(Vector3::from).collect(),
        gyro_t: gyro.t_s,
        gyro: gyro.values.into_iter().map(Vector3::from).collect(),
    })
}

/// The figures, as printed after a calibration.
pub fn figures(report: &CalibrationReport) -> String {
    let c = &report.calibration;
    let v = |x: &[f64]| x.iter().map(|x| format!("{x:.6e}")).collect::<Vec<_>>().join(", ");
    format!(
        "static intervals: {} ({} distinct orientations, threshold k = {})\n\
         |a| before: {:.4} ± {:.4} (input units)\n\
         |a| after:  {:.4} ± {:.4} m/s²\n\
         accel misalignment [yz, zy, zx]: [{}]\n\
         accel scale: [{}]\n\
         accel bias:  [{}]\n\
         gyro misalignment [yz, zy, zx, xz, xy, yx]: [{}]\n\
         gyro scale: [{}]\n\
         gyro bias:  [{}]\n\
         residuals: accel {:.4} m/s² rms, gyro {:.2e} rms (gravity direction)\n",
        report.static_intervals,
        report.distinct_orientations,
        report.threshold_multiplier,
        report.accel_norm_before[0],
        report.accel_norm_before[1],
        report.accel_norm_after[0],
        report.accel_norm_after[1],
        v(&c.accel.misalignment),
        v(&c.accel.scale),
        v(&c.accel.bias),
        v(&c.gyro.misalignment),
        v(&c.gyro.scale),
        v(&c.gyro.bias),
        report.accel_rms_m_s2,
        report.gyro_rms,
    )
}

/// The calibration already at `path`, if there is a file: `Ok(None)` when there is none.
fn existing_calibration(path: &Path) -> Result<Option<Calibration>> {
    match std::fs::read_to_string(path) {
        Ok(text) => Calibration::from_toml(&text).map(Some).with_context(|| format!("reading {}", path.display())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
    }
}

/// Runs `kestrel calibrate`.
pub fn run(args: Args, _config: Option<&Path>) -> Result<()> {
    if args.noise {
        return noise::run(&args);
    }
    let series = read(&args)?;
    let settings = CalibrationSettings {
        gravity_m_s2: args.gravity,
        init_static_s: args.init_static,
        gyro_scale_guess: args.gyro_scale_guess,
        optimise_gyro_bias: args.optimise_gyro_bias,
        ..CalibrationSettings::default()
    };
    let input = CalibrationInput {
        accel_t_s: &series.accel_t,
        accel: &series.accel,
        gyro_t_s: &series.gyro_t,
        gyro: &series.gyro,
    };
    let mut report = calibrate(input, &settings).context("calibration failed")?;
    // A calibration describes one IMU: its noise model, measured apart, stays with it. A file
    // that is not a calibration is replaced, as it always was.
    if let Some(path) = &args.out
        && let Ok(Some(old)) = existing_calibration(path)
    {
        report.calibration.noise = old.noise;
    }
    let toml = report.calibration.to_toml();
    match &args.out {
        Some(path) => {
            std::fs::write(path, &toml).with_context(|| format!("writing {}", path.display()))?;
            print!("{}", figures(&report));
            println!("wrote {}", path.display());
        }
        None => {
            print!("{toml}");
            eprint!("{}", figures(&report));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recording_without_enough_orientations_is_refused_with_advice() {
        let scratch = tempfile::tempdir().expect("temp dir");
        let dir = scratch.path();
        let csv = dir.join("still.csv");
        // 40 s lying still, with a little noise: one orientation only.
        let rows: String = (0..4000)
            .map(|i| {
                let n = ((i * 7919) % 13) as f64 * 1e-3;
                format!("{},{n},{n},{n},{n},{},{}\n", i as f64 * 0.01, -n, 9.8 + n)
            })
            .collect();
        std::fs::write(&csv, rows).expect("write");
        let args = Args {
            csv: Some(csv),
            imu_tk: None,
            recording: None,
            allow_truncated: false,
            gravity: 9.80665,
            init_static: 30.0,
            gyro_scale_guess: 1.0,
            optimise_gyro_bias: false,
            out: Some(dir.join("cal.toml")),
            noise: false,
            gyro_unit: GyroUnit::Auto,
            accel_unit: AccelUnit::Auto,
            plot: None,
            curve: None,
        };
        let err = format!("{:#}", run(args, None).expect_err("one orientation"));
        assert!(err.contains("only 1 distinct static orientations"), "{err}");
        assert!(!dir.join("cal.toml").exists());
    }
}
