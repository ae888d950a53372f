//! ROS bags in: the real backpack (cartographer's test data, the paper's setup) as a ROS 1
//! bag, a rosbag2 MCAP with `MultiEchoLaserScan` and one with `LaserScan`, through
//! `kestrel process BAG` and `kestrel import`, checked against the Python `rosbags` reader.

use std::path::{Path, PathBuf};
use std::process::Command;

use kestrel_tests::*;
use serde_json::Value;

use crate::pipeline;

fn backpack(rel: &str) -> PathBuf {
    data_dir().join("cartographer_backpack_2d").join(rel)
}

fn the_three() -> [PathBuf; 3] {
    [backpack("b0-2014-07-21-12-42-53-tiny.bag"), backpack("rosbag2_mcap"), backpack("rosbag2_laserscan/r2scan.mcap")]
}

/// `kestrel process INPUT --out OUT ARGS`: its stdout and stderr, which must succeed.
fn process(input: &Path, out: &Path, args: &[&str]) -> (String, String) {
    let (status, stdout, stderr) =
        run(Command::new(bin("kestrel")).arg("process").arg(input).arg("--out").arg(out).args(args));
    assert!(status.success(), "kestrel process {} {args:?}: {stderr}", input.display());
    (stdout, stderr)
}

/// The summary's first standstill, `(began, ended)` in s after the first IMU sample.
fn first_standstill(summary: &str) -> (f64, f64) {
    let line = summary.lines().find(|l| l.starts_with("standstills:")).expect("a standstills line");
    let first = line.split_once('(').and_then(|(_, r)| r.split([',', ' ']).next()).expect("an interval");
    let (a, b) = first.split_once('–').unwrap_or_else(|| panic!("not an interval: {line}"));
    (a.parse().expect("began"), b.parse().expect("ended"))
}

fn urdf() -> String {
    backpack("backpack_2d.urdf").display().to_string()
}

#[test]
fn the_three_backpack_files_give_the_same_trajectory_with_every_message() {
    let dir = scratch_dir("bags_three");
    let mut trajectories = Vec::new();
    for (i, bag) in the_three().iter().enumerate() {
        let out = dir.join(i.to_string());
        let (stdout, _) = process(bag, &out, &["--urdf", &urdf()]);
        assert!(stdout.contains("input: 1243 IMU samples, 222 scans"), "{}: {stdout}", bag.display());
        assert!(stdout.contains(": 222 read, 1079 beams each"), "{stdout}");
        assert!(stdout.contains("lidar_in_body_m = [0.1007, 0, 0.0558]"), "{stdout}");
        assert!(stdout.contains("standstill: lidar (the default: the input has scans"), "{stdout}");
        let text = std::fs::read_to_string(out.join("trajectory.csv")).expect("trajectory written");
        assert_eq!(text.lines().count(), 1 + 1_243);
        trajectories.push((text, std::fs::read(out.join("cloud.ply")).expect("cloud written")));
    }
    assert!(trajectories[1] == trajectories[0], "the rosbag2 MultiEchoLaserScan file differs from the ROS 1 bag");
    assert!(trajectories[2] == trajectories[0], "the rosbag2 LaserScan file differs from the ROS 1 bag");

    // The rosbag2 MCAP written by rosbags into the sqlite3 storage (.db3, ROS 2 Humble's
    // default), read as its directory and as its .db3 file; and compressed with zstd as
    // `ros2 bag record --compression-mode message` and `file` do.
    let script = repo_root().join("tests/python/bag_oracle.py");
    let mut bags = Vec::new();
    for mode in ["", "message", "file"] {
        let db3 = dir.join(format!("backpack_db3{mode}"));
        let (status, _, err) =
            run(Command::new(python()).arg(&script).arg("db3").arg(&the_three()[1]).arg(&db3).arg(mode));
        assert!(status.success(), "bag_oracle.py db3 {mode}: {err}");
        let file = db3.join(format!("backpack_db3{mode}.db3{}", if mode == "file" { ".zstd" } else { "" }));
        assert!(file.is_file(), "{} not written", file.display());
        bags.extend([db3, file]);
    }
    for (i, bag) in bags.iter().enumerate() {
        let out = dir.join(format!("db3_{i}"));
        let (stdout, _) = process(bag, &out, &["--urdf", &urdf()]);
        assert!(stdout.contains("(rosbag2 sqlite3)"), "{stdout}");
        let text = std::fs::read_to_string(out.join("trajectory.csv")).expect("trajectory written");
        let cloud = std::fs::read(out.join("cloud.ply")).expect("cloud written");
        assert!((text, cloud) == trajectories[0], "the .db3 bag {} differs from the ROS 1 bag", bag.display());
    }
}

