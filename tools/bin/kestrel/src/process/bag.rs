//! `kestrel process BAG`: a ROS bag read by `kestrel-bags` (the topics, the units, the
//! mounting from `--urdf` or `/tf_static`, the checks), then the very path of a recording.

use std::path::Path;

use anyhow::Result;
use kestrel_method::{Calibration, EstimatorConfig};

use super::{Args, recording};
use crate::bag_cli;

/// True when `path` is a ROS bag rather than a kestrel recording: a directory (rosbag2), a
/// ROS 1 bag, a rosbag2 sqlite3 file, a rosbag2 storage file compressed whole (`.zstd`), or
/// a finished MCAP file without kestrel's lossless channels.
pub fn is_bag(path: &Path) -> bool {
    let zstd = path.extension().is_some_and(|e| e == "zstd");
    if path.is_dir() || zstd || kestrel_bags::ros1::is_ros1(path) || kestrel_bags::ros2::is_sqlite3(path) {
        return true;
    }
    match kestrel_recording::Recording::open(path) {
        Ok(rec) => rec
            .summary()
            .is_some_and(|s| !s.channels.values().any(|c| kestrel_recording::reader::kestrel_topic(c).is_some())),
        Err(_) => false,
    }
}

/// Runs the estimator over the bag at `path` and writes everything into `args.out`.
pub fn run(args: &Args, path: &Path, mut config: EstimatorConfig, calibration: &Calibration) -> Result<()> {
    let bag = bag_cli::read(path, &args.bag)?;
    let mut header = vec![bag_cli::describe(&bag)];
    if let Some(m) = &bag.mounting {
        bag_cli::apply_mounting(m, &mut config);
        header.push(m.to_string());
    }
    header.push(super::choose_standstill(args.standstill, bag.scans.len(), &mut config));
    let inputs = recording::Inputs { imu: bag.imu, scans: bag.scans, ranges: bag.ranges };
    recording::process(path, &header.join("\n"), inputs, 0, &args.out, config, calibration)
}
