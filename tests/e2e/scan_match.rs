//! kestrel's scan matcher on the real backpack (cartographer's test data: a walker with a
//! 1 079-beam 40 Hz Hokuyo) against an independent registration of the same scans: Open3D's
//! ICP in `tests/python/icp_oracle.py`, which reads the bag with the Python `rosbags`.

use std::process::Command;

use kestrel_method::scan_match::{self, Reference, ScanMatchConfig};
use kestrel_tests::*;
use nalgebra::{Isometry2, Vector2};
use serde_json::{Value, json};

/// Scans apart in each pair (0.5 s at 40 Hz).
const GAP: usize = 20;

fn bag_path() -> std::path::PathBuf {
    data_dir().join("cartographer_backpack_2d/b0-2014-07-21-12-42-53-tiny.bag")
}

/// Open3D's registration of scan `j` onto scan `k` for each `(k, j, seed yaw)`, as
/// `reference_from_scan` of the LiDAR frames, with the oracle's own fitness.
fn open3d(pairs: &[(usize, usize, f64)], scratch: &str) -> Vec<(Isometry2<f64>, f64)> {
    let dir = scratch_dir(scratch);
    let pairs_file = dir.join("pairs.json");
    let spec: Vec<Value> = pairs.iter().map(|&(k, j, yaw)| json!({"k": k, "j": j, "seed": [0.0, 0.0, yaw]})).collect();
    std::fs::write(&pairs_file, serde_json::to_string(&spec).expect("json")).expect("writes");
    let script = repo_root().join("tests/python/icp_oracle.py");
    let (status, out, err) = run(Command::new(python()).arg(&script).arg(bag_path()).arg(&pairs_file));
    assert!(status.success(), "icp_oracle.py: {err}");
    let oracle: Vec<Value> = serde_json::from_str(&out).expect("oracle JSON");
    assert_eq!(oracle.len(), pairs.len());
    pairs
        .iter()
        .zip(&oracle)
        .map(|(&(k, j, _), o)| {
            assert_eq!((o["k"].as_u64(), o["j"].as_u64()), (Some(k as u64), Some(j as u64)));
            let f = |key: &str| o[key].as_f64().unwrap_or_else(|| panic!("pair {k}: no {key} in {o}"));
            assert!(f("out_of_plane") < 1e-6 && f("fitness") > 0.5, "pair {k}: Open3D's own result is poor: {o}");
            (Isometry2::new(Vector2::new(f("x"), f("y")), f("yaw")), f("fitness"))
        })
        .collect()
}

/// The gyro's yaw between two stamps: the IMU's seed of a pair.
fn gyro_yaw(imu: &[kestrel_types::ImuSample], t0: u64, t1: u64) -> f64 {
    imu.windows(2)
        .filter(|w| w[1].stamp_ns > t0 && w[1].stamp_ns <= t1)
        .map(|w| w[1].gyro_rad_s[2] * (w[1].stamp_ns - w[0].stamp_ns) as f64 * 1e-9)
        .sum()
}

/// `kestrel process` of the bag with its URDF and `--correction CORRECTION` into `out`; its
/// summary.
fn process_bag(correction: &str, out: &std::path::Path) -> String {
    let urdf = data_dir().join("cartographer_backpack_2d/backpack_2d.urdf");
    let (status, stdout, stderr) = run(Command::new(bin("kestrel"))
        .arg("process")
        .arg(bag_path())
        .arg("--urdf")
        .arg(&urdf)
        .args(["--correction", correction, "--out"])
        .arg(out));
    assert!(status.success(), "{stderr}");
    stdout
}

