//! ROS bags in: a user's ROS 1 bag (`.bag`) or rosbag2 (an MCAP file, or its directory)
//! with `sensor_msgs/Imu` and `sensor_msgs/LaserScan`, `MultiEchoLaserScan` (first echo) or
//! a 2D scan as `PointCloud2` ([`cloud`]) read into kestrel's [`ImuSample`]s and
//! [`LidarScan`]s, and a downward rangefinder's `sensor_msgs/Range` into [`RangeSample`]s,
//! which `kestrel process` hands to the same input stage as a kestrel recording and
//! `kestrel import` writes into one.
//!
//! - [`read`]: one pass over the bag ([`ros1`] with the `rosbag` crate, [`ros2`] with the
//!   `mcap` crate or, for `.db3`, `rusqlite`), the topics chosen ([`source`]), the messages decoded ([`msg`]) and
//!   converted ([`convert`]: `header.stamp` is the stamp, `seq` the index on the topic,
//!   beams without a return counted and set to range 0, non-finite IMU messages refused
//!   and counted);
//! - [`mounting`]: `body_from_lidar` from a URDF (`urdf-rs`) or the bag's `/tf_static`,
//!   along the chain of joints from the IMU's frame to the scan's;
//! - [`checks`]: what looks wrong in the data (units, stamps, two clocks, frames), one
//!   line each with the flag that fixes it.
//!
//! Not for: writing bags, other message types, or deciding what the estimator does with the samples. The rangefinder's
//! mounting is the configured `[estimator.range]` one (not looked up in a URDF or
//! `/tf_static`).
//!
//! ## Adding a message type
//! A [`msg::MsgType`] variant with its ROS 1 and ROS 2 names, its decoding in
//! [`msg::decode_ros1`] and [`msg::decode_cdr`] (a test with bytes of each), and its
//! conversion in [`convert`]; [`read`] then picks topics of it like the others.

pub mod checks;
pub mod cloud;
pub mod convert;
mod error;
pub mod mounting;
pub mod msg;
pub mod ros1;
pub mod ros2;
pub mod source;

use std::path::{Path, PathBuf};

use kestrel_types::{ImuSample, LIDAR_SCAN_CAPACITY, LidarScan, RangeSample};

pub use checks::Finding;
pub use convert::{Refused, ScanCounts, Units};
pub use error::BagError;
pub use mounting::{FrameTree, Mounting, MountingSource};
pub use source::TopicInfo;

use msg::{Msg, MsgType};
use source::Decoded;

/// Which kind of bag a file is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// A ROS 1 bag (format 2.0).
    Ros1,
    /// A rosbag2 MCAP file or directory.
    Rosbag2Mcap,
    /// A rosbag2 sqlite3 (`.db3`) file or directory.
    Rosbag2Sqlite3,
}

impl std::fmt::Display for Format {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Ros1 => "ROS 1 bag",
            Self::Rosbag2Mcap => "rosbag2 MCAP",
            Self::Rosbag2Sqlite3 => "rosbag2 sqlite3",
        })
    }
}

/// How to read a bag.
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// The IMU topic (needed when the bag has several).
    pub imu_topic: Option<String>,
    /// The scan topic (needed when the bag has several).
    pub scan_topic: Option<String>,
    /// The downward rangefinder's topic (needed when the bag has several `Range` topics).
    pub range_topic: Option<String>,
    /// The bag's units, as the user names them (REP 103's SI by default).
    pub units: Units,
    /// The user named the gyro's unit (the checks then say so).
    pub gyro_unit_given: bool,
    /// The user named the accelerometer's unit.
    pub accel_unit_given: bool,
    /// Added to every scan's stamp, ns (the LiDAR's clock onto the IMU's).
    pub lidar_time_offset_ns: i64,
    /// A URDF with the joints from the IMU's frame to the scan's.
    pub urdf: Option<PathBuf>,
    /// The IMU's frame (link) instead of the one its messages name.
    pub imu_frame: Option<String>,
    /// The scan's frame (link) instead of the one its messages name.
    pub scan_frame: Option<String>,
}

