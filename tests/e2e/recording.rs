//! Recording and replay: the real recorder daemon on real shared memory, real
//! MCAP files read back by the independent Python readers, kill -9, a full disk, and
//! damaged files given to every command that reads recordings.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use kestrel_recording::{Recording, RecordingWriter, WriterOptions};
use kestrel_tests::*;
use kestrel_types::*;
use serde_json::Value;

fn kestrel(config: &Path) -> Command {
    let mut cmd = Command::new(bin("kestrel"));
    cmd.arg("--config").arg(config);
    cmd
}

/// A recorder on `prefix` writing to `out`, with `extra` lines for `[output]`.
fn recorder(dir: &Path, prefix: &str, out: &Path, extra: &str) -> Proc {
    let config = dir.join(format!("recorder-{prefix}.toml"));
    std::fs::write(&config, format!("[bus]\nprefix = \"{prefix}\"\n[output]\ndir = \"{}\"\n{extra}", out.display()))
        .expect("write config");
    let p = Proc::spawn("kestrel-recorder", Command::new(bin("kestrel-recorder")).arg("--config").arg(&config));
    wait_for(Duration::from_secs(20), || p.stderr().contains("recorder ready").then_some(()))
        .unwrap_or_else(|| panic!("recorder did not start: {}", p.stderr()));
    p
}

/// SIGTERM, then the exit status must be success.
fn stop(mut p: Proc) -> String {
    p.signal(libc::SIGTERM);
    let status = p.wait_timeout(Duration::from_secs(30));
    assert!(status.is_some_and(|s| s.success()), "{} did not stop cleanly: {status:?}\n{}", p.name, p.stderr());
    p.stderr()
}

fn mcap_files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|d| d.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|x| x == "mcap")).collect())
        .unwrap_or_default();
    files.sort();
    files
}

fn only_file(dir: &Path) -> PathBuf {
    let files = mcap_files(dir);
    assert_eq!(files.len(), 1, "one recording expected in {}: {files:?}", dir.display());
    files[0].clone()
}

fn info_json(file: &Path) -> Value {
    let (status, out, err) = run(Command::new(bin("kestrel")).args(["info", "--json"]).arg(file));
    assert!(status.success(), "kestrel info failed: {err}");
    serde_json::from_str(&out).unwrap_or_else(|e| panic!("info is not JSON: {e}: {out}"))
}

/// The lossless payload bytes per kestrel topic, in log-time order, via the library reader.
fn lossless_payloads(file: &Path) -> BTreeMap<String, Vec<Vec<u8>>> {
    let rec = Recording::open(file).expect("open recording");
    let mut out: BTreeMap<String, Vec<Vec<u8>>> = BTreeMap::new();
    for m in rec.raw_messages().expect("messages") {
        let m = m.expect("every message reads");
        if let Some(topic) = m.kestrel_topic {
            out.entry(topic.path().to_string()).or_default().push(m.data);
        }
    }
    out
}

pub(crate) fn python_json_lines(args: &[&str], file: &Path) -> Vec<Value> {
    let script = repo_root().join("tests/python/check_recording.py");
    let (status, out, err) = run(Command::new(python()).arg(script).args(args).arg(file));
    assert!(status.success(), "check_recording.py {args:?} failed: {err}");
    out.lines().map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON: {e}: {l}"))).collect()
}

