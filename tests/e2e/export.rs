//! Recordings out: `kestrel export --rosbag2` of an imported ROS 1 bag (even scans, so
//! `LaserScan`) and of a simulated run (the X2's uneven scans, so `PointCloud2`), read back
//! with the Python `rosbags` package, against kestrel's own reading of the recording, and
//! imported again with `kestrel import`.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

use kestrel_recording::{Recording, Sample};
use kestrel_tests::*;
use serde_json::Value;

/// `kestrel export --rosbag2 RECORDING DIR`: its status, stdout and stderr.
pub(crate) fn export(recording: &Path, dir: &Path) -> (bool, String, String) {
    let (status, out, err) = run(Command::new(bin("kestrel")).args(["export", "--rosbag2"]).arg(recording).arg(dir));
    (status.success(), out, err)
}

/// What `rosbags` reads from the bag `dir`.
pub(crate) fn oracle(dir: &Path) -> Value {
    let script = repo_root().join("tests/python/rosbag2_oracle.py");
    let (status, out, err) = run(Command::new(python()).arg(script).arg("read").arg(dir));
    assert!(status.success(), "rosbag2_oracle.py read {}: {err}", dir.display());
    serde_json::from_str(&out).expect("JSON")
}

fn exact(v: &Value) -> f64 {
    v.as_str().and_then(|s| s.parse().ok()).unwrap_or_else(|| panic!("not a float as text: {v}"))
}

/// The lossless samples of a recording, per topic path.
pub(crate) fn samples(recording: &Path) -> BTreeMap<String, Vec<Sample>> {
    let mut by_topic: BTreeMap<String, Vec<Sample>> = BTreeMap::new();
    for m in Recording::open(recording).expect("opens").messages().expect("reads") {
        let m = m.expect("a message");
        by_topic.entry(m.topic.path().to_string()).or_default().push(m.sample);
    }
    by_topic
}

/// The bag is a rosbag2 that `rosbags` opens, with the recording's topics and counts and its
/// first IMU sample exactly.
fn check_bag(bag: &Value, ours: &BTreeMap<String, Vec<Sample>>, scan_type: &str) {
    assert_eq!(bag["profile"], "ros2");
    assert_eq!(bag["version"], 5);
    let topics = bag["topics"].as_object().expect("topics");
    assert_eq!(topics.keys().collect::<Vec<_>>(), ["/imu/raw", "/lidar/scan"], "{bag}");
    for (name, ty) in [("/imu/raw", "sensor_msgs/msg/Imu"), ("/lidar/scan", scan_type)] {
        let t = &topics[name];
        assert_eq!(t["type"], ty, "{name}");
        let n = ours[&name[1..]].len() as u64;
        assert_eq!(t["count"].as_u64(), Some(n), "{name}: metadata.yaml's count");
        assert_eq!(t["read"].as_u64(), Some(n), "{name}: messages read");
    }
    let Sample::ImuRaw(imu) = &ours["imu/raw"][0] else { panic!("not an IMU sample") };
    let first = &topics["/imu/raw"]["first"];
    assert_eq!(first["stamp"].as_u64(), Some(imu.stamp_ns));
    let gyro: Vec<f64> = first["gyro"].as_array().expect("gyro").iter().map(exact).collect();
    assert_eq!(gyro, imu.gyro_rad_s.to_vec());
}