#[test]
fn the_backpacks_still_start_is_found_by_the_imu_and_by_the_lidar() {
    // The IMU is still for the first ~2.2 s (|ω| under 0.03 rad/s), then turns (0.12 rad/s
    // at 2.5 s, up to 0.7 rad/s later).
    let dir = scratch_dir("bags_still");
    let bag = &the_three()[0];
    let (lidar, _) = process(bag, &dir.join("lidar"), &["--standstill", "lidar"]);
    let (began, ended) = first_standstill(&lidar);
    // The LiDAR's window of revolutions must fill first.
    assert!(began < 0.75, "lidar: {lidar}");
    assert!((2.1..2.6).contains(&ended), "lidar: {lidar}");
    // The IMU detector's default rate threshold (1 rad/s) is a foot-mounted IMU's: a walker's
    // body turns slower than that, so the threshold for a body-worn IMU is given.
    let (imu, _) = process(bag, &dir.join("imu"), &["--standstill", "imu", "--gyro-rms", "0.1"]);
    let (began, ended) = first_standstill(&imu);
    assert_eq!(began, 0.0, "imu: {imu}");
    assert!((2.1..2.6).contains(&ended), "imu: {imu}");
}

#[test]
fn an_imported_bag_processes_and_replays_as_the_bag_does() {
    let dir = scratch_dir("bags_import");
    let bag = &the_three()[1];
    let recording = dir.join("backpack.mcap");
    let (status, stdout, stderr) =
        run(Command::new(bin("kestrel")).arg("import").arg(bag).arg(&recording).args(["--urdf", &urdf()]));
    assert!(status.success(), "kestrel import: {stderr}");
    assert!(stdout.contains("1243 IMU samples, 222 scans"), "{stdout}");
    assert!(stdout.contains("lidar_in_body_m = [0.1007, 0.0, 0.0558]"), "the lines for a live estimator: {stdout}");
    let (direct, _) = process(bag, &dir.join("direct"), &["--urdf", &urdf()]);
    let (imported, _) = process(&recording, &dir.join("imported"), &[]);
    assert!(imported.contains("(imported from"), "the recording's mounting is used: {imported}");
    for name in ["trajectory.csv", "trajectory_raw.csv", "cloud.ply"] {
        let a = std::fs::read(dir.join("direct").join(name)).expect("written");
        let b = std::fs::read(dir.join("imported").join(name)).expect("written");
        assert!(a == b, "{name} of the imported recording differs from the bag's");
    }
    assert_eq!(first_standstill(&direct), first_standstill(&imported));

    // kestrel replay plays it through the live pipeline (estimator and recorder, with the
    // mounting import printed): a live pose for every IMU sample of the bag.
    let _cores = cores();
    let config = pipeline::pipeline_configs(&dir, &unique_prefix("bags_replay"));
    pipeline::edit_run_file(
        &config,
        &[(
            "daemons = [\"recorder\", \"mapper\", \"estimator\", \"lidar\", \"imu\"]",
            "daemons = [\"recorder\", \"estimator\"]",
        )],
    );
    let lines = stdout.split_once("[estimator.projection]\n").map(|(_, l)| l).expect("the configuration lines");
    let estimator = dir.join("estimator.toml");
    let mut text = std::fs::read_to_string(&estimator).expect("estimator.toml");
    for line in lines.lines() {
        let key = line.split_once(" = ").map(|(k, _)| k).expect("key = value");
        let old =
            text.lines().find(|l| l.starts_with(&format!("{key} = "))).expect("the key is configured").to_string();
        text = text.replace(&old, line);
    }
    std::fs::write(&estimator, text).expect("write estimator.toml");
    let supervisor = pipeline::ready_pipeline(&config);
    let (status, _, err) = run(pipeline::kestrel(&config).arg("replay").arg(&recording).arg("--max"));
    assert!(status.success(), "kestrel replay: {err}");
    std::thread::sleep(std::time::Duration::from_millis(500));
    pipeline::stop_cleanly(supervisor);
    let files = pipeline::recordings(&dir);
    assert_eq!(files.len(), 1, "{files:?}");
    let info = pipeline::info(&files[0]);
    assert_eq!(pipeline::channel(&info, "/kestrel/imu/raw")["messages"].as_u64(), Some(1_243));
    assert_eq!(pipeline::channel(&info, "/kestrel/pose/live")["messages"].as_u64(), Some(1_243));
    assert_eq!(pipeline::channel(&info, "/kestrel/lidar/scan")["messages"].as_u64(), Some(222));
}

