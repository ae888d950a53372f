//! What `kestrel process BAG` and `kestrel import BAG` share: the flags of a ROS bag, the
//! one reading of it (`kestrel-bags`), its warnings, and its mounting as the estimator's
//! configuration, in an imported recording's metadata and back.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use kestrel_bags::{Bag, Mounting};
use kestrel_method::EstimatorConfig;

use crate::imu_files::{AccelUnit, GyroUnit};

/// The metadata record of an imported recording.
pub const IMPORT_METADATA: &str = "kestrel.import";

/// How to read a ROS bag.
#[derive(Debug, Clone, clap::Args)]
pub struct BagArgs {
    /// The bag's IMU topic, when it has several `sensor_msgs/Imu` topics.
    #[arg(long = "imu-topic", value_name = "TOPIC")]
    pub imu_topic: Option<String>,
    /// The bag's scan topic (`LaserScan` or `MultiEchoLaserScan`), when it has several.
    #[arg(long = "scan-topic", value_name = "TOPIC")]
    pub scan_topic: Option<String>,
    /// The bag's downward rangefinder topic (`sensor_msgs/Range`), when it has several; its
    /// mounting is `[estimator.range]`'s.
    #[arg(long = "range-topic", value_name = "TOPIC")]
    pub range_topic: Option<String>,
    /// A URDF whose joints lead from the IMU's frame to the scan's: the LiDAR's mounting
    /// (without it: the bag's `/tf_static`, else the configured `body_from_lidar`).
    #[arg(long, value_name = "FILE")]
    pub urdf: Option<PathBuf>,
    /// The IMU's link in the URDF or `/tf_static`, instead of its messages' `frame_id`.
    #[arg(long = "imu-frame", value_name = "LINK")]
    pub imu_frame: Option<String>,
    /// The scan's link in the URDF or `/tf_static`, instead of its messages' `frame_id`.
    #[arg(long = "scan-frame", value_name = "LINK")]
    pub scan_frame: Option<String>,
    /// Seconds added to every scan's stamp, when the LiDAR's stamps come from another clock
    /// than the IMU's.
    #[arg(long = "lidar-time-offset", value_name = "SECONDS", allow_hyphen_values = true)]
    pub lidar_time_offset: Option<f64>,
    /// Unit of the gyro readings: auto is the CSV header's word, and a bag's rad/s (REP 103).
    #[arg(long = "gyro-unit", value_enum, default_value = "auto")]
    pub gyro_unit: GyroUnit,
    /// Unit of the accelerometer readings: auto is the CSV header's word, and a bag's m/s².
    #[arg(long = "accel-unit", value_enum, default_value = "auto")]
    pub accel_unit: AccelUnit,
}

impl BagArgs {
    fn options(&self) -> Result<kestrel_bags::Options> {
        let offset_ns = match self.lidar_time_offset {
            None => 0,
            Some(s) if s.is_finite() && s.abs() < 1e9 => (s * 1e9).round() as i64,
            Some(s) => bail!("--lidar-time-offset must be a number of seconds, got {s}"),
        };
        Ok(kestrel_bags::Options {
            imu_topic: self.imu_topic.clone(),
            scan_topic: self.scan_topic.clone(),
            range_topic: self.range_topic.clone(),
            units: kestrel_bags::Units {
                gyro_rad_s: self.gyro_unit.rad_s().unwrap_or(1.0),
                accel_m_s2: self.accel_unit.m_s2().unwrap_or(1.0),
            },
            gyro_unit_given: self.gyro_unit != GyroUnit::Auto,
            accel_unit_given: self.accel_unit != AccelUnit::Auto,
            lidar_time_offset_ns: offset_ns,
            urdf: self.urdf.clone(),
            imu_frame: self.imu_frame.clone(),
            scan_frame: self.scan_frame.clone(),
        })
    }
}

/// Reads the bag at `path` and says on stderr what looks wrong in it.
pub fn read(path: &Path, args: &BagArgs) -> Result<Bag> {
    let spinner = crate::recording_cli::progress(None, "reading");
    let bag = kestrel_bags::read(path, &args.options()?);
    spinner.finish_and_clear();
    let bag = bag.with_context(|| format!("reading the bag {}", path.display()))?;
    if let Some(first) = &bag.imu_refused.first {
        eprintln!(
            "kestrel: warning: {}: {} IMU messages on {} refused (first: {first})",
            path.display(),
            bag.imu_refused.count,
            bag.imu_topic.name
        );
    }
    if let (Some(first), Some(t)) = (&bag.scan_counts.refused.first, &bag.scan_topic) {
        eprintln!(
            "kestrel: warning: {}: {} scans on {} refused (first: {first})",
            path.display(),
            bag.scan_counts.refused.count,
            t.name
        );
    }
    if let (Some(first), Some(t)) = (&bag.ranges_refused.first, &bag.range_topic) {
        eprintln!(
            "kestrel: warning: {}: {} Range messages on {} refused (first: {first})",
            path.display(),
            bag.ranges_refused.count,
            t.name
        );
    }
    for f in &bag.findings {
        eprintln!("kestrel: warning: {}: {}", path.display(), f.message);
    }
    if bag.imu.is_empty() {
        bail!("{}: no usable IMU message on {}", path.display(), bag.imu_topic.name);
    }
    Ok(bag)
}

