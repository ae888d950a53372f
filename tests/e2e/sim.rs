//! Ground truth: `kestrel sim` writes a recording that the independent Python MCAP
//! reader opens, with truth files that match it; runs are reproducible; `kestrel eval`
//! reproduces the reference figures on real 3D scans and measures known errors.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use kestrel_tests::*;
use serde_json::Value;

use crate::recording::python_json_lines;

fn kestrel() -> Command {
    Command::new(bin("kestrel"))
}

/// Runs `kestrel sim` and returns its stdout.
fn sim(scenario: &str, out: &Path, extra: &[&str]) -> String {
    let (status, stdout, stderr) = run(kestrel().args(["sim", "--scenario", scenario, "--out"]).arg(out).args(extra));
    assert!(status.success(), "kestrel sim {scenario} failed: {stderr}");
    stdout
}

/// The number after `label` in `text` (e.g. "17078 IMU samples").
fn count_before(text: &str, label: &str) -> u64 {
    let at = text.find(label).unwrap_or_else(|| panic!("`{label}` not in {text}"));
    text[..at]
        .split_whitespace()
        .last()
        .and_then(|n| n.trim_start_matches('(').parse().ok())
        .unwrap_or_else(|| panic!("no count before `{label}` in {text}"))
}

fn eval_json(out: &Path) -> Value {
    let text = std::fs::read_to_string(out.join("eval.json")).expect("eval.json");
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("eval.json is not JSON: {e}: {text}"))
}

fn number(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("`{key}` missing in {v}"))
}

fn is_png(path: &Path) -> bool {
    std::fs::read(path).is_ok_and(|b| b.len() > 1000 && b.starts_with(b"\x89PNG\r\n\x1a\n"))
}

/// `t_s` and position columns of a trajectory CSV with a header.
fn read_csv(path: &Path) -> Vec<[f64; 8]> {
    let text = std::fs::read_to_string(path).expect("trajectory");
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("t_s,x,y,z,qw,qx,qy,qz"));
    lines
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|f| f.parse().expect("number")).collect();
            v.try_into().expect("8 columns")
        })
        .collect()
}

fn write_csv(path: &Path, rows: &[[f64; 8]]) {
    let mut text = String::from("t_s,x,y,z,qw,qx,qy,qz\n");
    for r in rows {
        text.push_str(&r.map(|x| x.to_string()).join(","));
        text.push('\n');
    }
    std::fs::write(path, text).expect("write trajectory");
}