/// 60 s of data at 1 kHz IMU and 10 Hz scans: 60 000 samples and 600 scans. They are
/// published ten times faster than real time (`kestrel pub --rate 10000` and `--rate 100`)
/// with blocking delivery (`--reliable`), so the test takes seconds, not a minute.
#[test]
fn sixty_seconds_of_imu_and_scans_record_without_gaps_and_replay_records_the_same_bytes() {
    let dir = scratch_dir("rec60");
    let (prefix_a, prefix_b) = (unique_prefix("rec60a"), unique_prefix("rec60b"));
    let (out_a, out_b) = (dir.join("a"), dir.join("b"));
    let config_a = bus_config(&dir, &prefix_a, "");
    let rec_a = recorder(&dir, &prefix_a, &out_a, "");
    let mut imu = Proc::spawn(
        "pub imu",
        kestrel(&config_a).args([
            "pub",
            "imu/raw",
            "-n",
            "60000",
            "--rate",
            "10000",
            "--reliable",
            "--wait-subscribers",
            "1",
        ]),
    );
    let mut scans = Proc::spawn(
        "pub scans",
        kestrel(&config_a).args([
            "pub",
            "lidar/scan",
            "-n",
            "600",
            "--rate",
            "100",
            "--reliable",
            "--wait-subscribers",
            "1",
        ]),
    );
    assert!(imu.wait_timeout(Duration::from_secs(120)).is_some_and(|s| s.success()), "{}", imu.stderr());
    assert!(scans.wait_timeout(Duration::from_secs(120)).is_some_and(|s| s.success()), "{}", scans.stderr());
    assert!(imu.stderr().contains("0 not delivered"), "{}", imu.stderr());
    let log = stop(rec_a);
    assert!(log.contains("recorded=60600 dropped=0"), "{log}");

    let file_a = only_file(&out_a);
    let info = info_json(&file_a);
    assert_eq!(info["finished"], true);
    let channels: BTreeMap<String, Value> = info["channels"]
        .as_array()
        .expect("channels")
        .iter()
        .map(|c| (c["topic"].as_str().unwrap_or("").to_string(), c.clone()))
        .collect();
    for (topic, n) in
        [("/kestrel/imu/raw", 60_000), ("/imu/raw", 60_000), ("/kestrel/lidar/scan", 600), ("/lidar/scan", 600)]
    {
        assert_eq!(channels[topic]["messages"], n, "{topic}: {info}");
    }
    for topic in ["/kestrel/imu/raw", "/kestrel/lidar/scan"] {
        assert_eq!(channels[topic]["seq_gaps"]["missed"], 0, "{topic}: {info}");
        assert_eq!(channels[topic]["seq_gaps"]["restarts"], 0, "{topic}: {info}");
    }

    // Replay A into a second pipeline while a second recorder records it.
    let config_b = bus_config(&dir, &prefix_b, "");
    let rec_b = recorder(&dir, &prefix_b, &out_b, "");
    let cores = cores();
    let (status, _, err) = run(kestrel(&config_b).args(["replay", "--max", "--wait-subscribers", "1"]).arg(&file_a));
    drop(cores);
    assert!(status.success(), "replay failed: {err}");
    assert!(err.contains("60600 samples published, 0 skipped"), "{err}");
    let log = stop(rec_b);
    assert!(log.contains("recorded=60600 dropped=0"), "{}", log.lines().rev().take(6).collect::<Vec<_>>().join("\n"));

    let (a, b) = (lossless_payloads(&file_a), lossless_payloads(&only_file(&out_b)));
    assert_eq!(a.keys().collect::<Vec<_>>(), vec!["imu/raw", "lidar/scan"]);
    for (topic, payloads) in &a {
        assert_eq!(payloads.len(), b[topic].len(), "{topic}");
        let first_diff = payloads.iter().zip(&b[topic]).position(|(x, y)| x != y);
        assert_eq!(first_diff, None, "{topic}: payload differs after replay and re-recording");
    }

    // The independent reader sees the published values on the ROS 2 channels.
    let decoded = python_json_lines(&["decode", "--max-per-topic", "50"], &file_a);
    let counts = &decoded.last().expect("counts line")["counts"];
    assert_eq!(counts["/imu/raw"], 60_000);
    assert_eq!(counts["/lidar/scan"], 600);
    let imu_msgs: Vec<&Value> = decoded.iter().filter(|m| m["channel"] == "/imu/raw").collect();
    assert_eq!(imu_msgs.len(), 50);
    for m in imu_msgs {
        assert_close(&m["msg"]["accel"], &[0.0, 0.0, 9.80665], "accel");
        assert_close(&m["msg"]["gyro"], &[0.0, 0.0, 0.2], "gyro");
        assert_eq!(m["msg"]["frame_id"], "body");
    }
    let scan = decoded.iter().find(|m| m["channel"] == "/lidar/scan").expect("a scan");
    assert_eq!(scan["msg"]["width"], 500);
    // The synthetic room (6 m x 4 m, LiDAR at its centre, turning): every range lies
    // between the nearest wall and the corner, and x, y are the range along the angle.
    for p in scan["msg"]["points"].as_array().expect("points") {
        let f = |k: &str| p[k].as_f64().unwrap_or_else(|| panic!("{k} missing: {p}"));
        let (range, angle) = (f("range"), f("angle"));
        assert!((2.0 - 1e-4..=13f64.sqrt() + 1e-4).contains(&range), "range off the room: {p}");
        assert!((f("x") - range * angle.cos()).abs() < 1e-4 && (f("y") - range * angle.sin()).abs() < 1e-4, "{p}");
    }
}

