//! `kestrel import BAG OUT.mcap`: a ROS bag (ROS 1 `.bag`, rosbag2 MCAP or directory) as a
//! kestrel recording, read exactly as `kestrel process BAG` reads it, so that
//! `kestrel process OUT.mcap` gives the same trajectory and `kestrel replay OUT.mcap` plays
//! the bag through the live pipeline. The LiDAR's mounting goes into the recording's
//! `kestrel.import` metadata (which `process` applies) and is printed as the lines of
//! `[estimator.projection]` a live estimator needs.

use std::path::PathBuf;

use anyhow::{Context, Result};
use kestrel_recording::{RecordingWriter, WriterOptions};
use kestrel_types::{IMU_RAW, LIDAR_SCAN};

use crate::bag_cli::{self, BagArgs};

/// Write a ROS bag as a kestrel recording.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The bag: a ROS 1 `.bag`, a rosbag2 MCAP file or a rosbag2 directory.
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
    let bag = bag_cli::read(&args.bag, &args.read)?;
    // No wall-clock metadata: the same bag gives the same bytes.
    let options = WriterOptions { wall_clock_metadata: false, ..WriterOptions::default() };
    let mut w = RecordingWriter::new(&args.out, options)?;
    w.write_metadata(bag_cli::IMPORT_METADATA, bag_cli::import_metadata(&bag))?;
    // Merged in stamp order, each logged at its stamp, as offline writers do; an IMU
    // sample goes before a scan of the same stamp.
    let mut scans = bag.scans.iter().peekable();
    for s in &bag.imu {
        while let Some(scan) = scans.next_if(|scan| scan.stamp_ns < s.stamp_ns) {
            w.write_sample(LIDAR_SCAN, scan)?;
        }
        w.write_sample(IMU_RAW, s)?;
    }
    for scan in scans {
        w.write_sample(LIDAR_SCAN, scan)?;
    }
    let stats = w.finish().with_context(|| format!("finishing {}", args.out.display()))?;
    println!("{}", bag_cli::describe(&bag));
    if let Some(m) = &bag.mounting {
        println!("{m}");
    }
    println!(
        "wrote {}: {} IMU samples, {} scans, {} bytes",
        args.out.display(),
        bag.imu.len(),
        bag.scans.len(),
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