#[test]
fn sim_corridor_recording_opens_in_python_and_matches_its_truth_files() {
    let dir = scratch_dir("sim_corridor");
    let out = sim("corridor", &dir, &["--truth-spacing", "0.05"]);
    let imu = count_before(&out, "IMU samples");
    let scans = count_before(&out, "scans");
    let truth_points = count_before(&out, "points\n");
    // About 68 s at 250 Hz and 6 revolutions per second.
    assert!((15_000..20_000).contains(&imu) && (350..450).contains(&scans), "{out}");

    // The independent reader: every channel complete, lossless and ROS 2 alike, no seq gap.
    let script = repo_root().join("tests/python/check_recording.py");
    let (status, stdout, stderr) =
        run(Command::new(python()).arg(&script).arg("stream").arg(dir.join("recording.mcap")));
    assert!(status.success(), "{stderr}");
    let v: Value = serde_json::from_str(stdout.trim()).expect("JSON");
    assert_eq!(v["ended"], "complete");
    for (channel, n) in
        [("/kestrel/imu/raw", imu), ("/imu/raw", imu), ("/kestrel/lidar/scan", scans), ("/lidar/scan", scans)]
    {
        assert_eq!(v["counts"][channel].as_u64(), Some(n), "{channel}: {}", v["counts"]);
    }
    let seqs: Vec<u64> = v["seqs"]["imu/raw"].as_array().expect("seqs").iter().filter_map(Value::as_u64).collect();
    assert!(seqs.iter().enumerate().all(|(i, &s)| s == i as u64), "IMU seqs count up from 0 without gaps");

    // ROS 2 IMU messages decode to a device at rest: |a| near g (through its own errors).
    let imu_msgs: Vec<Value> = python_json_lines(&["decode", "--max-per-topic", "50"], &dir.join("recording.mcap"))
        .into_iter()
        .filter_map(|m| m.get("msg").filter(|msg| msg.get("accel").is_some()).cloned())
        .collect();
    assert!(!imu_msgs.is_empty());
    for m in &imu_msgs {
        let a: Vec<f64> = m["accel"].as_array().expect("accel").iter().filter_map(Value::as_f64).collect();
        let norm = a.iter().map(|x| x * x).sum::<f64>().sqrt();
        assert!((norm - 9.81).abs() < 0.5, "{m}");
    }

    // The true trajectory has a pose per IMU sample on the recording's clock, starts at the
    // origin, and ends after the 90° turn.
    let truth = read_csv(&dir.join("truth_trajectory.csv"));
    assert_eq!(truth.len() as u64, imu);
    let first_stamp_s = imu_msgs[0]["stamp_ns"].as_f64().expect("stamp") * 1e-9;
    assert!((truth[0][0] - first_stamp_s).abs() < 1e-9, "{} vs {first_stamp_s}", truth[0][0]);
    assert!(truth[0][1..4].iter().all(|x| x.abs() < 1e-12));
    let end = truth[truth.len() - 1];
    assert!((end[1] - 25.0).abs() < 1e-6 && (end[2] - 19.0).abs() < 1e-6, "{end:?}");

    // The truth cloud is a binary PLY with the points it says; the calibration is the TOML
    // of `kestrel calibrate`.
    let ply = std::fs::read(dir.join("truth_cloud.ply")).expect("ply");
    let header = String::from_utf8_lossy(&ply[..300.min(ply.len())]).to_string();
    assert!(
        header.contains("format binary_little_endian 1.0")
            && header.contains(&format!("element vertex {truth_points}\n")),
        "{header}"
    );
    let toml = std::fs::read_to_string(dir.join("truth_calibration.toml")).expect("toml");
    for key in ["[accel]", "[gyro]", "misalignment = [", "scale = [", "bias = ["] {
        assert!(toml.contains(key), "{toml}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sim_is_reproducible_and_does_not_overwrite_by_accident() {
    let (a, b) = (scratch_dir("sim_repro_a"), scratch_dir("sim_repro_b"));
    sim("static-poses", &a, &["--seed", "5", "--truth-spacing", "0.1"]);
    sim("static-poses", &b, &["--seed", "5", "--truth-spacing", "0.1"]);
    for f in ["truth_trajectory.csv", "truth_cloud.ply", "truth_calibration.toml"] {
        assert!(std::fs::read(a.join(f)).expect("a") == std::fs::read(b.join(f)).expect("b"), "{f} differs");
    }
    let size = |d: &Path| std::fs::metadata(d.join("recording.mcap")).map(|m| m.len()).unwrap_or(0);
    assert_eq!(size(&a), size(&b));
    // Another device: another calibration; the same dir again: refused without --force.
    let (status, _, stderr) =
        run(kestrel().args(["sim", "--scenario", "static-poses", "--device", "2", "--out"]).arg(&a));
    assert!(!status.success() && stderr.contains("--force"), "{stderr}");
    sim("static-poses", &a, &["--device", "2", "--force", "--truth-spacing", "0.1"]);
    assert!(
        std::fs::read(a.join("truth_calibration.toml")).expect("a")
            != std::fs::read(b.join("truth_calibration.toml")).expect("b")
    );
    let (status, _, stderr) = run(kestrel().args(["sim", "--scenario", "hallway", "--out"]).arg(&b));
    assert!(!status.success() && stderr.contains("unknown scenario"), "{stderr}");
    let _ = (std::fs::remove_dir_all(&a), std::fs::remove_dir_all(&b));
}

#[test]
fn sim_takes_its_models_from_the_config_file() {
    let dir = scratch_dir("sim_config");
    let default = sim("corridor", &dir.join("default"), &["--truth-spacing", "0.2"]);
    let config = dir.join("kestrel.toml");
    std::fs::write(
        &config,
        "[bus]\nprefix = \"unused\"\n[sim.imu]\nrate_hz = 500.0\n[sim.lidar]\nrotation_hz = 10.0\n",
    )
    .expect("config");
    let (status, faster, stderr) = run(kestrel()
        .arg("--config")
        .arg(&config)
        .args(["sim", "--scenario", "corridor", "--truth-spacing", "0.2", "--out"])
        .arg(dir.join("faster")));
    assert!(status.success(), "{stderr}");
    // The same walk: twice the IMU samples, 10/6 the revolutions.
    let ratio = |label: &str| count_before(&faster, label) as f64 / count_before(&default, label) as f64;
    assert!((ratio("IMU samples") - 2.0).abs() < 0.01, "{faster}");
    assert!((ratio("scans") - 10.0 / 6.0).abs() < 0.02, "{faster}");
    std::fs::write(&config, "[sim.lidar]\nrotaton_hz = 10.0\n").expect("config");
    let (status, _, stderr) = run(kestrel()
        .arg("--config")
        .arg(&config)
        .args(["sim", "--scenario", "corridor", "--out"])
        .arg(dir.join("typo")));
    assert!(!status.success() && stderr.contains("rotaton_hz") && stderr.contains("kestrel.toml"), "{stderr}");
    std::fs::write(&config, "[sim.imu.accel]\nnoise = [-1.0, 0.0, 0.0]\n").expect("config");
    let (status, _, stderr) = run(kestrel()
        .arg("--config")
        .arg(&config)
        .args(["sim", "--scenario", "corridor", "--out"])
        .arg(dir.join("bad")));
    assert!(!status.success() && stderr.contains("sim.imu.accel.noise"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sim_flies_the_drone_scenario_with_either_lidar_model() {
    let dir = scratch_dir("sim_drone");
    let x2 = sim("drone", &dir.join("x2"), &["--truth-spacing", "0.2"]);
    let ld06 = sim("drone", &dir.join("ld06"), &["--truth-spacing", "0.2", "--lidar", "ld06"]);
    assert!(x2.contains("LiDAR x2") && ld06.contains("LiDAR ld06"), "{x2}{ld06}");
    // The same flight: the same IMU samples; 10 revolutions a second of 450 samples (4 500 per
    // second) against the X2's ~6 of 500.
    assert_eq!(count_before(&x2, "IMU samples"), count_before(&ld06, "IMU samples"));
    let duration_s = count_before(&ld06, "IMU samples") as f64 / 250.0;
    let scans = count_before(&ld06, "scans") as f64;
    assert!((scans / duration_s - 10.0).abs() < 0.3, "{ld06}");
    let per_scan = count_before(&ld06, "points)") as f64 / scans;
    assert!((per_scan - 450.0).abs() < 10.0, "{ld06}");
    assert!((count_before(&x2, "scans") as f64 / duration_s - 6.0).abs() < 0.3, "{x2}");

    // Stands on the floor, climbs to 1.2 m, tilts into its accelerations, lands at the end of
    // the corridor.
    let truth = read_csv(&dir.join("ld06/truth_trajectory.csv"));
    let top = truth.iter().map(|r| r[3]).fold(f64::MIN, f64::max);
    assert!((top - 1.2).abs() < 0.05, "{top}");
    let (first, last) = (truth[0], truth[truth.len() - 1]);
    assert!(first[1..4].iter().all(|x| x.abs() < 1e-9), "{first:?}");
    assert!((last[1] - 25.0).abs() < 1e-6 && (last[2] - 19.0).abs() < 1e-6 && last[3].abs() < 1e-9, "{last:?}");
    // Tilt of body z from world z: 1 − 2 (qx² + qy²) is its cosine.
    let tilt_deg = truth
        .iter()
        .map(|r| (1.0 - 2.0 * (r[5] * r[5] + r[6] * r[6])).clamp(-1.0, 1.0).acos().to_degrees())
        .fold(0.0, f64::max);
    assert!((8.0..16.0).contains(&tilt_deg), "{tilt_deg}°");

    // --lidar is `[sim.lidar] model`: its figures changed by the other keys, a conflict refused.
    let config = dir.join("kestrel.toml");
    std::fs::write(&config, "[sim.lidar]\nrotation_hz = 5.0\n").expect("config");
    let (status, slow, stderr) = run(kestrel()
        .arg("--config")
        .arg(&config)
        .args(["sim", "--scenario", "drone", "--lidar", "ld06", "--truth-spacing", "0.2", "--out"])
        .arg(dir.join("slow")));
    assert!(status.success(), "{stderr}");
    assert!(
        (count_before(&slow, "points)") as f64 / count_before(&slow, "scans") as f64 - 900.0).abs() < 20.0,
        "{slow}"
    );
    std::fs::write(&config, "[sim.lidar]\nmodel = \"x2\"\n").expect("config");
    let (status, _, stderr) = run(kestrel()
        .arg("--config")
        .arg(&config)
        .args(["sim", "--scenario", "drone", "--lidar", "ld06", "--out"])
        .arg(dir.join("conflict")));
    assert!(!status.success() && stderr.contains("ld06") && stderr.contains("x2"), "{stderr}");
    let (status, _, stderr) = run(kestrel().args(["sim", "--scenario", "drone", "--lidar", "x4", "--out"]).arg(&dir));
    assert!(!status.success() && stderr.contains("unknown LiDAR model"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The first standstill interval of a `kestrel process` summary, s after the first sample.
fn first_standstill(summary: &str) -> (f64, f64) {
    let line = summary.lines().find(|l| l.starts_with("standstills:")).expect("standstills line");
    let interval = line.split('(').nth(1).and_then(|r| r.split([',', ' ']).next()).expect("an interval");
    let (a, b) = interval.split_once('–').unwrap_or_else(|| panic!("{line}"));
    (a.parse().expect("start"), b.parse().expect("end"))
}

/// `kestrel GLOBAL process DIR/sim/recording.mcap --standstill lidar --correction
/// scan-matching` with the simulation's truth calibration, into `DIR/name`: its summary.
fn process_scan_matching(dir: &Path, name: &str, global: &[&str]) -> String {
    let (status, stdout, stderr) = run(kestrel()
        .args(global)
        .arg("process")
        .arg(dir.join("sim/recording.mcap"))
        .args(["--standstill", "lidar", "--correction", "scan-matching", "--calibration"])
        .arg(dir.join("sim/truth_calibration.toml"))
        .arg("--out")
        .arg(dir.join(name)));
    assert!(status.success(), "{stderr}");
    stdout
}

#[test]
fn the_drones_take_off_is_no_standstill_and_scan_matching_tracks_its_flight() {
    let dir = scratch_dir("sim_drone_process");
    sim("drone", &dir.join("sim"), &["--truth-spacing", "0.2", "--lidar", "ld06", "--seed", "4"]);
    let process = |name: &str, global: &[&str]| process_scan_matching(&dir, name, global);
    // The take-off starts 5 s in: the scans see no change while the drone climbs, the IMU
    // does, and the standstill ends with the climb's first 0.3 s.
    let summary = process("veto", &[]);
    let (start, end) = first_standstill(&summary);
    assert!(start < 1.0 && end > 4.9 && end < 5.5, "{summary}");
    // Horizontally the scans hold the flight (measured: < 0.3 m from the truth at every
    // second).
    let truth = read_csv(&dir.join("sim/truth_trajectory.csv"));
    let estimate = read_csv(&dir.join("veto/trajectory.csv"));
    assert_eq!(truth.len(), estimate.len());
    let worst =
        truth.iter().zip(&estimate).step_by(250).map(|(t, e)| (t[1] - e[1]).hypot(t[2] - e[2])).fold(0.0, f64::max);
    assert!(worst < 0.5, "{worst} m");
    // Without the veto the scans take the climb for rest.
    let config = dir.join("noveto.toml");
    std::fs::write(&config, "[estimator.standstill.lidar]\nimu_veto_m_s2 = 0.0\n").expect("config");
    let summary = process("noveto", &["--config", config.to_str().expect("utf-8")]);
    let (_, end) = first_standstill(&summary);
    assert!(end > 7.0, "{summary}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_drones_rangefinder_holds_its_height_and_its_cloud_meets_the_goal() {
    // The drone carries a downward rangefinder (a TFmini Plus model) by default; seed 5 was
    // not looked at while its settings were chosen (they come from the sensor's data sheet;
    // seeds 1–2 measured: worst |z| 2.4–4.5 cm, 2.0 m without).
    let dir = scratch_dir("sim_rangefinder");
    let summary = sim("drone", &dir.join("sim"), &["--truth-spacing", "0.05", "--lidar", "ld06", "--seed", "5"]);
    let samples = count_before(&summary, "rangefinder samples");
    assert!((samples as f64 / 67.3 - 100.0).abs() < 1.0, "{summary}");
    // An independent reader (mcap-ros2-support) decodes the ROS 2 mirror, sensor_msgs/Range:
    // on the floor the sensor is at its 0.1 m minimum (below it: −inf, REP 117), at 15 s the
    // drone is in level flight at 1.2 m, 1.3 m above the floor.
    let ranges: Vec<Value> = python_json_lines(&["decode", "--max-per-topic", "1500"], &dir.join("sim/recording.mcap"))
        .into_iter()
        .filter(|v| v["channel"] == "/range/down")
        .map(|v| v["msg"].clone())
        .collect();
    assert_eq!(ranges.len(), 1500);
    assert!(ranges.iter().all(|m| m["frame_id"] == "range" && m["radiation_type"] == 1 && m["max_range"] == 12.0));
    assert!(ranges[..400].iter().any(|m| m["range"] == "-inf"), "{:?}", &ranges[..10]);
    let level = ranges[1499]["range"].as_f64().expect("a distance");
    assert!((1.25..1.4).contains(&level), "{level}");
    let truth = read_csv(&dir.join("sim/truth_trajectory.csv"));
    let worst_z = |name: &str| {
        let estimate = read_csv(&dir.join(format!("{name}/trajectory.csv")));
        assert_eq!(truth.len(), estimate.len());
        truth.iter().zip(&estimate).map(|(t, e)| (t[3] - e[3]).abs()).fold(0.0, f64::max)
    };
    let stdout = process_scan_matching(&dir, "range", &[]);
    let fused: u64 = stdout
        .split("rangefinder heights fused ")
        .nth(1)
        .and_then(|rest| rest.split(',').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{stdout}"));
    // Invalid on the floor (the sensor 0.1 m above it, at its minimum range) and the floor's
    // first ten; the rest of the flight fused.
    assert!(fused as f64 > 0.8 * samples as f64, "{stdout}");
    let with = worst_z("range");
    assert!(with < 0.1, "{with} m\n{stdout}");
    // The goal for the drone: 90 % of the cloud within 10 cm of the truth.
    let (status, _, stderr) = run(kestrel()
        .arg("eval")
        .arg("--cloud")
        .arg(dir.join("range/cloud.ply"))
        .arg("--truth")
        .arg(dir.join("sim/truth_cloud.ply"))
        .arg("--out")
        .arg(dir.join("eval")));
    assert!(status.success(), "{stderr}");
    let p90 = number(&eval_json(&dir.join("eval")), "p90");
    assert!(p90 < 0.1, "{p90} m");
    // Without it the height is the IMU's and the floor's (the drone tilts far enough to see
    // the floor in a few scans only).
    let off = ["--truth-spacing", "0.05", "--lidar", "ld06", "--seed", "5", "--rangefinder", "off", "--force"];
    let summary = sim("drone", &dir.join("sim"), &off);
    assert!(!summary.contains("rangefinder samples"), "{summary}");
    let stdout = process_scan_matching(&dir, "norange", &[]);
    assert!(!stdout.contains("rangefinder heights"), "{stdout}");
    let without = worst_z("norange");
    assert!(without > 0.5, "{without} m: the IMU's height alone drifts");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_drones_rangefinder_through_the_live_pipeline_gives_kestrel_process_s_trajectory() {
    // The drone's recording replayed through shared memory (imu/raw, lidar/scan and
    // range/down, as fast as it goes, blocking delivery) into a live kestrel-estimator with
    // scan matching: its pose/corrected is the trajectory `kestrel process` computes offline,
    // sample for sample, and it holds the height.
    use crate::pipeline::{edit_run_file, pipeline_configs, ready_pipeline, recordings, stop_cleanly};
    let dir = scratch_dir("rangefinder_live");
    sim("drone", &dir.join("sim"), &["--truth-spacing", "0.2", "--lidar", "ld06", "--seed", "6"]);
    let config = pipeline_configs(&dir, &unique_prefix("rangefinder_live"));
    edit_run_file(
        &config,
        &[(
            "daemons = [\"recorder\", \"mapper\", \"estimator\", \"lidar\", \"imu\"]",
            "daemons = [\"recorder\", \"estimator\"]",
        )],
    );
    let calibration = dir.join("sim/truth_calibration.toml");
    let estimator = dir.join("estimator.toml");
    let mut text = std::fs::read_to_string(&estimator).expect("estimator.toml");
    for (from, to) in [
        ("file = \"\"".to_string(), format!("file = \"{}\"", calibration.display())),
        ("delivery = \"lossy\"".to_string(), "delivery = \"blocking\"".to_string()),
        ("correction = \"standstill\"".to_string(), "correction = \"scan-matching\"".to_string()),
        ("interval_ms = 20".to_string(), "interval_ms = 0".to_string()),
    ] {
        assert!(text.contains(&from), "{from}");
        text = text.replacen(&from, &to, 1);
    }
    std::fs::write(&estimator, text).expect("estimator.toml");
    let recorder = dir.join("recorder.toml");
    let text: Vec<String> = std::fs::read_to_string(&recorder)
        .expect("recorder.toml")
        .lines()
        .map(|l| match l {
            l if l.starts_with("topics = ") => "topics = [\"pose/corrected\"]".to_string(),
            l if l.starts_with("ros2 = ") => "ros2 = [\"pose/corrected\"]".to_string(),
            l => l.to_string(),
        })
        .collect();
    std::fs::write(&recorder, text.join("\n")).expect("recorder.toml");

    let supervisor = ready_pipeline(&config);
    let (status, _, err) = run(Command::new(bin("kestrel"))
        .arg("--config")
        .arg(&config)
        .arg("replay")
        .arg(dir.join("sim/recording.mcap"))
        .args(["--max", "--topics", "imu/raw,lidar/scan,range/down"]));
    assert!(status.success(), "{err}");
    std::thread::sleep(Duration::from_millis(500));
    stop_cleanly(supervisor);
    let files = recordings(&dir);
    assert_eq!(files.len(), 1, "{files:?}");
    let live: Vec<(u64, [f64; 3])> = python_json_lines(&["decode"], &files[0])
        .into_iter()
        .filter(|v| v["channel"] == "/pose/corrected")
        .map(|v| {
            let m = &v["msg"];
            let p = |i: usize| m["position"][i].as_f64().expect("position");
            (m["stamp_ns"].as_u64().expect("stamp"), [p(0), p(1), p(2)])
        })
        .collect();

    let (status, _, stderr) = run(Command::new(bin("kestrel"))
        .arg("--config")
        .arg(&estimator)
        .arg("process")
        .arg(dir.join("sim/recording.mcap"))
        .args(["--standstill", "lidar", "--calibration"])
        .arg(&calibration)
        .arg("--out")
        .arg(dir.join("offline")));
    assert!(status.success(), "{stderr}");
    let offline = read_csv(&dir.join("offline/trajectory.csv"));
    assert_eq!(live.len(), offline.len());
    for ((stamp, p), o) in live.iter().zip(&offline) {
        assert!((*stamp as f64 * 1e-9 - o[0]).abs() < 1e-8, "{stamp} {o:?}");
        assert!((0..3).all(|i| (p[i] - o[i + 1]).abs() < 2e-6), "{stamp}: live {p:?}, offline {o:?}");
    }
    let truth = read_csv(&dir.join("sim/truth_trajectory.csv"));
    let worst = truth.iter().zip(&live).map(|(t, (_, p))| (t[3] - p[2]).abs()).fold(0.0, f64::max);
    assert!(worst < 0.1, "{worst} m");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_floor_under_the_pitched_scan_holds_the_height_of_a_walk_without_stops() {
    // The paper's corridor walked without stopping: its backpack's 15° pitch cuts the floor
    // ~5.6 m ahead. Seed 3 was not used to choose the floor's settings (seeds 0–4 were all
    // looked at; measured: worst |z| 0.10 m with the floor, 1.26 m without).
    let dir = scratch_dir("sim_floor");
    sim("corridor", &dir.join("sim"), &["--stops", "0", "--seed", "3", "--device", "1", "--truth-spacing", "0.2"]);
    let worst_z = |name: &str, config: &str| {
        let file = dir.join(format!("{name}.toml"));
        std::fs::write(&file, config).expect("config");
        let stdout = process_scan_matching(&dir, name, &["--config", file.to_str().expect("utf-8")]);
        let truth = read_csv(&dir.join("sim/truth_trajectory.csv"));
        let estimate = read_csv(&dir.join(format!("{name}/trajectory.csv")));
        assert_eq!(truth.len(), estimate.len());
        let worst = truth.iter().zip(&estimate).map(|(t, e)| (t[3] - e[3]).abs()).fold(0.0, f64::max);
        let (t, e) = (truth.last().expect("poses"), estimate.last().expect("poses"));
        let end = (t[1] - e[1]).hypot(t[2] - e[2]);
        (worst, end, stdout)
    };
    let (with, end, summary) = worst_z("floor", "");
    assert!(with < 0.15, "{with} m\n{summary}");
    // With the floor's height known, the walls cut low far ahead are matched too (down to
    // 0.15 m above the floor): issue 15's < 1 % of the 44.4 m walk (0.25 m measured; 0.32 m
    // before the matcher checked its pairs' lines, 0.87 m when points more than 1 m below the
    // LiDAR were left out whatever the floor).
    assert!(end < 0.444, "end {end} m off\n{summary}");
    let fused: u64 = summary
        .split("floor height fused from ")
        .nth(1)
        .and_then(|rest| rest.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{summary}"));
    assert!(fused > 100, "{summary}");
    // The tops of the corridor's cabinet, shelf and bin that the pitched plane cuts.
    let left_out = count_before(&summary, "points of horizontal surfaces left out");
    assert!(left_out > 100, "{summary}");
    let (without, _, _) = worst_z("nofloor", "[estimator.floor]\nenabled = false\n");
    assert!(without > 0.5, "{without} m: the IMU's height alone drifts");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn eval_brings_the_libpointmatcher_scans_to_the_reference_figures() {
    let data = data_dir().join("libpointmatcher_icp");
    let out = scratch_dir("eval_lpm");
    let (status, stdout, stderr) = run(kestrel()
        .arg("eval")
        .arg("--cloud")
        .arg(data.join("cloud.00001.vtk"))
        .arg("--truth")
        .arg(data.join("cloud.00000.vtk"))
        .arg("--out")
        .arg(&out));
    assert!(status.success(), "{stderr}");
    assert!(stdout.contains("| 70 % below |"), "{stdout}");
    let v = eval_json(&out);
    // The data's reference transform gives 70 % ≈ 0.155 m, 90 % ≈ 0.470 m.
    assert!((number(&v, "p70") / 0.155 - 1.0).abs() < 0.1, "{v}");
    assert!((number(&v, "p90") / 0.470 - 1.0).abs() < 0.1, "{v}");
    assert_eq!(v["points"].as_u64(), Some(25_193));
    assert!(v.get("ate_rmse").is_none() && v.get("end_drift").is_none(), "no trajectory keys without trajectories");
    assert!(is_png(&out.join("deviation_histogram.png")));
    assert!(std::fs::read_to_string(out.join("eval.md")).expect("md").contains("| 90 % below |"));
    let ply = std::fs::read(out.join("cloud_deviation.ply")).expect("ply");
    let header = String::from_utf8_lossy(&ply[..400]).to_string();
    assert!(header.contains("property uchar red") && header.contains("property float deviation"), "{header}");
}

#[test]
fn eval_measures_a_known_drift_and_a_sparser_copy_of_the_truth() {
    let dir = scratch_dir("eval_known");
    sim("loop", &dir.join("dense"), &["--truth-spacing", "0.03"]);
    sim("loop", &dir.join("sparse"), &["--truth-spacing", "0.15"]);
    // An "estimate": the truth in another frame (rotated 30° about z and shifted, as an
    // estimator starting at its own origin would be), drifting linearly to 0.5 m along its
    // x by the end; and a "raw" one drifting to 5 m.
    let truth = read_csv(&dir.join("dense/truth_trajectory.csv"));
    let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
    let drifted = |total: f64| -> Vec<[f64; 8]> {
        let n = truth.len() as f64;
        truth
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let x = r[1] + total * i as f64 / (n - 1.0);
                // q_est = Rz(30°) ⊗ q_truth for the orientation; positions rotated and shifted.
                let (hw, hz) = (15f64.to_radians().cos(), 15f64.to_radians().sin());
                let q = [hw * r[4] - hz * r[7], hw * r[5] - hz * r[6], hw * r[6] + hz * r[5], hw * r[7] + hz * r[4]];
                [r[0], c * x - s * r[2] + 3.0, s * x + c * r[2] - 1.0, r[3] + 0.2, q[0], q[1], q[2], q[3]]
            })
            .collect()
    };
    write_csv(&dir.join("estimate.csv"), &drifted(0.5));
    write_csv(&dir.join("raw.csv"), &drifted(5.0));
    let out = dir.join("eval");
    let (status, stdout, stderr) = run(kestrel()
        .arg("eval")
        .arg("--cloud")
        .arg(dir.join("sparse/truth_cloud.ply"))
        .arg("--truth")
        .arg(dir.join("dense/truth_cloud.ply"))
        .arg("--trajectory")
        .arg(dir.join("estimate.csv"))
        .arg("--truth-trajectory")
        .arg(dir.join("dense/truth_trajectory.csv"))
        .arg("--trajectory-raw")
        .arg(dir.join("raw.csv"))
        .arg("--out")
        .arg(&out));
    assert!(status.success(), "{stderr}");
    assert!(stdout.contains("without drift removal"), "{stdout}");
    let v = eval_json(&out);
    // Surface samples 15 cm apart against samples 3 cm apart: all within a cell diagonal.
    assert!(number(&v, "p95") < 0.03, "{v}");
    assert!((number(&v, "end_drift") - 0.5).abs() < 1e-3, "{v}");
    assert!((number(&v, "end_drift_raw") - 5.0).abs() < 1e-2, "{v}");
    assert!(number(&v, "ate_rmse") > 0.05 && number(&v, "ate_rmse") < number(&v, "ate_rmse_raw"), "{v}");
    assert!(is_png(&out.join("trajectories.png")) && is_png(&out.join("deviation_histogram.png")));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The `[section]` arrays of a calibration TOML: `("accel.scale", [..])` and so on.
fn calibration_arrays(path: &Path) -> Vec<(String, Vec<f64>)> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut section = String::new();
    let mut out = Vec::new();
    for line in text.lines() {
        let line = line.split('#').next().unwrap_or("").trim();
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            section = name.to_string();
        } else if let Some((key, value)) = line.split_once('=')
            && let Some(list) = value.trim().strip_prefix('[').and_then(|v| v.strip_suffix(']'))
        {
            let values = list.split(',').map(|x| x.trim().parse().expect("number")).collect();
            out.push((format!("{section}.{}", key.trim()), values));
        }
    }
    out
}

#[test]
fn sim_calibrate_process_eval_chain_with_and_without_the_calibration() {
    let dir = scratch_dir("sim_chain");
    // A user calibrates their IMU (device 1) once...
    sim("static-poses", &dir.join("poses"), &["--truth-spacing", "0.2"]);
    let calibration = dir.join("calibration.toml");
    let (status, _, stderr) = run(kestrel()
        .arg("calibrate")
        .arg("--recording")
        .arg(dir.join("poses/recording.mcap"))
        .arg("--out")
        .arg(&calibration));
    assert!(status.success(), "kestrel calibrate failed: {stderr}");
    let found = calibration_arrays(&calibration);
    let truth: std::collections::BTreeMap<String, Vec<f64>> =
        calibration_arrays(&dir.join("poses/truth_calibration.toml")).into_iter().collect();
    let limits = [
        ("accel.misalignment", 5e-4),
        ("accel.scale", 2e-4),
        ("accel.bias", 3e-3),
        ("gyro.misalignment", 1e-3),
        ("gyro.scale", 1e-3),
        ("gyro.bias", 1e-4),
    ];
    for (key, limit) in limits {
        let f = &found.iter().find(|(k, _)| k == key).unwrap_or_else(|| panic!("{key} missing")).1;
        let t = &truth[key];
        let error = f.iter().zip(t).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        eprintln!("calibrate recovered {key} to {error:.1e}");
        assert!(f.len() == t.len() && error < limit, "{key}: {f:?} vs {t:?}");
    }
    // ...then walks the corridor with it (other noise, the same device).
    sim("corridor", &dir.join("walk"), &["--seed", "1", "--truth-spacing", "0.03"]);
    let mut figures = Vec::new();
    for (name, with) in [("with", true), ("without", false)] {
        let processed = dir.join(format!("process-{name}"));
        let mut cmd = kestrel();
        cmd.arg("process")
            .arg(dir.join("walk/recording.mcap"))
            .args(["--standstill", "lidar", "--out"])
            .arg(&processed);
        if with {
            cmd.arg("--calibration").arg(&calibration);
        }
        let (status, _, stderr) = run(&mut cmd);
        assert!(status.success(), "kestrel process ({name} calibration) failed: {stderr}");
        let out = dir.join(format!("eval-{name}"));
        let (status, stdout, stderr) = run(kestrel()
            .arg("eval")
            .arg("--cloud")
            .arg(processed.join("cloud.ply"))
            .arg("--truth")
            .arg(dir.join("walk/truth_cloud.ply"))
            .arg("--trajectory")
            .arg(processed.join("trajectory.csv"))
            .arg("--truth-trajectory")
            .arg(dir.join("walk/truth_trajectory.csv"))
            .arg("--trajectory-raw")
            .arg(processed.join("trajectory_raw.csv"))
            .arg("--out")
            .arg(&out));
        assert!(status.success(), "kestrel eval ({name} calibration) failed: {stderr}");
        eprintln!("{name} the calibration:\n{stdout}");
        figures.push(eval_json(&out));
    }
    let (with, without) = (&figures[0], &figures[1]);
    // The calibration must show: a better cloud and trajectory; and drift removal must
    // beat no drift removal by far.
    for key in ["p70", "p90", "ate_rmse", "end_drift"] {
        assert!(number(with, key) < number(without, key), "{key}: with {with} without {without}");
    }
    assert!(number(with, "p90") < 0.5 && number(with, "end_drift") * 10.0 < number(with, "end_drift_raw"), "{with}");
    let _ = std::fs::remove_dir_all(&dir);
}
