//! The files of an offline run: `truth_trajectory.csv`, `truth_cloud.ply`,
//! `truth_calibration.toml` and `recording.mcap`.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use kestrel_recording::{RecordingWriter, WriterOptions};
use kestrel_types::{IMU_RAW, LIDAR_SCAN, RANGE_DOWN};

use crate::simulation::{SimEvent, Simulation};

/// A file that could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The OS refused.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The cloud could not be written.
    #[error("{0}")]
    Cloud(String),
    /// The recording could not be written.
    #[error("{path}: {reason}")]
    Recording {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> OutputError + '_ {
    move |source| OutputError::Io { path: path.to_path_buf(), source }
}

/// Seconds with nine decimals from nanoseconds, exactly.
fn seconds(ns: u64) -> String {
    format!("{}.{:09}", ns / 1_000_000_000, ns % 1_000_000_000)
}

/// Writes the body's true pose at every IMU sample: `t_s,x,y,z,qw,qx,qy,qz`, `t_s` on the
/// recording's clock (the IMU stamps), quaternion `world_from_body`, Hamilton.
pub fn write_truth_trajectory(sim: &Simulation, path: &Path) -> Result<(), OutputError> {
    let mut out = BufWriter::new(File::create(path).map_err(io(path))?);
    writeln!(out, "t_s,x,y,z,qw,qx,qy,qz").map_err(io(path))?;
    for (stamp_ns, s) in sim.truth() {
        let p = s.position_m;
        let q = s.world_from_body.quaternion();
        writeln!(out, "{},{},{},{},{},{},{},{}", seconds(stamp_ns), p.x, p.y, p.z, q.w, q.i, q.j, q.k)
            .map_err(io(path))?;
    }
    out.flush().map_err(io(path))
}

/// Writes the world's surfaces sampled every `spacing_m`.
pub fn write_truth_cloud(sim: &Simulation, spacing_m: f64, path: &Path) -> Result<usize, OutputError> {
    let points = sim.scenario().world.truth_cloud(spacing_m);
    let comment = format!("kestrel sim {}: ground truth, surfaces sampled every {spacing_m} m", sim.scenario().name);
    kestrel_cloud::write_ply(path, &comment, &points, &[]).map_err(|e| OutputError::Cloud(e.to_string()))?;
    Ok(points.len())
}

/// Writes the calibration that undoes the device's errors, in the TOML of `kestrel
/// calibrate`.
pub fn write_truth_calibration(sim: &Simulation, path: &Path) -> Result<(), OutputError> {
    let text = format!(
        "# kestrel sim: the exact inverse of simulated IMU device {}'s systematic errors\n# (a = T_a K_a (raw - b_a), w = T_g K_g (raw - b_g)); the bias is its value at the start.\n{}",
        sim.config().device,
        sim.truth_calibration().to_toml()
    );
    std::fs::write(path, text).map_err(io(path))
}

/// Counts of what [`write_recording`] wrote.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RecordingCounts {
    /// IMU samples.
    pub imu_samples: u64,
    /// LiDAR revolutions.
    pub scans: u64,
    /// LiDAR points (with and without return).
    pub points: u64,
    /// Rangefinder samples (valid or not).
    pub ranges: u64,
}

/// Writes the run as live acquisition would have been recorded: `imu/raw`, `lidar/scan` (and
/// `range/down` when the device carries a rangefinder)
/// on the recorder's default channels (lossless kestrel channels plus ROS 2 mirrors), each
/// logged when it became available (an IMU sample at its stamp, a scan at its last point).
/// `path` must not exist.
pub fn write_recording(sim: &Simulation, path: &Path) -> Result<RecordingCounts, OutputError> {
    let fail =
        |e: kestrel_recording::WriteError| OutputError::Recording { path: path.to_path_buf(), reason: e.to_string() };
    let mut writer =
        RecordingWriter::new(path, WriterOptions { wall_clock_metadata: false, ..WriterOptions::default() })
            .map_err(fail)?;
    let mut counts = RecordingCounts::default();
    sim.run(|event| match event {
        SimEvent::Imu(s) => {
            counts.imu_samples += 1;
            writer.write(s.stamp_ns, IMU_RAW.wrap(s))
        }
        SimEvent::Scan(scan) => {
            counts.scans += 1;
            counts.points += scan.len() as u64;
            writer.write(scan.stamp_ns + scan.duration_ns, LIDAR_SCAN.wrap(scan))
        }
        SimEvent::Range(r) => {
            counts.ranges += 1;
            writer.write(r.stamp_ns, RANGE_DOWN.wrap(r))
        }
    })
    .map_err(fail)?;
    writer.finish().map_err(fail)?;
    Ok(counts)
}