/// What was read from a bag.
#[derive(Debug)]
pub struct Bag {
    /// The bag.
    pub path: PathBuf,
    /// Its kind.
    pub format: Format,
    /// The IMU topic read.
    pub imu_topic: TopicInfo,
    /// The scan topic read, if the bag has one.
    pub scan_topic: Option<TopicInfo>,
    /// The IMU samples, in stamp order.
    pub imu: Vec<ImuSample>,
    /// The scans, in stamp order.
    pub scans: Vec<Box<LidarScan>>,
    /// The rangefinder topic read, if the bag has one.
    pub range_topic: Option<TopicInfo>,
    /// The rangefinder's samples, in stamp order (those that are not valid included).
    pub ranges: Vec<RangeSample>,
    /// Range messages refused (a stamp before 1970).
    pub ranges_refused: Refused,
    /// Range samples that hold no valid distance (REP 117's ±inf, NaN, out of range).
    pub ranges_invalid: u64,
    /// IMU messages refused (a value not finite, no measurement, a stamp before 1970).
    pub imu_refused: Refused,
    /// What converting the scans counted.
    pub scan_counts: ScanCounts,
    /// The LiDAR's mounting and its source; `None` without scans.
    pub mounting: Option<Mounting>,
    /// What looks wrong, one line each.
    pub findings: Vec<Finding>,
}

fn decode_error(path: &Path, t: &Decoded) -> Option<BagError> {
    t.error.as_ref().map(|(index, reason)| BagError::Decode {
        path: path.to_path_buf(),
        topic: t.info.name.clone(),
        index: *index,
        ty: t.info.type_name.clone(),
        reason: reason.clone(),
    })
}

/// Reads the IMU and scan topics of the bag at `path`.
pub fn read(path: &Path, options: &Options) -> Result<Bag, BagError> {
    // A ROS 1 bag by its magic, else a rosbag2 (a directory, or one storage file; any other
    // file is taken for MCAP: the caller tells a kestrel recording apart first).
    let (format, topics) = if !path.is_dir() && ros1::is_ros1(path) {
        (Format::Ros1, source::collect(|f| ros1::visit(path, f))?)
    } else {
        let files = ros2::files(path)?;
        let format = match files[0].storage {
            ros2::Storage::Mcap => Format::Rosbag2Mcap,
            ros2::Storage::Sqlite3 => Format::Rosbag2Sqlite3,
        };
        (format, source::collect(|f| files.iter().try_for_each(|file| ros2::visit_file(file, f)))?)
    };
    let imu_topic =
        source::choose(path, &topics, |t| t == MsgType::Imu, options.imu_topic.as_deref(), "IMU", "--imu-topic")?
            .ok_or_else(|| BagError::Topics {
                path: path.to_path_buf(),
                reason: "no sensor_msgs/Imu topic: kestrel needs an IMU".to_string(),
            })?;
    let scan_topic =
        source::choose(path, &topics, MsgType::is_scan, options.scan_topic.as_deref(), "scan", "--scan-topic")?;
    let range_topic = source::choose(
        path,
        &topics,
        |t| t == MsgType::Range,
        options.range_topic.as_deref(),
        "rangefinder",
        "--range-topic",
    )?;
    for t in std::iter::once(imu_topic).chain(scan_topic).chain(range_topic) {
        if let Some(e) = decode_error(path, t) {
            return Err(e);
        }
    }

    let imu_msgs = imu_topic.messages.iter().filter_map(|(r, m)| match m {
        Msg::Imu(m) => Some((*r, m)),
        _ => None,
    });
    let (imu, imu_refused) = convert::imu_samples(imu_msgs, options.units);
    let imu_frames = checks::frames_named(imu_topic.messages.iter().filter_map(|(_, m)| match m {
        Msg::Imu(m) => Some(m.header.frame_id.as_str()),
        _ => None,
    }));

    let mut scan_counts = ScanCounts::default();
    let mut scans = Vec::new();
    let mut scan_frames = Vec::new();
    if let Some(t) = scan_topic {
        let msgs: Vec<(u64, &msg::ScanMsg)> = t
            .messages
            .iter()
            .filter_map(|(r, m)| match m {
                Msg::Scan(s) => Some((*r, s)),
                _ => None,
            })
            .collect();
        scan_frames = checks::frames_named(msgs.iter().map(|(_, m)| m.header.frame_id.as_str()));
        for (index, (receive_ns, m)) in (0u64..).zip(msgs) {
            match convert::lidar_scan(m, index, options.lidar_time_offset_ns, &mut scan_counts) {
                Ok(Some(scan)) => scans.push((scan, receive_ns)),
                Ok(None) => {}
                Err(convert::ScanError::TooManyBeams(beams)) => {
                    return Err(BagError::TooManyBeams {
                        path: path.to_path_buf(),
                        topic: t.info.name.clone(),
                        index,
                        beams,
                        capacity: LIDAR_SCAN_CAPACITY,
                    });
                }
            }
        }
    }

    let findings = checks::run(&checks::Inputs {
        imu: &imu,
        scans: &scans,
        lidar_offset_ns: options.lidar_time_offset_ns,
        imu_frames: &imu_frames,
        scan_frames: &scan_frames,
        without_beam_time: scan_counts.without_beam_time,
        gyro_unit_given: options.gyro_unit_given,
        accel_unit_given: options.accel_unit_given,
    });

    let mounting = match scan_topic {
        None => None,
        Some(_) => {
            let imu_frame = options.imu_frame.clone().or_else(|| imu_frames.first().cloned()).unwrap_or_default();
            let scan_frame = options.scan_frame.clone().or_else(|| scan_frames.first().cloned()).unwrap_or_default();
            Some(find_mounting(&topics, options.urdf.as_deref(), imu_frame, scan_frame)?)
        }
    };

    let (mut ranges, ranges_refused, ranges_invalid) =
        convert::range_samples(range_topic.iter().flat_map(|t| t.messages.iter()).filter_map(|(_, m)| match m {
            Msg::Range(r) => Some(r),
            _ => None,
        }));

    let mut imu: Vec<ImuSample> = imu.into_iter().map(|(s, _)| s).collect();
    imu.sort_by_key(|s| s.stamp_ns);
    let mut scans: Vec<Box<LidarScan>> = scans.into_iter().map(|(s, _)| s).collect();
    scans.sort_by_key(|s| s.stamp_ns);
    ranges.sort_by_key(|s| s.stamp_ns);
    Ok(Bag {
        path: path.to_path_buf(),
        format,
        imu_topic: imu_topic.info.clone(),
        scan_topic: scan_topic.map(|t| t.info.clone()),
        imu,
        scans,
        range_topic: range_topic.map(|t| t.info.clone()),
        ranges,
        ranges_refused,
        ranges_invalid,
        imu_refused,
        scan_counts,
        mounting,
        findings,
    })
}