#[test]
fn an_imported_ros1_bag_exports_as_a_rosbag2_with_laser_scans_that_rosbags_reads() {
    let dir = scratch_dir("export_bag");
    let recording = dir.join("backpack.mcap");
    let bag_file = data_dir().join("cartographer_backpack_2d/b0-2014-07-21-12-42-53-tiny.bag");
    let (status, _, err) = run(Command::new(bin("kestrel")).arg("import").arg(&bag_file).arg(&recording));
    assert!(status.success(), "kestrel import: {err}");
    let out_dir = dir.join("backpack_bag");
    let (ok, stdout, stderr) = export(&recording, &out_dir);
    assert!(ok, "kestrel export: {stderr}");
    assert!(stdout.contains("/lidar/scan      sensor_msgs/msg/LaserScan             222"), "{stdout}");
    assert!(out_dir.join("backpack_bag_0.mcap").is_file() && out_dir.join("metadata.yaml").is_file());

    let ours = samples(&recording);
    let bag = oracle(&out_dir);
    check_bag(&bag, &ours, "sensor_msgs/msg/LaserScan");
    let Sample::LidarScan(scan) = &ours["lidar/scan"][100] else { panic!("not a scan") };
    let theirs = &bag["topics"]["/lidar/scan"]["scan"];
    assert_eq!(theirs["stamp"].as_u64(), Some(scan.stamp_ns));
    assert_eq!(theirs["frame_id"], "lidar");
    let ranges: Vec<f64> = theirs["ranges"].as_array().expect("ranges").iter().map(exact).collect();
    let expected: Vec<f64> =
        scan.range_m[..scan.len()].iter().map(|&r| if r > 0.0 { f64::from(r) } else { f64::INFINITY }).collect();
    assert_eq!(ranges.len(), 1_079);
    assert_eq!(ranges, expected, "ranges, no return as +inf");
    let (a0, da) = (exact(&theirs["angle_min"]), exact(&theirs["angle_increment"]));
    assert_eq!(a0, f64::from(scan.angle_rad[0]));
    for i in [0, 539, 1_078] {
        assert!((a0 + i as f64 * da - f64::from(scan.angle_rad[i])).abs() < 1e-5, "beam {i}'s angle");
    }
    let span_s = f64::from(scan.time_offset_ns[scan.len() - 1] - scan.time_offset_ns[0]) * 1e-9;
    assert!((exact(&theirs["time_increment"]) * 1_078.0 - span_s).abs() < 1e-9, "time_increment");
    // The backpack's UTM-30LX turns at 40 Hz but the tiny bag keeps every scan 27.5 ms apart.
    assert!((0.02..0.03).contains(&exact(&theirs["scan_time"])), "scan_time {}", theirs["scan_time"]);

    // A second export into the same directory is refused, and the bag is left as it was.
    let before = std::fs::read(out_dir.join("metadata.yaml")).expect("metadata.yaml");
    let (ok, _, stderr) = export(&recording, &out_dir);
    assert!(!ok && stderr.contains("exists already: refusing to overwrite it"), "{stderr}");
    assert_eq!(std::fs::read(out_dir.join("metadata.yaml")).expect("metadata.yaml"), before);
}

#[test]
fn a_simulated_run_exports_its_uneven_scans_as_point_clouds() {
    let dir = scratch_dir("export_sim");
    let sim = dir.join("sim");
    let (status, _, err) = run(Command::new(bin("kestrel"))
        .args(["sim", "--scenario", "static-poses", "--truth-spacing", "0.2", "--out"])
        .arg(&sim));
    assert!(status.success(), "kestrel sim: {err}");
    let recording = sim.join("recording.mcap");
    let out_dir = dir.join("sim_bag");
    let (ok, stdout, stderr) = export(&recording, &out_dir);
    assert!(ok, "kestrel export: {stderr}");
    assert!(stdout.contains("(not LaserScan: scan seq 0 has angles not evenly spaced"), "{stdout}");
    let ours = samples(&recording);
    let bag = oracle(&out_dir);
    check_bag(&bag, &ours, "sensor_msgs/msg/PointCloud2");
    let Sample::LidarScan(scan) = &ours["lidar/scan"][0] else { panic!("not a scan") };
    assert_eq!(
        bag["topics"]["/lidar/scan"]["first_width"].as_u64(),
        Some(scan.len() as u64),
        "a point per measurement"
    );

    // And back: `kestrel import` of the exported bag gives the recording's scans and IMU
    // samples, every beam's angle, range, intensity and time as recorded.
    let back = dir.join("back.mcap");
    let (status, out, err) = run(Command::new(bin("kestrel")).arg("import").arg(&out_dir).arg(&back));
    assert!(status.success(), "kestrel import of the export: {err}");
    assert!(out.contains("/lidar/scan (sensor_msgs/msg/PointCloud2"), "{out}");
    same_imu_and_scans(&ours, &samples(&back));
}