/// Numbers equal to 1e-12 relative (serde_json parses floats to within an ulp or two).
fn assert_close(actual: &Value, expected: &[f64], what: &str) {
    let a: Vec<f64> = actual.as_array().map(|v| v.iter().filter_map(Value::as_f64).collect()).unwrap_or_default();
    assert_eq!(a.len(), expected.len(), "{what}: {actual}");
    for (x, y) in a.iter().zip(expected) {
        assert!((x - y).abs() <= 1e-12 * y.abs().max(1.0), "{what}: {actual} != {expected:?}");
    }
}

fn pose(i: u64) -> Pose {
    let half = 0.01 * i as f64;
    Pose {
        stamp_ns: 5_000_000_000 + i * 1_000_000,
        seq: i,
        imu_seq: i,
        world_from_body: [half.cos(), 0.0, 0.0, half.sin()],
        position_m: [0.5 * i as f64, -0.25 * i as f64, 1.0 + i as f64],
        velocity_m_s: [0.0; 3],
        source_stamp_ns: 0,
        motion_state: 1,
        correction_epoch: 0,
    }
}

#[test]
fn the_python_readers_decode_imu_scan_pose_and_cloud_with_the_written_values() {
    let dir = scratch_dir("rospy");
    let file = dir.join("values.mcap");
    let mut w = RecordingWriter::new(&file, WriterOptions::default()).expect("create");
    let imu = ImuSample::new(4_000_000_123, 7, [0.125, -0.5, 2.0], [1.5, -9.75, 0.25]);
    w.write_sample(kestrel_types::IMU_RAW, &imu).expect("imu");
    let mut scan = LidarScan::boxed();
    scan.seq = 3;
    scan.stamp_ns = 4_100_000_000;
    scan.push(0, 0.0, 2.0, 10);
    scan.push(1_000, std::f32::consts::FRAC_PI_2, 0.0, 0);
    scan.push(2_000, std::f32::consts::PI, 1.5, 30);
    w.write_sample(kestrel_types::LIDAR_SCAN, &scan).expect("scan");
    let p = pose(3);
    w.write_sample(kestrel_types::POSE_LIVE, &p).expect("pose");
    let points = [
        WorldPoint { position_m: [1.0, 2.0, 3.0], intensity: 4.0 },
        WorldPoint { position_m: [-1.5, 0.5, 8.25], intensity: 0.0 },
    ];
    let header = PointChunkHeader {
        seq: 1,
        first_stamp_ns: 4_200_000_000,
        last_stamp_ns: 4_300_000_000,
        scan_seq: 3,
        frame: 1,
        point_count: 2,
        correction_epoch: 1,
        voxel_um: 0,
    };
    w.write_chunk(kestrel_types::POINTS, &header, &points).expect("points");
    w.finish().expect("finish");

    let decoded = python_json_lines(&["decode"], &file);
    let by = |channel: &str| {
        decoded.iter().find(|m| m["channel"] == channel).unwrap_or_else(|| panic!("no {channel}: {decoded:?}"))
    };
    let m = &by("/imu/raw")["msg"];
    assert_eq!(m["stamp_ns"], 4_000_000_123u64);
    assert_close(&m["gyro"], &[0.125, -0.5, 2.0], "gyro");
    assert_close(&m["accel"], &[1.5, -9.75, 0.25], "accel");
    assert_eq!(m["orientation_covariance0"], -1.0, "orientation is marked absent");
    let m = &by("/lidar/scan")["msg"];
    assert_eq!(m["frame_id"], "lidar");
    assert_eq!(m["fields"], serde_json::json!(["x", "y", "z", "intensity", "range", "angle", "t"]));
    let pts = m["points"].as_array().expect("points");
    assert_eq!(pts.len(), 3);
    assert_eq!(
        (pts[0]["x"].as_f64(), pts[0]["y"].as_f64(), pts[0]["intensity"].as_f64()),
        (Some(2.0), Some(0.0), Some(10.0))
    );
    assert!(pts[1]["x"].is_null() && pts[1]["range"] == 0.0, "no return is NaN: {}", pts[1]);
    assert!((pts[2]["x"].as_f64().expect("x") + 1.5).abs() < 1e-6 && pts[2]["t"] == 2000);
    let m = &by("/pose/live")["msg"];
    assert_eq!(m["frame_id"], "world");
    assert_close(&m["position"], &p.position_m, "position");
    assert_close(&m["orientation_wxyz"], &p.world_from_body, "orientation");
    let c = &by("/points")["msg"];
    assert_eq!(c["stamp_ns"], 4_300_000_000u64);
    assert_eq!(
        c["points"],
        serde_json::json!([
            {"x": 1.0, "y": 2.0, "z": 3.0, "intensity": 4.0}, {"x": -1.5, "y": 0.5, "z": 8.25, "intensity": 0.0}
        ])
    );
}

