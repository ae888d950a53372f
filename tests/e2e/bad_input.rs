//! Bad input given to the offline commands as a user would: NaN and inf in files, inputs
//! that leave almost nothing to compute from, missing files. Each gets a clear error or a
//! counted, named skip, never a number built on nothing.

use std::path::{Path, PathBuf};
use std::process::Command;

use kestrel_tests::*;

fn kestrel(args: &[&str]) -> (bool, String, String) {
    let (status, out, err) = run(Command::new(bin("kestrel")).args(args));
    assert!(!err.contains("panicked"), "kestrel {args:?} panicked: {err}");
    (status.success(), out, err)
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// The real MPU-9150 multi-position recording with `edits` (line number, new line) applied.
fn mpu9150_with(dir: &Path, name: &str, edits: &[(usize, &str)]) -> PathBuf {
    let text = std::fs::read_to_string(data_dir().join("mpu9150_multipos/imu0.csv")).expect("dataset");
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    for &(line, new) in edits {
        lines[line - 1] = new.to_string();
    }
    let path = dir.join(name);
    std::fs::write(&path, lines.join("\n") + "\n").expect("write");
    path
}

fn toml_values(path: &Path) -> Vec<f64> {
    let text = std::fs::read_to_string(path).expect("calibration written");
    assert!(!text.to_ascii_lowercase().contains("nan") && !text.contains("inf"), "{text}");
    let table: toml::Table = toml::from_str(&text).expect("TOML");
    let mut out = Vec::new();
    for section in ["accel", "gyro"] {
        for key in ["misalignment", "scale", "bias"] {
            let values = table[section][key].as_array().expect("array");
            out.extend(values.iter().map(|v| v.as_float().expect("float")));
        }
    }
    out
}

/// Regression: `kestrel calibrate --csv` with a NaN exited 0 and wrote `bias = [NaN, …]`,
/// which the estimator then refused to parse.
#[test]
fn calibrate_skips_and_names_rows_with_nan_or_inf_and_writes_only_finite_values() {
    let dir = scratch_dir("calnan");
    let clean = dir.join("clean.toml");
    let csv = mpu9150_with(&dir, "clean.csv", &[]);
    let (ok, _, err) = kestrel(&["calibrate", "--csv", s(&csv), "--init-static", "5", "--out", s(&clean)]);
    assert!(ok, "{err}");
    let bad = mpu9150_with(
        &dir,
        "nan.csv",
        &[(101, "1.0,NaN,0.001,0.04,-8.42,0.06,5.24"), (9001, "90.0,0.01,0.0,0.0,inf,0.0,9.8")],
    );
    let out = dir.join("nan.toml");
    let (ok, _, err) = kestrel(&["calibrate", "--csv", s(&bad), "--init-static", "5", "--out", s(&out)]);
    assert!(ok, "{err}");
    assert!(err.contains("2 rows skipped") && err.contains("line 101"), "the skip is told, with the line: {err}");
    let (a, b) = (toml_values(&clean), toml_values(&out));
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() < 1e-3, "two rows of 16 000 change nothing that matters: {a:?} vs {b:?}");
    }
}

/// Regression: `kestrel process --imu-csv` with 12 499 of 12 500 samples refused exited 0
/// and printed "path length -0.000 m".
#[test]
fn process_refuses_to_write_a_trajectory_built_on_almost_no_samples() {
    let dir = scratch_dir("procnodata");
    // Time runs backwards: every sample after the first goes back in time.
    let rows: String =
        (0..12_500).map(|i| format!("{},0.0,0.0,0.0,0.0,0.0,9.81\n", (12_500 - i) as f64 * 0.01)).collect();
    let csv = dir.join("backwards.csv");
    std::fs::write(&csv, rows).expect("write");
    let out = dir.join("out");
    let (ok, stdout, err) = kestrel(&["process", "--imu-csv", s(&csv), "--standstill", "imu", "--out", s(&out)]);
    assert!(!ok, "succeeded: {stdout}");
    assert!(err.contains("12499 of 12500"), "{err}");
    assert!(!out.join("trajectory.csv").exists(), "nothing written");
    // The same when the values, not the times, are bad.
    let rows: String = (0..12_500)
        .map(|i| format!("{},{},0.0,0.0,0.0,0.0,9.81\n", i as f64 * 0.01, if i == 0 { "0.0" } else { "nan" }))
        .collect();
    std::fs::write(&csv, rows).expect("write");
    let (ok, stdout, err) = kestrel(&["process", "--imu-csv", s(&csv), "--standstill", "imu", "--out", s(&out)]);
    assert!(!ok, "succeeded: {stdout}");
    assert!(err.contains("12499 rows skipped"), "{err}");
}

