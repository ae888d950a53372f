//! `kestrel process FILE.mcap`: the estimator over a recording's IMU samples and scans, in
//! one process, as fast as the CPU allows; writes the trajectories, the corrected cloud
//! (`cloud.ply`) and `summary.txt`.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use kestrel_method::estimator::Correction;
use kestrel_method::{Calibration, EstimatorConfig};
use kestrel_recording::Sample;
use kestrel_types::{ImuSample, LidarScan, MotionEventKind, RangeSample, WorldPoint};

use super::Args;
use super::estimate::{self, Outcome, PLOT};
use crate::{bag_cli, recording_cli};

/// The standstill correction's trajectory, written beside scan matching's.
pub const STANDSTILL_CSV: &str = "trajectory_standstill.csv";

/// Binary little-endian PLY: float32 `x y z intensity` and uint32 `scan` (the `seq` of the
/// scan the point came from, so one revolution can be picked out).
pub fn write_cloud(path: &Path, cloud: &[(WorldPoint, u64)]) -> Result<()> {
    let xyz: Vec<[f32; 3]> = cloud.iter().map(|(p, _)| p.position_m).collect();
    let intensity: Vec<f32> = cloud.iter().map(|(p, _)| p.intensity).collect();
    let scan: Vec<u32> = cloud.iter().map(|&(_, s)| s as u32).collect();
    kestrel_cloud::write_ply(
        path,
        "kestrel process: corrected world-frame points, z up, metres",
        &xyz,
        &[kestrel_cloud::Column::Float("intensity", &intensity), kestrel_cloud::Column::UInt("scan", &scan)],
    )
    .with_context(|| format!("writing {}", path.display()))
}

/// What the estimator reads of a recording, each sorted by stamp (the estimator's order).
#[derive(Debug, Default)]
pub struct Inputs {
    /// `imu/raw`.
    pub imu: Vec<ImuSample>,
    /// `lidar/scan`.
    pub scans: Vec<Box<LidarScan>>,
    /// `range/down`.
    pub ranges: Vec<RangeSample>,
}

/// Reads the recording's IMU samples, scans and rangefinder samples, and how many samples
/// of other topics it holds.
fn read(path: &Path, allow_truncated: bool) -> Result<(Inputs, u64)> {
    let rec = recording_cli::open(path)?;
    let bar = recording_cli::progress(recording_cli::lossless_messages(&rec), "reading");
    let (mut inputs, mut other) = (Inputs::default(), 0u64);
    let mut end = None;
    for m in rec.messages()? {
        bar.inc(1);
        match m {
            Ok(m) => match m.sample {
                Sample::ImuRaw(s) => inputs.imu.push(s),
                Sample::LidarScan(s) => inputs.scans.push(s),
                Sample::RangeDown(s) => inputs.ranges.push(s),
                _ => other += 1,
            },
            Err(e) => {
                end = Some(e);
                break;
            }
        }
    }
    bar.finish_and_clear();
    if let Some(e) = end {
        recording_cli::stream_ended(e, allow_truncated)?;
    }
    // The recorder writes in receive order; the estimator wants stamp order.
    inputs.imu.sort_by_key(|s| s.stamp_ns);
    inputs.scans.sort_by_key(|s| s.stamp_ns);
    inputs.ranges.sort_by_key(|s| s.stamp_ns);
    Ok((inputs, other))
}

/// Runs the estimator over `recording` and writes everything into `out`.
pub fn run(args: &Args, recording: &Path, mut config: EstimatorConfig, calibration: &Calibration) -> Result<()> {
    let (inputs, other) = read(recording, args.allow_truncated)?;
    if inputs.imu.is_empty() {
        anyhow::bail!("{} has no IMU samples on its lossless channel /kestrel/imu/raw", recording.display());
    }
    let mut header = vec![format!("recording: {}", recording.display())];
    // An imported bag carries its LiDAR mounting, so that it processes as the bag does.
    let imported = recording_cli::open(recording)?.metadata(bag_cli::IMPORT_METADATA)?;
    if let Some(line) = imported.map(|m| bag_cli::apply_imported_mounting(&m, &mut config)).transpose()?.flatten() {
        header.push(line);
    }
    header.push(super::choose_standstill(args.standstill, inputs.scans.len(), &mut config));
    process(recording, &header.join("\n"), inputs, other, &args.out, config, calibration)
}