/// What `rosbags` reads from `bag`.
fn oracle(bag: &Path) -> Value {
    let script = repo_root().join("tests/python/bag_oracle.py");
    let (status, out, err) = run(Command::new(python()).arg(script).arg("read").arg(bag));
    assert!(status.success(), "bag_oracle.py read {}: {err}", bag.display());
    serde_json::from_str(&out).expect("JSON")
}

/// A float the oracle printed as the text of its exact repr().
fn exact(v: &Value) -> f64 {
    v.as_str().and_then(|s| s.parse().ok()).unwrap_or_else(|| panic!("not a float as text: {v}"))
}

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array().expect("an array").iter().map(exact).collect()
}

#[test]
fn kestrel_reads_the_backpack_bags_as_the_python_rosbags_reader_does() {
    for bag in the_three() {
        let what = bag.display().to_string();
        let ours = kestrel_bags::read(&bag, &kestrel_bags::Options::default()).expect("reads");
        let theirs = oracle(&bag);
        let imu = theirs.as_object().expect("topics").values().find(|t| t.get("first").is_some()).expect("an IMU");
        assert_eq!(imu["count"], 1_243, "{what}");
        for (sample, key) in [(ours.imu.first(), "first"), (ours.imu.last(), "last")] {
            let s = sample.expect("samples");
            assert_eq!(s.stamp_ns, imu[key][0].as_u64().expect("stamp"), "{what} {key}");
            assert_eq!(s.gyro_rad_s.to_vec(), f64s(&imu[key][1]), "{what} {key}");
            assert_eq!(s.accel_m_s2.to_vec(), f64s(&imu[key][2]), "{what} {key}");
        }
        let scans = theirs.as_object().expect("topics").values().find(|t| t.get("scan100").is_some()).expect("scans");
        assert_eq!(scans["count"], 222, "{what}");
        let (s, theirs) = (&ours.scans[100], &scans["scan100"]);
        assert_eq!(s.stamp_ns, theirs["stamp"].as_u64().expect("stamp"), "{what}");
        let ranges = f64s(&theirs["ranges"]);
        assert_eq!(ranges.len(), 1_079);
        assert_eq!(s.len(), ranges.len(), "{what}");
        for (i, r) in ranges.iter().enumerate() {
            assert_eq!(f64::from(s.range_m[i]), *r, "{what}: beam {i}");
        }
        let (a0, da) = (exact(&theirs["angle_min"]), exact(&theirs["angle_increment"]));
        for i in [0, 539, 1_078] {
            assert_eq!(s.angle_rad[i], (a0 + i as f64 * da) as f32, "{what}: beam {i}'s angle");
        }
    }
}