fn ascii_ply(path: &Path, points: &[[f64; 3]]) {
    let mut text = format!(
        "ply\nformat ascii 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
        points.len()
    );
    for p in points {
        text.push_str(&format!("{} {} {}\n", p[0], p[1], p[2]));
    }
    std::fs::write(path, text).expect("write");
}

/// Regression: `kestrel eval` on a 1-point cloud exited 0 with "RMS NaN cm".
#[test]
fn eval_refuses_a_cloud_too_small_to_measure() {
    let dir = scratch_dir("evalone");
    let truth = dir.join("truth.ply");
    let grid: Vec<[f64; 3]> =
        (0..400).map(|i| [(i % 20) as f64 * 0.1, (i / 20) as f64 * 0.1, 0.01 * (i % 7) as f64]).collect();
    ascii_ply(&truth, &grid);
    let one = dir.join("one.ply");
    ascii_ply(&one, &[[0.5, 0.5, 0.0]]);
    let out = dir.join("eval");
    let (ok, stdout, err) = kestrel(&["eval", "--cloud", s(&one), "--truth", s(&truth), "--out", s(&out)]);
    assert!(!ok, "succeeded: {stdout}");
    assert!(err.contains("one.ply") && err.contains("1 points"), "{err}");
    assert!(!stdout.contains("NaN"), "{stdout}");
    // An empty cloud says so once.
    let empty = dir.join("empty.ply");
    ascii_ply(&empty, &[]);
    let (ok, _, err) = kestrel(&["eval", "--cloud", s(&empty), "--truth", s(&truth), "--out", s(&out)]);
    assert!(!ok);
    assert!(err.contains("0 points"), "{err}");
}

/// Regression: "No such file or directory (os error 2): No such file or directory (os error 2)".
#[test]
fn an_error_says_its_cause_once() {
    let dir = scratch_dir("erronce");
    let missing = dir.join("missing.csv");
    let (ok, _, err) = kestrel(&["calibrate", "--csv", s(&missing)]);
    assert!(!ok);
    assert_eq!(err.matches("No such file or directory").count(), 1, "{err}");
    let missing_ply = dir.join("missing.ply");
    let (ok, _, err) =
        kestrel(&["eval", "--cloud", s(&missing_ply), "--truth", s(&missing_ply), "--out", s(&dir.join("e"))]);
    assert!(!ok);
    assert_eq!(err.matches("No such file or directory").count(), 1, "{err}");
}

#[test]
fn a_missing_calibration_file_is_a_configuration_error_that_names_its_key() {
    // Regression: the estimator exited 1 ("calibration file …: No such file"), so kestrel run
    // and systemd restarted it forever; a restart cannot make the file appear.
    let dir = scratch_dir("missing_calibration");
    let config = dir.join("estimator.toml");
    let missing = dir.join("no-such-calibration.toml");
    std::fs::write(
        &config,
        format!(
            "[bus]\nprefix = \"kestrel_missing_cal_{}\"\n[calibration]\nfile = \"{}\"\n",
            std::process::id(),
            s(&missing)
        ),
    )
    .expect("write");
    let (status, _, err) = run(Command::new(bin("kestrel-estimator")).arg("--config").arg(&config));
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(
        err.contains("calibration.file") && err.contains("estimator.toml") && err.contains("no-such-calibration.toml"),
        "{err}"
    );
}