/// The estimator over samples and scans from any file (`input`), with everything written
/// into `out` and `header` (what was read, which mounting and detector) at the top of the
/// summary.
pub fn process(
    input: &Path,
    header: &str,
    inputs: Inputs,
    other: u64,
    out: &Path,
    config: EstimatorConfig,
    calibration: &Calibration,
) -> Result<()> {
    let (n_imu, n_scans, n_ranges) = (inputs.imu.len(), inputs.scans.len(), inputs.ranges.len());
    let spinner = recording_cli::progress(None, "estimating");
    let started = std::time::Instant::now();
    let mut standstill_config = config.clone();
    let outcome: Outcome = estimate::estimate(config, calibration, &inputs.imu, &inputs.scans, &inputs.ranges)?;
    let elapsed = started.elapsed();
    // Scan matching is set beside the paper's correction of the same input, so that what the
    // LiDAR changed can be seen (and its figures compared) without a second command.
    // Neither the second run nor the figure may cost the user the main result: each failure is
    // a line of the summary.
    let mut failed = Vec::new();
    let standstill = match outcome.matches {
        Some(_) => {
            standstill_config.correction = Correction::Standstill;
            match estimate::estimate(standstill_config, calibration, &inputs.imu, &inputs.scans, &inputs.ranges) {
                Ok(s) => Some(s),
                Err(e) => {
                    failed.push(format!("without scan matching: the standstill correction failed ({e:#})"));
                    None
                }
            }
        }
        None => None,
    };
    spinner.finish_and_clear();

    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    estimate::write_trajectory(&out.join("trajectory.csv"), &outcome.corrected)?;
    estimate::write_trajectory(&out.join("trajectory_raw.csv"), &outcome.raw)?;
    if let Some(s) = &standstill {
        estimate::write_trajectory(&out.join(STANDSTILL_CSV), &s.corrected)?;
    }
    write_cloud(&out.join("cloud.ply"), &outcome.cloud)?;
    let title = estimate::plot_title(input);
    // Scan matching's own raw trajectory is its filter's: the IMU alone is the standstill run's.
    let (label, beside, raw) = match (&standstill, outcome.matches) {
        (Some(s), _) => {
            ("scan-matching", Some(("standstill correction (the paper's)", &s.corrected[..])), Some(&s.raw[..]))
        }
        (None, Some(_)) => ("scan-matching", None, None),
        (None, None) => ("standstill correction", None, Some(&outcome.raw[..])),
    };
    let plotted = estimate::plot_trajectories(&out.join(PLOT), &title, (label, &outcome.corrected), beside, raw)
        .map_err(|e| failed.push(format!("{PLOT} not written: {e:#}")))
        .is_ok();

    let (path, end) = estimate::path_and_end(&outcome.corrected);
    let (raw_path, raw_end) = estimate::path_and_end(&outcome.raw);
    let stops = outcome.events.iter().filter(|e| e.event_kind() == Some(MotionEventKind::StandstillBegan)).count();
    let span_s = match (outcome.raw.first(), outcome.raw.last()) {
        (Some(a), Some(b)) => (b.stamp_ns - a.stamp_ns) as f64 * 1e-9,
        _ => 0.0,
    };
    let mut summary = String::new();
    let _ = writeln!(summary, "{header}");
    let ranges = if n_ranges > 0 { format!(", {n_ranges} rangefinder samples") } else { String::new() };
    let _ =
        writeln!(summary, "input: {n_imu} IMU samples, {n_scans} scans{ranges}, {other} other samples; {span_s:.3} s");
    let _ = writeln!(
        summary,
        "estimator: {:.3} s, {:.0}x real time",
        elapsed.as_secs_f64(),
        span_s / elapsed.as_secs_f64().max(1e-9)
    );
    if outcome.rejected.0 > 0 {
        let _ = writeln!(
            summary,
            "rejected: {} samples (first: {})",
            outcome.rejected.0,
            outcome.rejected.1.as_deref().unwrap_or("")
        );
    }
    if let Some(line) = estimate::gaps_line(&outcome.stats) {
        let _ = writeln!(summary, "{line}");
    }
    let t0 = outcome.raw.first().map_or(0, |p| p.stamp_ns);
    let intervals = estimate::standstills_line(&estimate::standstills(&outcome.events, t0));
    let _ = writeln!(summary, "standstills: {stops}{intervals}");
    let _ = writeln!(summary, "{}", estimate::correction_line(outcome.matches.as_ref()));
    let _ = writeln!(
        summary,
        "corrected: {} poses, path length {path:.3} m, end {end:.3} m from start",
        outcome.corrected.len()
    );
    let _ = writeln!(
        summary,
        "raw:       {} poses, path length {raw_path:.3} m, end {raw_end:.3} m from start",
        outcome.raw.len()
    );
    let mut written = String::from("trajectory.csv, trajectory_raw.csv");
    if let Some(s) = &standstill {
        let (path, end) = estimate::path_and_end(&s.corrected);
        let _ = writeln!(
            summary,
            "without scan matching (the standstill correction of the same input): path length {path:.3} m, end {end:.3} m from start"
        );
        written += &format!(", {STANDSTILL_CSV}");
    }
    if plotted {
        written += &format!(", {PLOT}");
    }
    let _ = writeln!(summary, "cloud: {} points", outcome.cloud.len());
    for line in &failed {
        let _ = writeln!(summary, "{line}");
    }
    let _ = writeln!(summary, "wrote {written}, cloud.ply, summary.txt in {}", out.display());
    std::fs::write(out.join("summary.txt"), &summary)
        .with_context(|| format!("writing {}", out.join("summary.txt").display()))?;
    print!("{summary}");
    Ok(())
}
