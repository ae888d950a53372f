//! `kestrel process --imu-csv FILE`: IMU-only dead reckoning from a CSV file (e.g. a
//! foot-mounted IMU).

use std::path::Path;

use anyhow::{Context, Result, bail};
use kestrel_method::{Calibration, EstimatorConfig};
use kestrel_types::MotionEventKind;

use super::estimate::{PLOT, estimate, path_and_end, plot_title, plot_trajectories, write_trajectory};
use super::{Args, Standstill};
use crate::imu_files;

/// The reader's part of the same rule: rows skipped for NaN or inf count against the input.
fn enough_rows(path: &Path, kept: usize, skipped: u64) -> Result<()> {
    if skipped as usize >= kept {
        bail!(
            "{}: {skipped} rows skipped because a value is not a finite number, {kept} left: no result is written from so little",
            path.display()
        );
    }
    Ok(())
}

/// Runs the estimator over the CSV file `imu_csv` and writes the trajectories.
pub fn run(
    args: &Args,
    imu_csv: &Path,
    mut estimator_config: EstimatorConfig,
    calibration: &Calibration,
) -> Result<()> {
    if args.standstill.is_some_and(|s| s != Standstill::Imu) {
        bail!(
            "--standstill lidar and both need LiDAR scans, and an IMU CSV has none: use --standstill imu, or process a recording with scans"
        );
    }
    let csv = imu_files::read_imu_csv(imu_csv)?;
    csv.non_finite.warn(imu_csv);
    enough_rows(imu_csv, csv.rows.len(), csv.non_finite.rows)?;
    super::choose_standstill(Some(Standstill::Imu), 0, &mut estimator_config);
    let samples =
        csv.samples(args.bag.gyro_unit, args.bag.accel_unit).with_context(|| format!("{}", imu_csv.display()))?;
    let n = samples.len();
    let outcome = estimate(estimator_config, calibration, &samples, &[], &[])?;

    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    write_trajectory(&args.out.join("trajectory.csv"), &outcome.corrected)?;
    write_trajectory(&args.out.join("trajectory_raw.csv"), &outcome.raw)?;
    let plot = args.out.join(PLOT);
    let title = plot_title(imu_csv);
    // The figure is no reason to lose the trajectories: a failure to draw it is a warning.
    let plotted =
        plot_trajectories(&plot, &title, ("standstill correction", &outcome.corrected), None, Some(&outcome.raw))
            .map_err(|e| eprintln!("kestrel: warning: {} not written: {e:#}", plot.display()))
            .is_ok();

    let (path, end) = path_and_end(&outcome.corrected);
    let (raw_path, raw_end) = path_and_end(&outcome.raw);
    let stops = outcome.events.iter().filter(|e| e.event_kind() == Some(MotionEventKind::StandstillBegan)).count();
    println!(
        "samples: {n} read, {} used, {} repeated stamps skipped",
        outcome.stats.imu_samples, outcome.stats.duplicate_stamps
    );
    if outcome.rejected.0 > 0 {
        println!("rejected: {} samples (first: {})", outcome.rejected.0, outcome.rejected.1.as_deref().unwrap_or(""));
    }
    if let Some(line) = super::estimate::gaps_line(&outcome.stats) {
        println!("{line}");
    }
    println!("standstills: {stops}");
    println!("corrected: path length {path:.3} m, end {end:.3} m from start");
    println!("raw:       path length {raw_path:.3} m, end {raw_end:.3} m from start");
    let figure = if plotted { format!(" and {}", plot.display()) } else { String::new() };
    println!(
        "wrote {}, {}{figure}",
        args.out.join("trajectory.csv").display(),
        args.out.join("trajectory_raw.csv").display(),
    );
    Ok(())
}