/// The IMU samples and scans of two recordings are the same, except their `seq`s and flags
/// (an import numbers messages by their index on the topic).
fn same_imu_and_scans(ours: &BTreeMap<String, Vec<Sample>>, back: &BTreeMap<String, Vec<Sample>>) {
    assert_eq!(back["imu/raw"].len(), ours["imu/raw"].len(), "IMU samples");
    for (a, b) in ours["imu/raw"].iter().zip(&back["imu/raw"]) {
        let (Sample::ImuRaw(a), Sample::ImuRaw(b)) = (a, b) else { panic!("not IMU samples") };
        assert_eq!((a.stamp_ns, a.gyro_rad_s, a.accel_m_s2), (b.stamp_ns, b.gyro_rad_s, b.accel_m_s2));
    }
    assert_eq!(back["lidar/scan"].len(), ours["lidar/scan"].len(), "scans");
    for (a, b) in ours["lidar/scan"].iter().zip(&back["lidar/scan"]) {
        let (Sample::LidarScan(a), Sample::LidarScan(b)) = (a, b) else { panic!("not scans") };
        let n = a.len();
        assert_eq!((b.stamp_ns, b.len(), b.duration_ns), (a.stamp_ns, n, a.duration_ns), "scan seq {}", a.seq);
        assert_eq!(&b.angle_rad[..n], &a.angle_rad[..n], "scan seq {}: angles", a.seq);
        assert_eq!(&b.range_m[..n], &a.range_m[..n], "scan seq {}: ranges", a.seq);
        assert_eq!(&b.intensity[..n], &a.intensity[..n], "scan seq {}: intensities", a.seq);
        assert_eq!(&b.time_offset_ns[..n], &a.time_offset_ns[..n], "scan seq {}: beam times", a.seq);
    }
}

/// A recording of the whole live pipeline (the demo's): its poses and points as `rosbags`
/// reads them, one `PoseStamped` per pose (live, and each pose of a corrected chunk) and one
/// `PointCloud2` per point chunk; motion events are left out (no ROS 2 type).
pub(crate) fn check_pipeline_export(recording: &Path, dir: &Path) {
    let (ok, out, err) = export(recording, dir);
    assert!(ok, "{out}{err}");
    assert!(out.contains("left out: motion"), "{out}");
    let ours = samples(recording);
    let bag = oracle(dir);
    assert_eq!(bag["profile"], "ros2");
    let topics = bag["topics"].as_object().expect("topics");
    let poses = |topic: &str| -> u64 {
        ours[topic]
            .iter()
            .map(|s| match s {
                Sample::PoseLive(_) => 1,
                Sample::PoseCorrected(c) => c.elements.len() as u64,
                other => panic!("{topic}: {other:?}"),
            })
            .sum()
    };
    for (name, ty, n) in [
        ("/pose/live", "geometry_msgs/msg/PoseStamped", poses("pose/live")),
        ("/pose/corrected", "geometry_msgs/msg/PoseStamped", poses("pose/corrected")),
        ("/points", "sensor_msgs/msg/PointCloud2", ours["points"].len() as u64),
    ] {
        let t = &topics[name];
        assert_eq!(t["type"], ty, "{name}");
        assert!(n > 0, "{name}: nothing recorded");
        assert_eq!((t["count"].as_u64(), t["read"].as_u64()), (Some(n), Some(n)), "{name}");
    }
    let Sample::Points(first) = &ours["points"][0] else { panic!("not points") };
    assert_eq!(topics["/points"]["first_width"].as_u64(), Some(first.elements.len() as u64));
}