/// What was read, for the summary: format, topics, counts.
pub fn describe(bag: &Bag) -> String {
    let scans = match &bag.scan_topic {
        Some(t) => {
            let c = &bag.scan_counts;
            let beams = match c.beams_min_max {
                Some((lo, hi)) if lo == hi => format!("{lo} beams each"),
                Some((lo, hi)) => format!("{lo} to {hi} beams"),
                None => "no beams".to_string(),
            };
            format!(
                "scans {t}: {} read, {beams}, {} beams without a return (not finite, no echo, or outside [range_min, range_max])",
                bag.scans.len(),
                c.no_return
            )
        }
        None => "no scan topic".to_string(),
    };
    let mut out = format!(
        "bag: {} ({}), stamps from header.stamp\nIMU {}: {} read, {} refused\n{scans}",
        bag.path.display(),
        bag.format,
        bag.imu_topic,
        bag.imu.len(),
        bag.imu_refused.count
    );
    if let Some(t) = &bag.range_topic {
        out.push_str(&format!(
            "\nrangefinder {t}: {} read, {} without a valid distance (REP 117's ±inf, NaN, out of range), {} refused",
            bag.ranges.len(),
            bag.ranges_invalid,
            bag.ranges_refused.count
        ));
    }
    out
}

/// Puts the mounting into the estimator's configuration (a configured one stays).
pub fn apply_mounting(mounting: &Mounting, config: &mut EstimatorConfig) {
    if let Some((t, q)) = mounting.as_config() {
        config.projection.lidar_in_body_m = t;
        config.projection.body_from_lidar_wxyz = q;
    }
}

fn floats<const N: usize>(v: &[f64; N]) -> String {
    v.iter().map(|x| format!("{x:?}")).collect::<Vec<_>>().join(",")
}

/// The metadata an imported recording carries: where it came from and the mounting, so
/// that `kestrel process` of it uses the same mounting as of the bag.
pub fn import_metadata(bag: &Bag) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    m.insert("source".to_string(), bag.path.display().to_string());
    m.insert("format".to_string(), bag.format.to_string());
    m.insert("imu_topic".to_string(), bag.imu_topic.name.clone());
    if let Some(t) = &bag.scan_topic {
        m.insert("scan_topic".to_string(), t.name.clone());
    }
    if let Some(t) = &bag.range_topic {
        m.insert("range_topic".to_string(), t.name.clone());
    }
    if let Some(mounting) = &bag.mounting {
        m.insert("mounting".to_string(), mounting.to_string());
        if let Some((t, q)) = mounting.as_config() {
            m.insert("lidar_in_body_m".to_string(), floats(&t));
            m.insert("body_from_lidar_wxyz".to_string(), floats(&q));
        }
    }
    m
}

fn parse<const N: usize>(text: &str) -> Option<[f64; N]> {
    let v: Vec<f64> = text.split(',').map(|x| x.trim().parse().ok()).collect::<Option<_>>()?;
    v.try_into().ok()
}

/// The mounting an imported recording carries, applied to `config`; the line to print.
pub fn apply_imported_mounting(
    metadata: &BTreeMap<String, String>,
    config: &mut EstimatorConfig,
) -> Result<Option<String>> {
    let (Some(t), Some(q)) = (metadata.get("lidar_in_body_m"), metadata.get("body_from_lidar_wxyz")) else {
        return Ok(None);
    };
    let (Some(t), Some(q)) = (parse::<3>(t), parse::<4>(q)) else {
        bail!("the recording's {IMPORT_METADATA} metadata has a mounting that does not parse: {t:?}, {q:?}");
    };
    config.projection.lidar_in_body_m = t;
    config.projection.body_from_lidar_wxyz = q;
    let source = metadata.get("source").map(String::as_str).unwrap_or("?");
    let line = metadata.get("mounting").map(String::as_str).unwrap_or("LiDAR mounting");
    Ok(Some(format!("{line} (imported from {source})")))
}

/// The lines of the estimator's configuration that give a live `kestrel-estimator` the
/// same mounting (for `kestrel replay` of an imported bag).
pub fn config_lines(mounting: &Mounting) -> Option<String> {
    let (t, q) = mounting.as_config()?;
    Some(format!(
        "[estimator.projection]\nlidar_in_body_m = [{}]\nbody_from_lidar_wxyz = [{}]",
        floats(&t).replace(',', ", "),
        floats(&q).replace(',', ", ")
    ))
}