#[test]
fn a_recorder_killed_with_sigkill_leaves_a_file_read_up_to_its_last_complete_chunk() {
    let dir = scratch_dir("kill9");
    let prefix = unique_prefix("kill9");
    let out = dir.join("out");
    let config = bus_config(&dir, &prefix, "");
    let mut rec = recorder(&dir, &prefix, &out, "flush_ms = 200\n");
    let mut imu = Proc::spawn(
        "pub imu",
        kestrel(&config).args(["pub", "imu/raw", "-n", "20000", "--rate", "1000", "--wait-subscribers", "1"]),
    );
    std::thread::sleep(Duration::from_millis(2500));
    rec.kill9();
    imu.kill9();
    let file = only_file(&out);
    let stream = &python_json_lines(&["stream"], &file)[0];
    assert_eq!(stream["ended"], "end_of_file", "{stream}");
    let seqs: Vec<u64> =
        stream["seqs"]["imu/raw"].as_array().expect("imu seqs").iter().filter_map(Value::as_u64).collect();
    // 2.5 s at 1 kHz were published; chunks close every 200 ms, so at most ~0.2 s (plus a
    // tick) are lost, and none of what was written is out of order or missing.
    assert!(seqs.len() >= 1500, "only {} samples readable", seqs.len());
    assert_eq!(seqs, (0..seqs.len() as u64).collect::<Vec<_>>());
    assert_eq!(stream["counts"]["/imu/raw"].as_u64(), Some(seqs.len() as u64), "ROS 2 channel complete too");

    // kestrel's own tools: a clear error, unless told to use the complete part.
    let (status, _, err) = run(Command::new(bin("kestrel")).arg("info").arg(&file));
    assert!(!status.success() && err.contains("cut short"), "{err}");
    let (status, out_text, err) =
        run(Command::new(bin("kestrel")).args(["info", "--json", "--allow-truncated"]).arg(&file));
    assert!(status.success(), "{err}");
    let info: Value = serde_json::from_str(&out_text).expect("json");
    assert_eq!(info["finished"], false);

    // A restarted recorder gives the file its summary back, in the background.
    let rec = recorder(&dir, &prefix, &out, "");
    wait_for(Duration::from_secs(30), || rec.stderr().contains("recovered a recording left unfinished").then_some(()))
        .unwrap_or_else(|| panic!("no recovery: {}", rec.stderr()));
    stop(rec);
    let info = info_json(&file);
    assert_eq!(info["finished"], true, "{info}");
    // Seeking readers (Python make_reader) open it now, with every complete message.
    let decoded = python_json_lines(&["decode", "--max-per-topic", "0"], &file);
    assert_eq!(decoded.last().expect("counts")["counts"]["/kestrel/imu/raw"].as_u64(), Some(seqs.len() as u64));
}

/// A tmpfs of `size`, unmounted on drop.
struct SmallDisk(PathBuf);

