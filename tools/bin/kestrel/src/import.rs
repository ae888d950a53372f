//! `kestrel import BAG OUT.mcap`: a ROS bag (ROS 1 `.bag`, rosbag2 MCAP or directory) as a
//! kestrel recording, read exactly as `kestrel process BAG` reads it, so that
//! `kestrel process OUT.mcap` gives the same trajectory and `kestrel replay OUT.mcap` plays
//! the bag through the live pipeline. The LiDAR's mounting goes into the recording's
//! `kestrel.import` metadata (which `process` applies) and is printed as the lines of
//! `[estimator.projection]` a live estimator needs.
//!
//! A MAVLink telemetry log (`.tlog`) imports too: its IMU messages (the first kind seen,
//! `HIGHRES_IMU` preferred) as `imu/raw`, stamped with the log's receive times, axes as the
//! autopilot sends them (FRD).

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use kestrel_drivers::mavlink_imu::MavlinkConfig;
use kestrel_drivers::tlog::TlogDecoder;
use kestrel_recording::{RecordingWriter, WriterOptions};
use kestrel_types::{IMU_RAW, ImuSample, LIDAR_SCAN, RANGE_DOWN};

use crate::bag_cli::{self, BagArgs};

/// Write a ROS bag as a kestrel recording.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The bag: a ROS 1 `.bag`, a rosbag2 MCAP file or a rosbag2 directory; or a MAVLink
    /// telemetry log (`.tlog`).
    #[arg(value_name = "BAG")]
    bag: PathBuf,
    /// The recording to write (never overwritten).
    #[arg(value_name = "OUT.mcap")]
    out: PathBuf,
    /// How to read the bag.
    #[command(flatten)]
    read: BagArgs,
}

/// Runs `kestrel import`.
pub fn run(args: Args) -> Result<()> {
    if args.bag.extension().is_some_and(|e| e.eq_ignore_ascii_case("tlog")) {
        return import_tlog(&args);
    }
    let bag = bag_cli::read(&args.bag, &args.read)?;
    // No wall-clock metadata: the same bag gives the same bytes.
    let options = WriterOptions { wall_clock_metadata: false, ..WriterOptions::default() };
    let mut w = RecordingWriter::new(&args.out, options)?;
    w.write_metadata(bag_cli::IMPORT_METADATA, bag_cli::import_metadata(&bag))?;
    // Merged in stamp order, each logged at its stamp, as offline writers do; an IMU
    // sample goes before a scan or a rangefinder sample of the same stamp.
    let mut scans = bag.scans.iter().peekable();
    let mut ranges = bag.ranges.iter().peekable();
    for s in &bag.imu {
        while let Some(scan) = scans.next_if(|scan| scan.stamp_ns < s.stamp_ns) {
            w.write_sample(LIDAR_SCAN, scan)?;
        }
        while let Some(r) = ranges.next_if(|r| r.stamp_ns < s.stamp_ns) {
            w.write_sample(RANGE_DOWN, r)?;
        }
        w.write_sample(IMU_RAW, s)?;
    }
    for scan in scans {
        w.write_sample(LIDAR_SCAN, scan)?;
    }
    for r in ranges {
        w.write_sample(RANGE_DOWN, r)?;
    }
    let stats = w.finish().with_context(|| format!("finishing {}", args.out.display()))?;
    println!("{}", bag_cli::describe(&bag));
    if let Some(m) = &bag.mounting {
        println!("{m}");
    }
    println!(
        "wrote {}: {} IMU samples, {} scans, {} rangefinder samples, {} bytes",
        args.out.display(),
        bag.imu.len(),
        bag.scans.len(),
        bag.ranges.len(),
        stats.bytes
    );
    if let Some(lines) = bag.mounting.as_ref().and_then(bag_cli::config_lines) {
        println!(
            "kestrel process {} applies this mounting itself; for kestrel replay into a live kestrel-estimator, put into its configuration:\n{lines}",
            args.out.display()
        );
    }
    Ok(())
}

/// A telemetry log's IMU samples as a recording.
fn import_tlog(args: &Args) -> Result<()> {
    let bytes = std::fs::read(&args.bag).with_context(|| format!("reading {}", args.bag.display()))?;
    let mut decoder = TlogDecoder::new(MavlinkConfig::default());
    let mut imu: Vec<ImuSample> = Vec::new();
    decoder.push(&bytes, &mut |s| imu.push(*s));
    decoder.finish(&mut |s| imu.push(*s));
    let stats = decoder.stats();
    if imu.is_empty() {
        bail!(
            "{}: no IMU message (HIGHRES_IMU, SCALED_IMU, RAW_IMU) in {} records of the telemetry log",
            args.bag.display(),
            stats.records
        );
    }
    for (i, s) in imu.iter_mut().enumerate() {
        s.seq = i as u64;
    }
    let options = WriterOptions { wall_clock_metadata: false, ..WriterOptions::default() };
    let mut w = RecordingWriter::new(&args.out, options)?;
    for s in &imu {
        w.write_sample(IMU_RAW, s)?;
    }
    let written = w.finish().with_context(|| format!("finishing {}", args.out.display()))?;
    println!(
        "telemetry log {}: {} records, {} bytes skipped, {} checksum errors",
        args.bag.display(),
        stats.records,
        stats.bytes_skipped,
        stats.checksum_errors
    );
    println!("wrote {}: {} IMU samples, {} bytes", args.out.display(), imu.len(), written.bytes);
    Ok(())
}