#[test]
fn a_bag_in_deg_s_and_g_with_a_second_clock_and_a_nan_is_told_in_one_line_each_and_the_flags_fix_it() {
    let dir = scratch_dir("bags_skew");
    let skewed = dir.join("skewed.bag");
    let script = repo_root().join("tests/python/bag_oracle.py");
    let (status, _, err) = run(Command::new(python()).arg(script).arg("skew").arg(&the_three()[0]).arg(&skewed));
    assert!(status.success(), "bag_oracle.py skew: {err}");
    let (_, stderr) = process(&skewed, &dir.join("as_is"), &[]);
    let line = |needle: &str| {
        let found: Vec<&str> = stderr.lines().filter(|l| l.contains(needle)).collect();
        assert_eq!(found.len(), 1, "one line with {needle:?} in: {stderr}");
        found[0].to_string()
    };
    assert!(line("--gyro-unit deg-s").contains("implausible for rad/s"));
    assert!(line("--accel-unit g").contains("|a| at rest is 1.000"));
    assert!(line("--lidar-time-offset").contains("0.500 s apart"));
    assert!(line("refused").contains("1 IMU messages on imu refused (first: message 10: angular_velocity.x is NaN"));
    // The flags the lines name fix it: no unit or clock line is left, and the result is the
    // clean bag's but for the refused sample.
    let (fixed, stderr) = process(
        &skewed,
        &dir.join("fixed"),
        &["--gyro-unit", "deg-s", "--accel-unit", "g", "--lidar-time-offset", "0.5"],
    );
    assert!(!stderr.contains("--gyro-unit") && !stderr.contains("--accel-unit"), "{stderr}");
    assert!(!stderr.contains("--lidar-time-offset"), "{stderr}");
    let (clean, _) = process(&the_three()[0], &dir.join("clean"), &[]);
    let (a, b) = (first_standstill(&fixed), first_standstill(&clean));
    assert!((a.0 - b.0).abs() < 0.03 && (a.1 - b.1).abs() < 0.03, "fixed {a:?}, clean {b:?}");
}

#[test]
fn a_bag_with_two_imu_topics_names_them_and_the_flag_to_choose() {
    let dir = scratch_dir("bags_two");
    // A ROS 1 bag with the backpack's IMU twice: written by rosbags' writer.
    let two = dir.join("two.bag");
    let code = format!(
        "from pathlib import Path\nfrom rosbags.rosbag1 import Reader, Writer\nfrom rosbags.typesys import Stores, get_typestore\n\
         ts = get_typestore(Stores.ROS1_NOETIC)\n\
         with Reader(Path({src:?})) as r, Writer(Path({dst:?})) as w:\n\
         \x20   cs = [w.add_connection(t, 'sensor_msgs/msg/Imu', typestore=ts) for t in ('/imu_a', '/imu_b')]\n\
         \x20   for c, t, raw in r.messages():\n\
         \x20       if c.topic == 'imu':\n\
         \x20           for k in cs: w.write(k, t, raw)\n",
        src = the_three()[0].display().to_string(),
        dst = two.display().to_string()
    );
    let (status, _, err) = run(Command::new(python()).arg("-c").arg(code));
    assert!(status.success(), "writing two.bag: {err}");
    let (status, _, stderr) =
        run(Command::new(bin("kestrel")).arg("process").arg(&two).arg("--out").arg(dir.join("out")));
    assert!(!status.success());
    assert!(
        stderr.contains("several IMU topics: /imu_a (sensor_msgs/Imu, 1243 messages), /imu_b")
            && stderr.contains("--imu-topic TOPIC"),
        "{stderr}"
    );
    let (out, _) = process(&two, &dir.join("b"), &["--imu-topic", "/imu_b"]);
    assert!(out.contains("IMU /imu_b (sensor_msgs/Imu, 1243 messages): 1243 read"), "{out}");
    assert!(out.contains("standstill: imu (the default: the input has no scans"), "{out}");
}