impl SmallDisk {
    fn mount(dir: &Path, size: &str) -> Result<SmallDisk, String> {
        let at = dir.join("disk");
        std::fs::create_dir_all(&at).map_err(|e| e.to_string())?;
        let (status, _, err) =
            run(Command::new("mount").args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"]).arg(&at));
        if status.success() { Ok(SmallDisk(at)) } else { Err(err) }
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

/// Fills a small tmpfs with 4096-point scans, frees it, and checks that the recorder kept
/// running, logged, counted drops and resumed in a new file: below the reserve the
/// recorder stops first and finishes the file cleanly.
#[test]
fn below_the_free_space_reserve_the_file_is_finished_and_recording_resumes_later() {
    let test = "diskreserve";
    let dir = scratch_dir(test);
    let disk = match SmallDisk::mount(&dir, "8m") {
        Ok(d) => d,
        Err(e) => {
            // Mounting needs root (CI and the project machines run as root).
            eprintln!("SKIPPED {test}: cannot mount a tmpfs: {e}");
            return;
        }
    };
    let prefix = unique_prefix(test);
    let config = bus_config(&dir, &prefix, "");
    let rec = recorder(&dir, &prefix, &disk.0, "min_free_mib = 5\nretry_ms = 100\nflush_ms = 100\n");
    let mut scans = Proc::spawn(
        "pub scans",
        kestrel(&config).args([
            "pub",
            "lidar/scan",
            "-n",
            "100000",
            "--rate",
            "200",
            "--points",
            "4096",
            "--wait-subscribers",
            "1",
        ]),
    );
    wait_for(Duration::from_secs(60), || rec.stderr().contains("recording stopped").then_some(()))
        .unwrap_or_else(|| panic!("the disk never filled: {}", rec.stderr()));
    assert!(rec.stderr().contains("below output.min_free_mib"), "{}", rec.stderr());
    let full = mcap_files(&disk.0);
    assert_eq!(full.len(), 1, "{full:?}");
    assert_eq!(info_json(&full[0])["finished"], true, "stopping at the reserve finishes the file");
    // recorder/health says so while it lasts: samples received and not written, degraded.
    let health = wait_for(Duration::from_secs(10), || {
        let (status, out, _) = run(kestrel(&config).args(["echo", "recorder/health", "--json", "-n", "1"]));
        let v: Value = serde_json::from_str(out.lines().next()?).ok()?;
        (status.success() && v["dropped"].as_u64().unwrap_or(0) > 0 && v["state"] == "degraded").then_some(v)
    });
    let health = health.unwrap_or_else(|| panic!("recorder/health does not report the drops:\n{}", rec.stderr()));
    assert_eq!(health["source"], "recorder", "{health}");
    assert!(health["frames_ok"].as_u64().is_some_and(|n| n > health["dropped"].as_u64().unwrap_or(0)), "{health}");
    std::thread::sleep(Duration::from_millis(500));
    assert!(scans.child.try_wait().ok().flatten().is_none(), "publisher still running");
    std::fs::remove_file(&full[0]).expect("free space");
    wait_for(Duration::from_secs(30), || rec.stderr().contains("recording resumed").then_some(()))
        .unwrap_or_else(|| panic!("recording did not resume: {}", rec.stderr()));
    std::thread::sleep(Duration::from_millis(300));
    scans.kill9();
    let log = stop(rec);
    let totals = final_totals(&log);
    assert!(totals("dropped") > 0 && totals("files") >= 2, "{log}");
    // The file written after space returned is a good recording (cut at a record boundary
    // if the disk filled once more).
    let resumed = mcap_files(&disk.0);
    assert!(!resumed.is_empty(), "no file after resuming");
    let (status, _, err) = run(Command::new(bin("kestrel")).args(["info", "--allow-truncated"]).arg(&resumed[0]));
    assert!(status.success(), "{err}");
}

/// The recorder's `recorder finished` totals, by field name.
fn final_totals(log: &str) -> impl Fn(&str) -> u64 + '_ {
    let line = log.lines().find(|l| l.contains("recorder finished")).unwrap_or("");
    move |name: &str| {
        line.split_whitespace()
            .find_map(|w| w.strip_prefix(&format!("{name}=")))
            .and_then(|v| v.parse().ok())
            .unwrap_or(0)
    }
}

/// Regression: with `min_free_mib = 0` the writes hit ENOSPC, and the recorder then started
/// a new, empty file at every retry ("recording resumed", fail again: 15 files in 44 s).
/// Now the disk-full stop leaves one file, which gets its summary once space returns, and
/// recording resumes once.
#[test]
fn a_full_disk_without_reserve_leaves_one_finished_file_and_recording_resumes_once_space_returns() {
    let test = "diskfull";
    let dir = scratch_dir(test);
    let disk = match SmallDisk::mount(&dir, "7m") {
        Ok(d) => d,
        Err(e) => {
            eprintln!("SKIPPED {test}: cannot mount a tmpfs: {e}");
            return;
        }
    };
    // Space that can be given back later without touching the recording.
    let ballast = disk.0.join("ballast");
    std::fs::write(&ballast, vec![1u8; 4 * 1024 * 1024]).expect("ballast");
    let prefix = unique_prefix(test);
    let config = bus_config(&dir, &prefix, "");
    let rec = recorder(&dir, &prefix, &disk.0, "min_free_mib = 0\nretry_ms = 100\nflush_ms = 100\n");
    let mut scans = Proc::spawn(
        "pub scans",
        kestrel(&config).args([
            "pub",
            "lidar/scan",
            "-n",
            "100000",
            "--rate",
            "200",
            "--points",
            "4096",
            "--wait-subscribers",
            "1",
        ]),
    );
    wait_for(Duration::from_secs(60), || rec.stderr().contains("recording stopped").then_some(()))
        .unwrap_or_else(|| panic!("the disk never filled: {}", rec.stderr()));
    assert!(rec.stderr().contains("No space left"), "{}", rec.stderr());
    // Twenty retries on a disk that is still full: no new file.
    std::thread::sleep(Duration::from_secs(2));
    let full = mcap_files(&disk.0);
    assert_eq!(full.len(), 1, "one file while the disk is full: {full:?}\n{}", rec.stderr());
    assert!(!rec.stderr().contains("recording resumed"), "{}", rec.stderr());
    let (status, _, err) = run(Command::new(bin("kestrel")).args(["info", "--allow-truncated"]).arg(&full[0]));
    assert!(status.success(), "the file the disk filled up with is readable: {err}");
    scans.kill9();
    std::fs::remove_file(&ballast).expect("free space");
    wait_for(Duration::from_secs(30), || rec.stderr().contains("recovered a recording left unfinished").then_some(()))
        .unwrap_or_else(|| panic!("the abandoned file did not get its summary: {}", rec.stderr()));
    assert_eq!(rec.stderr().matches("recording resumed").count(), 1, "{}", rec.stderr());
    assert_eq!(info_json(&full[0])["finished"], true, "the disk-full file is finished");
    let log = stop(rec);
    let totals = final_totals(&log);
    assert!(totals("dropped") > 0 && totals("write_errors") >= 1, "{log}");
    assert_eq!(totals("files"), 2, "{log}");
    for f in mcap_files(&disk.0) {
        assert_eq!(info_json(&f)["finished"], true, "{}", f.display());
    }
}

fn damaged_copies(dir: &Path) -> Vec<(String, PathBuf)> {
    let good = dir.join("good.mcap");
    let mut w =
        RecordingWriter::new(&good, WriterOptions { chunk_bytes: 16 * 1024, ..Default::default() }).expect("create");
    for i in 0..3000u64 {
        w.write_sample(
            kestrel_types::IMU_RAW,
            &ImuSample::new(1_000_000_000 + i * 1_000_000, i, [0.0; 3], [0.0, 0.0, 9.81]),
        )
        .expect("imu");
        if i % 100 == 0 {
            let mut scan = LidarScan::boxed();
            scan.seq = i / 100;
            scan.stamp_ns = 1_000_000_000 + i * 1_000_000;
            for k in 0..400 {
                scan.push(k * 100, k as f32 * 0.0157, 3.0, 1);
            }
            w.write_sample(kestrel_types::LIDAR_SCAN, &scan).expect("scan");
        }
    }
    w.finish().expect("finish");
    let bytes = std::fs::read(&good).expect("read");
    let mut out = Vec::new();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).expect("write");
    out.push(("cut in half".to_string(), cut));
    let mut flipped = bytes.clone();
    for at in (bytes.len() / 4..bytes.len() / 2).step_by(97) {
        flipped[at] ^= 0xa5;
    }
    let corrupt = dir.join("corrupt.mcap");
    std::fs::write(&corrupt, &flipped).expect("write");
    out.push(("bytes flipped".to_string(), corrupt));
    let garbage = dir.join("garbage.mcap");
    std::fs::write(&garbage, b"this is not a recording").expect("write");
    out.push(("not MCAP".to_string(), garbage));
    out.push(("missing".to_string(), dir.join("missing.mcap")));
    out
}

#[test]
fn truncated_and_corrupt_recordings_give_clear_errors_in_replay_info_and_process() {
    let dir = scratch_dir("damaged");
    let config = bus_config(&dir, &unique_prefix("damaged"), "");
    let out = dir.join("out");
    for (what, file) in damaged_copies(&dir) {
        let f = file.to_str().expect("utf-8 path");
        let o = out.to_str().expect("utf-8 path");
        for args in [
            vec!["info", f],
            vec!["replay", "--max", f],
            vec!["process", f, "--standstill", "imu", "--out", o],
            vec!["calibrate", "--recording", f],
        ] {
            let (status, _, err) = run(kestrel(&config).args(&args));
            assert!(!status.success(), "{what}: `kestrel {}` succeeded", args.join(" "));
            assert!(
                err.contains("kestrel: error:")
                    && err.contains(file.file_name().and_then(|n| n.to_str()).unwrap_or("")),
                "{what}: `kestrel {}`: unclear error: {err}",
                args.join(" ")
            );
            assert!(!err.contains("panicked"), "{what}: `kestrel {}` panicked: {err}", args.join(" "));
        }
    }
}

#[test]
fn process_runs_the_estimator_over_a_recording_and_writes_trajectories_cloud_and_summary() {
    let dir = scratch_dir("process");
    // `kestrel sim` writes its recording through the recorder's writer: IMU and scans.
    let (status, _, err) =
        run(Command::new(bin("kestrel")).args(["sim", "--scenario", "corridor", "--out"]).arg(dir.join("sim")));
    assert!(status.success(), "sim failed: {err}");
    let out = dir.join("out");
    let (status, stdout, err) = run(Command::new(bin("kestrel"))
        .arg("process")
        .arg(dir.join("sim/recording.mcap"))
        .args(["--standstill", "both", "--out"])
        .arg(&out));
    assert!(status.success(), "process failed: {err}");
    let imu = stdout
        .lines()
        .find_map(|l| l.strip_prefix("input: "))
        .and_then(|l| l.split_whitespace().next())
        .and_then(|n| n.parse::<usize>().ok());
    let imu = imu.unwrap_or_else(|| panic!("no input line: {stdout}"));
    assert!(imu > 10_000, "{stdout}");
    for name in ["trajectory.csv", "trajectory_raw.csv"] {
        let text = std::fs::read_to_string(out.join(name)).expect("trajectory written");
        assert_eq!(text.lines().next(), Some("t_s,x,y,z,qw,qx,qy,qz"));
        assert_eq!(text.lines().count() - 1, imu, "{name}: one pose per IMU sample");
    }
    let ply = std::fs::read(out.join("cloud.ply")).expect("cloud written");
    let header_end = ply.windows(11).position(|w| w == b"end_header\n").expect("PLY header") + 11;
    let header = String::from_utf8_lossy(&ply[..header_end]).to_string();
    assert!(header.contains("format binary_little_endian 1.0") && header.contains("property float x"), "{header}");
    let vertices: usize =
        header.lines().find_map(|l| l.strip_prefix("element vertex ")).and_then(|n| n.parse().ok()).expect("count");
    assert!(vertices > 1000, "{header}");
    assert_eq!(ply.len() - header_end, vertices * (4 * 4 + 4), "x y z intensity float32 + scan uint32 per vertex");
    assert!(stdout.contains(&format!("cloud: {vertices} points")), "{stdout}");
    assert!(std::fs::read_to_string(out.join("summary.txt")).is_ok_and(|s| s.contains("standstills:")));
}

#[test]
fn calibrate_reads_the_imu_channel_of_a_recording() {
    let dir = scratch_dir("calrec");
    let (status, _, err) =
        run(Command::new(bin("kestrel")).args(["sim", "--scenario", "static-poses", "--out"]).arg(dir.join("sim")));
    assert!(status.success(), "sim failed: {err}");
    let (status, stdout, err) =
        run(Command::new(bin("kestrel")).args(["calibrate", "--recording"]).arg(dir.join("sim/recording.mcap")));
    assert!(status.success(), "calibrate failed: {err}");
    let text = format!("{stdout}{err}");
    let after: f64 = text
        .lines()
        .find_map(|l| l.strip_prefix("|a| after:"))
        .and_then(|l| l.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no |a| after line: {text}"));
    assert!((after - 9.80665).abs() < 0.01, "{text}");
}

#[test]
fn files_rotate_by_size_and_time_and_together_hold_every_sample_once() {
    let dir = scratch_dir("rotate");
    let prefix = unique_prefix("rotate");
    let out = dir.join("out");
    let config = bus_config(&dir, &prefix, "");
    let rec = recorder(&dir, &prefix, &out, "rotate_mib = 1\nrotate_s = 1\nchunk_kib = 256\n");
    let mut scans = Proc::spawn(
        "pub scans",
        kestrel(&config).args([
            "pub",
            "lidar/scan",
            "-n",
            "300",
            "--rate",
            "100",
            "--points",
            "4096",
            "--reliable",
            "--wait-subscribers",
            "1",
        ]),
    );
    assert!(scans.wait_timeout(Duration::from_secs(60)).is_some_and(|s| s.success()), "{}", scans.stderr());
    let log = stop(rec);
    assert!(log.contains("recorded=300 dropped=0"), "{log}");
    let files = mcap_files(&out);
    assert!(files.len() >= 3, "3 s of 4096-point scans at 100 Hz: expected several files, got {files:?}");
    let mut seqs = Vec::new();
    for f in &files {
        let info = info_json(f);
        assert_eq!(info["finished"], true, "{}", f.display());
        // The size limit is checked after each sample: a file overshoots by at most a chunk.
        assert!(info["file_bytes"].as_u64().unwrap_or(u64::MAX) < 2 * 1024 * 1024, "{info}");
        let rec = Recording::open(f).expect("open");
        seqs.extend(rec.messages().expect("messages").map(|m| m.expect("decodes").sample.seq()));
    }
    assert_eq!(seqs, (0..300).collect::<Vec<u64>>(), "every scan once, in order across the files");
}

/// Regression: a second recorder (another pipeline's, or a bare `kestrel-recorder`)
/// started in the same directory "recovered" the first one's open file, which then went on
/// writing into a deleted inode; and two recorders started within one second collided on
/// the file name (`File exists`).
#[test]
fn recorders_sharing_a_directory_never_recover_or_reuse_each_others_open_files() {
    let dir = scratch_dir("sharedir");
    let (prefix_a, prefix_b) = (unique_prefix("sharedira"), unique_prefix("sharedirb"));
    let out = dir.join("out");
    let config_a = bus_config(&dir, &prefix_a, "");
    // Both start within a second: the second must take the next free name.
    let rec_a = recorder(&dir, &prefix_a, &out, "flush_ms = 50\n");
    let rec_b = recorder(&dir, &prefix_b, &out, "flush_ms = 50\n");
    let mut imu = Proc::spawn(
        "pub imu",
        kestrel(&config_a).args([
            "pub",
            "imu/raw",
            "-n",
            "6000",
            "--rate",
            "2000",
            "--reliable",
            "--wait-subscribers",
            "1",
        ]),
    );
    // Once A's file has flushed chunks on disk (and no summary), a third recorder starts.
    wait_for(Duration::from_secs(30), || {
        mcap_files(&out)
            .iter()
            .any(|f| Recording::open(f).is_ok_and(|r| r.messages().is_ok_and(|m| m.count() > 200)))
            .then_some(())
    })
    .unwrap_or_else(|| panic!("no samples on disk: {}", rec_a.stderr()));
    let rec_c = recorder(&dir, &unique_prefix("sharedirc"), &out, "");
    wait_for(Duration::from_secs(30), || (rec_c.stderr().matches("left alone").count() >= 2).then_some(()))
        .unwrap_or_else(|| panic!("the third recorder did not leave both open files alone: {}", rec_c.stderr()));
    assert!(imu.wait_timeout(Duration::from_secs(60)).is_some_and(|s| s.success()), "{}", imu.stderr());
    let log_c = stop(rec_c);
    assert!(!log_c.contains("recovered a recording"), "{log_c}");
    let log_a = stop(rec_a);
    stop(rec_b);
    assert!(log_a.contains("recorded=6000 dropped=0"), "{log_a}");
    let files = mcap_files(&out);
    assert_eq!(files.len(), 3, "{files:?}");
    let mut imu_messages = 0;
    for f in &files {
        let info = info_json(f);
        assert_eq!(info["finished"], true, "{}: {info}", f.display());
        imu_messages += info["channels"]
            .as_array()
            .expect("channels")
            .iter()
            .filter(|c| c["topic"] == "/kestrel/imu/raw")
            .map(|c| c["messages"].as_u64().unwrap_or(0))
            .sum::<u64>();
    }
    assert_eq!(imu_messages, 6000, "every sample A recorded is in a file on disk");
}

/// Regression: `kestrel replay` of a cut file without `--allow-truncated` published the
/// complete part (8 671 samples) and only then failed. A recorder on the bus sees nothing.
#[test]
fn replay_of_a_damaged_file_publishes_nothing_before_it_fails() {
    let dir = scratch_dir("replaycheck");
    let prefix = unique_prefix("replaycheck");
    let config = bus_config(&dir, &prefix, "");
    let out = dir.join("out");
    let rec = recorder(&dir, &prefix, &out, "");
    for (what, file) in damaged_copies(&dir).into_iter().take(2) {
        let (status, _, err) = run(kestrel(&config).args(["replay", "--max"]).arg(&file));
        assert!(!status.success(), "{what}: replay succeeded");
        assert!(!err.contains("samples published"), "{what}: {err}");
    }
    let log = stop(rec);
    assert!(log.contains("recorded=0 dropped=0"), "{log}");
}