#[test]
fn the_scan_matching_trajectory_moves_between_scans_k_and_k_plus_20_as_open3d_registers_them() {
    let bag = kestrel_bags::read(&bag_path(), &kestrel_bags::Options::default()).expect("reads");
    let out = scratch_dir("scan_match_trajectory");
    let stdout = process_bag("scan-matching", &out);
    assert!(stdout.contains("correction: scan-matching ("), "{stdout}");
    let rows: Vec<Vec<f64>> = std::fs::read_to_string(out.join("trajectory.csv"))
        .expect("written")
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().expect("number")).collect())
        .collect();
    // The LiDAR's planar pose at a scan's middle beam (where a registration of the raw,
    // not deskewed, scan puts its frame), from the nearest pose of the trajectory.
    let lidar_in_body = nalgebra::Vector3::new(0.1007, 0.0, 0.0558);
    let t0 = rows[0][0];
    let lidar_at = |t_ns: u64| -> Isometry2<f64> {
        let t = t_ns as f64 * 1e-9 - t0;
        let r = rows.iter().min_by(|a, b| (a[0] - t0 - t).abs().total_cmp(&(b[0] - t0 - t).abs())).expect("rows");
        let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(r[4], r[5], r[6], r[7]));
        let p = nalgebra::Vector3::new(r[1], r[2], r[3]) + q * lidar_in_body;
        let forward = q * nalgebra::Vector3::x();
        Isometry2::new(p.xy(), forward.y.atan2(forward.x))
    };
    let mid = |s: &kestrel_types::LidarScan| s.stamp_ns + s.duration_ns / 2;
    let pairs: Vec<(usize, usize, f64)> = (0..bag.scans.len() - GAP)
        .map(|k| (k, k + GAP, gyro_yaw(&bag.imu, bag.scans[k].stamp_ns, bag.scans[k + GAP].stamp_ns)))
        .collect();
    let oracle = open3d(&pairs, "scan_match_trajectory_oracle");
    let (mut worst_m, mut worst_deg) = (0.0f64, 0.0f64);
    for (&(k, j, _), (theirs, _)) in pairs.iter().zip(&oracle) {
        let ours = lidar_at(mid(&bag.scans[k])).inverse() * lidar_at(mid(&bag.scans[j]));
        let d = theirs.inverse() * ours;
        let (dm, ddeg) = (d.translation.vector.norm(), d.rotation.angle().abs().to_degrees());
        assert!(dm < 0.05 && ddeg < 1.0, "pair {k}–{j}: {dm:.3} m, {ddeg:.2}° from Open3D ({ours} vs {theirs})");
        worst_m = worst_m.max(dm);
        worst_deg = worst_deg.max(ddeg);
    }
    eprintln!("trajectory over {} pairs: worst {worst_m:.4} m, {worst_deg:.3}° from Open3D", pairs.len());

    // Beside it, the trajectory without scan matching: the standstill correction of the same
    // bag, as `--correction standstill` gives it, in the CSV and in the figure.
    let standstill = scratch_dir("scan_match_trajectory_standstill");
    let standstill_stdout = process_bag("standstill", &standstill);
    let beside = std::fs::read_to_string(out.join("trajectory_standstill.csv")).expect("written beside");
    assert_eq!(beside, std::fs::read_to_string(standstill.join("trajectory.csv")).expect("written"));
    let (line, standstill_line) = (
        stdout.lines().find(|l| l.starts_with("without scan matching")).expect("summary line"),
        standstill_stdout.lines().find(|l| l.starts_with("corrected:")).expect("summary line"),
    );
    assert!(line.ends_with(standstill_line.split_once("poses, ").expect("figures").1), "{line} / {standstill_line}");
    let colours = plotted_colours(&out.join("trajectories.png"));
    assert_eq!(colours.size, (1400, 700), "two panels");
    for (name, rgb) in [("scan matching", [30, 90, 220]), ("standstill", [20, 160, 60]), ("raw", [220, 40, 40])] {
        assert!(colours.count(rgb) > 500, "{name} drawn: {} pixels", colours.count(rgb));
    }
}

/// The pixels of a figure, to count those of one series' colour.
struct Figure {
    size: (u32, u32),
    rgb: Vec<[u8; 3]>,
}

impl Figure {
    fn count(&self, colour: [u8; 3]) -> usize {
        self.rgb.iter().filter(|&&p| p == colour).count()
    }
}

fn plotted_colours(path: &std::path::Path) -> Figure {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).expect("figure written")));
    let mut reader = decoder.read_info().expect("a PNG");
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("a frame");
    assert_eq!(info.color_type, png::ColorType::Rgb, "{path:?}");
    let rgb = buf[..info.buffer_size()].chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect();
    Figure { size: (info.width, info.height), rgb }
}

#[test]
fn scans_k_and_k_plus_20_of_the_backpack_register_as_open3d_registers_them() {
    let bag = kestrel_bags::read(&bag_path(), &kestrel_bags::Options::default()).expect("reads");
    let points: Vec<Vec<Vector2<f64>>> = bag
        .scans
        .iter()
        .map(|s| {
            s.returns()
                .map(|(_, a, r, _)| Vector2::new(f64::from(r) * f64::from(a).cos(), f64::from(r) * f64::from(a).sin()))
                .collect()
        })
        .collect();
    // The seed is the IMU's: the gyro's yaw between the two scans, no translation (a
    // walker's 0.5 s is a few decimetres: inside both registrations' first search radius).
    let pairs: Vec<(usize, usize, f64)> = (0..bag.scans.len() - GAP)
        .map(|k| (k, k + GAP, gyro_yaw(&bag.imu, bag.scans[k].stamp_ns, bag.scans[k + GAP].stamp_ns)))
        .collect();
    let oracle = open3d(&pairs, "scan_match_oracle");
    let config = ScanMatchConfig::default();
    let (mut thinned, mut normals) = (Vec::with_capacity(4096), Vec::with_capacity(4096));
    let (mut worst_m, mut worst_deg, mut max_turn_deg) = (0.0f64, 0.0f64, 0.0f64);
    for (&(k, j, yaw), (theirs, _)) in pairs.iter().zip(&oracle) {
        let reference = Reference::of_scan(&points[k], &config);
        scan_match::thin(&points[j], &config, &mut thinned);
        scan_match::line_normals(&thinned, &config, &mut normals);
        let m = scan_match::align_oriented(&reference, &thinned, &normals, &Isometry2::rotation(yaw), &config)
            .unwrap_or_else(|| panic!("pair {k}–{j}: no match"));
        let ours = m.reference_from_scan;
        let d = theirs.inverse() * ours;
        let (dm, ddeg) = (d.translation.vector.norm(), d.rotation.angle().abs().to_degrees());
        assert!(dm < 0.05 && ddeg < 1.0, "pair {k}–{j}: {dm:.3} m, {ddeg:.2}° from Open3D ({ours} vs {theirs}), {m:?}");
        worst_m = worst_m.max(dm);
        worst_deg = worst_deg.max(ddeg);
        max_turn_deg = max_turn_deg.max(theirs.rotation.angle().abs().to_degrees());
    }
    // The pairs are no trivial identity: the walker turns between them.
    assert!(max_turn_deg > 5.0, "{max_turn_deg}");
    eprintln!(
        "{} pairs: worst {worst_m:.4} m, {worst_deg:.3}° from Open3D; largest turn {max_turn_deg:.1}°",
        pairs.len()
    );
}