#[test]
fn a_drones_rangefinder_in_a_ros2_or_ros1_bag_is_read_as_rosbags_reads_it_and_imports_whole() {
    let dir = scratch_dir("bags_range");
    // The simulated drone with its downward rangefinder, exported as a rosbag2 (Imu, Range;
    // its uneven LD06 scans go out as PointCloud2), and that bag converted to ROS 1 by
    // rosbags: the ROS 1 decoding of every type is checked against the CDR one.
    let sim = dir.join("sim");
    let (status, _, err) = run(Command::new(bin("kestrel"))
        .args(["sim", "--scenario", "drone", "--lidar", "ld06"])
        .args(["--seed", "5", "--out"])
        .arg(&sim));
    assert!(status.success(), "kestrel sim: {err}");
    let ros2 = dir.join("ros2");
    let (status, _, err) =
        run(Command::new(bin("kestrel")).args(["export", "--rosbag2"]).arg(sim.join("recording.mcap")).arg(&ros2));
    assert!(status.success(), "kestrel export: {err}");
    let ros1 = dir.join("drone.bag");
    let script = repo_root().join("tests/python/bag_oracle.py");
    let (status, _, err) = run(Command::new(python()).arg(script).arg("ros1").arg(&ros2).arg(&ros1));
    assert!(status.success(), "bag_oracle.py ros1: {err}");

    let mut trajectories = Vec::new();
    for bag in [&ros2, &ros1] {
        let what = bag.display().to_string();
        let ours = kestrel_bags::read(bag, &kestrel_bags::Options::default()).expect("reads");
        let theirs = oracle(bag);
        let range = theirs.as_object().expect("topics").values().find(|t| t.get("first_range").is_some());
        let range = range.unwrap_or_else(|| panic!("{what}: rosbags sees no Range topic"));
        assert_eq!(ours.range_topic.as_ref().map(|t| t.name.as_str()), Some("/range/down"), "{what}");
        assert_eq!(ours.ranges.len() as u64, range["count"].as_u64().expect("count"), "{what}");
        assert!(ours.ranges.len() > 6_000, "{what}: 100 Hz for a minute");
        // The export writes every sample without a valid distance as ±inf (REP 117).
        assert_eq!(ours.ranges_invalid, range["not_finite"].as_u64().expect("not finite"), "{what}");
        assert!(ours.ranges_invalid > 0, "{what}: the landed drone's sensor is below its minimum");
        for (s, key) in [(ours.ranges.first(), "first_range"), (ours.ranges.last(), "last_range")] {
            let (s, r) = (s.expect("samples"), &range[key]);
            assert_eq!(s.stamp_ns, r[0].as_u64().expect("stamp"), "{what} {key}");
            let value = |i: usize| exact(&r[i]) as f32;
            if s.is_valid() {
                assert_eq!(s.distance_m, value(1), "{what} {key}");
            }
            assert_eq!(
                (s.min_range_m, s.max_range_m, s.field_of_view_rad),
                (value(2), value(3), value(4)),
                "{what} {key}"
            );
        }
        let out = dir.join(format!("process_{}", bag.file_name().expect("a name").to_string_lossy()));
        let (summary, _) = process(bag, &out, &["--correction", "scan-matching"]);
        assert!(summary.contains("rangefinder /range/down (sensor_msgs"), "{summary}");
        assert!(summary.contains("scans /lidar/scan (sensor_msgs/") && summary.contains("673 read"), "{summary}");
        let fused = summary
            .split_once("rangefinder heights fused ")
            .and_then(|(_, r)| r.split(',').next())
            .and_then(|n| n.parse::<u64>().ok())
            .unwrap_or_else(|| panic!("no fused heights in: {summary}"));
        assert!(fused > 0, "{summary}");
        trajectories.push(std::fs::read(out.join("trajectory.csv")).expect("written"));
    }
    assert!(trajectories[0] == trajectories[1], "the ROS 1 bag gives another trajectory than the rosbag2");

    // Imported, the recording carries them on range/down and processes as the bag does.
    let recording = dir.join("drone.mcap");
    let (status, stdout, stderr) = run(Command::new(bin("kestrel")).arg("import").arg(&ros1).arg(&recording));
    assert!(status.success(), "kestrel import: {stderr}");
    let count = kestrel_bags::read(&ros1, &kestrel_bags::Options::default()).expect("reads").ranges.len();
    assert!(stdout.contains(&format!("{count} rangefinder samples")), "{stdout}");
    let info = pipeline::info(&recording);
    assert_eq!(pipeline::channel(&info, "/kestrel/range/down")["messages"].as_u64(), Some(count as u64));
    let out = dir.join("process_imported");
    process(&recording, &out, &["--correction", "scan-matching"]);
    assert!(std::fs::read(out.join("trajectory.csv")).expect("written") == trajectories[1], "imported ≠ bag");
}