/// The mounting from the URDF if given (its frames must be there), else from `/tf_static`
/// if it connects the two frames, else the configured one.
fn find_mounting(
    topics: &[Decoded],
    urdf: Option<&Path>,
    imu_frame: String,
    scan_frame: String,
) -> Result<Mounting, BagError> {
    if let Some(urdf) = urdf {
        let tree = FrameTree::from_urdf(urdf)?;
        let body_from_lidar = tree.lookup(&imu_frame, &scan_frame).map_err(|e| {
            BagError::Mounting(format!(
                "{}: the mounting from the IMU's frame {imu_frame} to the scan's frame {scan_frame}: {e}; pass --imu-frame LINK / --scan-frame LINK to name the links the messages mean",
                urdf.display()
            ))
        })?;
        return Ok(Mounting {
            source: MountingSource::Urdf(urdf.to_path_buf()),
            body_from_lidar: Some(body_from_lidar),
            imu_frame,
            scan_frame,
        });
    }
    let tf: Vec<msg::TransformMsg> = topics
        .iter()
        .filter(|t| t.ty == MsgType::TfMessage && source::same_topic(&t.info.name, "/tf_static"))
        .flat_map(|t| t.messages.iter())
        .filter_map(|(_, m)| match m {
            Msg::Tf(ts) => Some(ts.iter().cloned()),
            _ => None,
        })
        .flatten()
        .collect();
    let tree = FrameTree::from_tf(&tf);
    if let Ok(body_from_lidar) = tree.lookup(&imu_frame, &scan_frame) {
        return Ok(Mounting {
            source: MountingSource::TfStatic,
            body_from_lidar: Some(body_from_lidar),
            imu_frame,
            scan_frame,
        });
    }
    Ok(Mounting { source: MountingSource::Configured, body_from_lidar: None, imu_frame, scan_frame })
}
