//! `kestrel calibrate --noise` against an independent Allan deviation (PyPI `allantools`,
//! `oadev`, in .venv via `tests/python/allan_oracle.py`) on the still starts of two real
//! recordings and on simulated noise of known density; the TOML it writes, merged into an
//! existing calibration; the same curve from a recording; non-finite input refused.

use std::path::{Path, PathBuf};
use std::process::Command;

use kestrel_method::Calibration;
use kestrel_recording::{RecordingWriter, WriterOptions};
use kestrel_tests::*;
use kestrel_types::ImuSample;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use serde_json::Value;

/// `t_s,gx,gy,gz,ax,ay,az` rows.
type Rows = Vec<[f64; 7]>;

fn read_rows(rel: &str, until_s: f64) -> Rows {
    let path = data_dir().join(rel);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .filter_map(|l| {
            let v: Vec<f64> = l.split(',').map(|f| f.trim().parse().ok()).collect::<Option<_>>()?;
            <[f64; 7]>::try_from(&v[..7]).ok()
        })
        .take_while(|r| r[0] < until_s)
        .collect()
}

fn write_csv(path: &Path, rows: &Rows) {
    let mut s = String::from("t_s,gx,gy,gz,ax,ay,az\n");
    for r in rows {
        let cells: Vec<String> = r.iter().map(|v| format!("{v:?}")).collect();
        s.push_str(&cells.join(","));
        s.push('\n');
    }
    std::fs::write(path, s).expect("write csv");
}

/// `kestrel calibrate --noise ARGS`: stdout, failing the test on an error.
fn noise(args: &[&std::ffi::OsStr]) -> String {
    let (status, out, err) = run(Command::new(bin("kestrel")).args(["calibrate", "--noise"]).args(args));
    assert!(status.success(), "kestrel calibrate --noise failed: {err}\n{out}");
    out
}

/// `tau_s` and the six curves of a `--curve` CSV.
fn read_curve(path: &Path) -> (Vec<f64>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).expect("curve");
    let rows: Vec<Vec<f64>> =
        text.lines().skip(1).map(|l| l.split(',').map(|v| v.parse().expect("number")).collect()).collect();
    let taus = rows.iter().map(|r| r[0]).collect();
    let axes = (1..7).map(|j| rows.iter().map(|r| r[j]).collect()).collect();
    (taus, axes)
}

/// allantools' `oadev` of `data` at the τ of `curve`, compared point by point.
fn assert_agrees_with_allantools(data: &Path, curve: &Path) -> usize {
    let script = repo_root().join("tests/python/allan_oracle.py");
    let (status, out, err) = run(Command::new(python()).arg(&script).arg(data).arg(curve));
    assert!(status.success(), "allan_oracle.py failed: {err}");
    let oracle: Value = serde_json::from_str(out.trim()).expect("JSON");
    let (taus, axes) = read_curve(curve);
    let oracle_taus: Vec<f64> = oracle["taus"].as_array().expect("taus").iter().filter_map(Value::as_f64).collect();
    assert_eq!(oracle_taus.len(), taus.len(), "allantools took every τ of the curve");
    for (a, b) in taus.iter().zip(&oracle_taus) {
        assert!((a - b).abs() <= 1e-12 * a, "τ {a} against allantools' {b}");
    }
    for (j, axis) in axes.iter().enumerate() {
        let theirs: Vec<f64> = oracle["adev"][j].as_array().expect("adev").iter().filter_map(Value::as_f64).collect();
        assert_eq!(theirs.len(), axis.len());
        for (i, (ours, theirs)) in axis.iter().zip(&theirs).enumerate() {
            assert!(
                (ours - theirs).abs() <= 1e-9 * theirs,
                "{}: axis {j}, τ = {} s: kestrel {ours} against allantools {theirs}",
                data.display(),
                taus[i]
            );
        }
    }
    taus.len()
}

#[test]
fn noise_model_agrees_with_allantools_on_the_still_starts_of_real_recordings() {
    let dir = scratch_dir("noise_real");
    // The still starts (found by the per-second gyro deviation): fusion's first 12.5 s
    // (100 Hz, uneven stamps), the MPU-9150's first 7 s before it is first turned.
    let mut runs = Vec::new();
    for (name, rel, until_s, points) in
        [("fusion", "fusion/sensor_data_si.csv", 12.5, 19), ("mpu9150", "mpu9150_multipos/imu0.csv", 7.0, 16)]
    {
        let rows = read_rows(rel, until_s);
        let data = dir.join(format!("{name}.csv"));
        write_csv(&data, &rows);
        let (out, curve) = (dir.join(format!("{name}.toml")), dir.join(format!("{name}-curve.csv")));
        let printed = noise(&[
            "--csv".as_ref(),
            data.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
            "--curve".as_ref(),
            curve.as_os_str(),
        ]);
        assert_eq!(assert_agrees_with_allantools(&data, &curve), points, "{name}: τ from 0.01 s to n/9 samples");
        let calibration = Calibration::from_toml(&std::fs::read_to_string(&out).expect("toml")).expect("parses");
        assert_eq!(calibration.accel, Calibration::identity().accel, "{name}: a new file has only the noise");
        let png = std::fs::read(dir.join(format!("{name}-allan.png"))).expect("the figure beside --out");
        assert!(png.starts_with(b"\x89PNG\r\n\x1a\n") && png.len() > 10_000, "{name}: a PNG");
        // Seconds of data: the bias instability and random walk are not reached, and said why.
        assert!(printed.contains("not reached (the curve still falls at the longest τ"), "{name}: {printed}");
        let model = calibration.noise.expect("[noise]");
        assert_eq!((model.gyro_random_walk_rad_s2_sqrt_hz, model.accel_bias_instability_m_s2), (None, None), "{name}");
        runs.push((model, printed));
    }
    // fusion lies still: white noise on every axis.
    let (fusion, _) = &runs[0];
    let n = fusion.gyro_white_rad_s_sqrt_hz.expect("gyro N");
    assert!(n.iter().all(|v| (1e-4..1e-3).contains(v)), "{n:?}");
    assert!(fusion.accel_white_m_s2_sqrt_hz.is_some());
    // The MPU-9150's gyro x and z rise to 0.06 s and then fall more steeply than −½, never at
    // −½: no gyro N, and the printout says so.
    let (mpu, printed) = &runs[1];
    assert_eq!(mpu.gyro_white_rad_s_sqrt_hz, None);
    assert!(printed.contains("gyro x N: not reached (the curve never falls at −½"), "{printed}");
    assert!(mpu.accel_white_m_s2_sqrt_hz.is_some());
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn noise_model_of_a_recording_is_the_one_of_its_csv() {
    let dir = scratch_dir("noise_recording");
    let rows = read_rows("fusion/sensor_data_si.csv", 12.5);
    let csv = dir.join("still.csv");
    write_csv(&csv, &rows);
    let mcap = dir.join("still.mcap");
    let mut w = RecordingWriter::new(&mcap, WriterOptions::default()).expect("create");
    for (i, r) in rows.iter().enumerate() {
        // Stamps after a boot-time offset, as a live recording has them.
        let stamp_ns = 5_000_000_000 + (r[0] * 1e9).round() as u64;
        let s = ImuSample::new(stamp_ns, i as u64, [r[1], r[2], r[3]], [r[4], r[5], r[6]]);
        w.write_sample(kestrel_types::IMU_RAW, &s).expect("imu");
    }
    w.finish().expect("finish");
    let (from_csv, from_mcap) = (dir.join("csv-curve.csv"), dir.join("mcap-curve.csv"));
    let printed = noise(&["--csv".as_ref(), csv.as_os_str(), "--curve".as_ref(), from_csv.as_os_str()]);
    // Without --out the [noise] section alone is printed, and no figure is drawn.
    let section: toml::Table = toml::from_str(&printed).expect("stdout is the TOML alone");
    assert!(section["noise"].get("gyro_white_rad_s_sqrt_hz").is_some(), "{printed}");
    noise(&["--recording".as_ref(), mcap.as_os_str(), "--curve".as_ref(), from_mcap.as_os_str()]);
    let (a, b) = (read_curve(&from_csv), read_curve(&from_mcap));
    assert_eq!(a.0.len(), b.0.len());
    for (x, y) in a.1.iter().flatten().zip(b.1.iter().flatten()) {
        assert!((x - y).abs() <= 1e-9 * x, "{x} against {y}");
    }
    assert!(
        std::fs::read_dir(&dir).expect("dir").all(|e| !e.expect("entry").path().to_string_lossy().ends_with(".png"))
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// White noise of density `n` plus a random walk of `k` per axis (seeded).
fn simulated(samples: usize, rate_hz: f64, axes: [(f64, f64); 6]) -> Rows {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let mut normal = move || -> f64 { StandardNormal.sample(&mut rng) };
    let tau0 = 1.0 / rate_hz;
    let mut bias = [0.0f64; 6];
    (0..samples)
        .map(|i| {
            let mut r = [i as f64 * tau0, 0.0, 0.0, 0.0, 0.0, 0.0, 9.81];
            for j in 0..6 {
                let (n, k) = axes[j];
                bias[j] += k * tau0.sqrt() * normal();
                r[j + 1] += bias[j] + n * rate_hz.sqrt() * normal();
            }
            r
        })
        .collect()
}

#[test]
fn noise_model_of_simulated_noise_agrees_with_allantools_and_recovers_its_densities() {
    let dir = scratch_dir("noise_sim");
    let axes = [(1e-3, 3e-3), (2e-3, 5e-3), (5e-4, 2e-3), (2e-2, 6e-2), (1e-2, 3e-2), (3e-2, 1e-1)];
    // 4000 s at 100 Hz.
    let data = dir.join("sim.csv");
    write_csv(&data, &simulated(400_000, 100.0, axes));
    // A calibration made before, with an old noise model: its sections stay, [noise] is new.
    let out = dir.join("imu.toml");
    let mut before = Calibration::identity();
    before.accel.scale = [1.01, 0.99, 1.002];
    before.gyro.bias = [0.01, -0.02, 0.003];
    let old_noise =
        "[noise]\ngyro_white_rad_s_sqrt_hz = [1.0, 1.0, 1.0]\naccel_random_walk_m_s3_sqrt_hz = [2.0, 2.0, 2.0]\n";
    std::fs::write(&out, format!("{}{old_noise}", before.to_toml())).expect("write");
    let curve = dir.join("curve.csv");
    noise(&[
        "--csv".as_ref(),
        data.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--curve".as_ref(),
        curve.as_os_str(),
    ]);
    assert_agrees_with_allantools(&data, &curve);

    let after = Calibration::from_toml(&std::fs::read_to_string(&out).expect("toml")).expect("parses");
    assert_eq!((after.accel.clone(), after.gyro.clone()), (before.accel, before.gyro), "the calibration is kept");
    let model = after.noise.expect("[noise]");
    let n: Vec<f64> = [model.gyro_white_rad_s_sqrt_hz, model.accel_white_m_s2_sqrt_hz]
        .iter()
        .flat_map(|v| v.expect("N on every axis"))
        .collect();
    let k: Vec<f64> = [model.gyro_random_walk_rad_s2_sqrt_hz, model.accel_random_walk_m_s3_sqrt_hz]
        .iter()
        .flat_map(|v| v.expect("K on every axis"))
        .collect();
    for (j, (n_true, k_true)) in axes.iter().enumerate() {
        assert!((n[j] / n_true - 1.0).abs() < 0.02, "axis {j}: N {} against {n_true}", n[j]);
        assert!((k[j] / k_true - 1.0).abs() < 0.1, "axis {j}: K {} against {k_true}", k[j]);
    }
    assert!(model.gyro_bias_instability_rad_s.is_some(), "the minimum where the two lines cross");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn noise_model_refuses_a_non_finite_sample_and_names_its_line() {
    let dir = scratch_dir("noise_nan");
    let mut rows = read_rows("fusion/sensor_data_si.csv", 5.0);
    rows[40][5] = f64::NAN;
    let data: PathBuf = dir.join("nan.csv");
    write_csv(&data, &rows);
    let out = dir.join("imu.toml");
    let (status, _, err) =
        run(Command::new(bin("kestrel")).args(["calibrate", "--noise", "--csv"]).arg(&data).arg("--out").arg(&out));
    assert!(!status.success());
    assert!(err.contains("nan.csv:42: a value is not a finite number"), "{err}");
    assert!(!out.exists(), "nothing written");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn calibrate_then_noise_then_calibrate_again_keeps_both_in_one_file() {
    let dir = scratch_dir("noise_merge");
    let poses = data_dir().join("mpu9150_multipos/imu0.csv");
    let out = dir.join("imu.toml");
    let calibrate = |out: &Path| {
        let (status, _, err) = run(Command::new(bin("kestrel"))
            .args(["calibrate", "--init-static", "5", "--csv"])
            .arg(&poses)
            .arg("--out")
            .arg(out));
        assert!(status.success(), "{err}");
    };
    calibrate(&out);
    let first = Calibration::from_toml(&std::fs::read_to_string(&out).expect("toml")).expect("parses");
    assert_eq!(first.noise, None);
    let still = dir.join("still.csv");
    write_csv(&still, &read_rows("fusion/sensor_data_si.csv", 12.5));
    noise(&["--csv".as_ref(), still.as_os_str(), "--out".as_ref(), out.as_os_str()]);
    let with_noise = Calibration::from_toml(&std::fs::read_to_string(&out).expect("toml")).expect("parses");
    assert_eq!((&with_noise.accel, &with_noise.gyro, &with_noise.fit), (&first.accel, &first.gyro, &first.fit));
    assert!(with_noise.noise.as_ref().is_some_and(|n| n.gyro_white_rad_s_sqrt_hz.is_some()));
    calibrate(&out);
    let again = Calibration::from_toml(&std::fs::read_to_string(&out).expect("toml")).expect("parses");
    assert_eq!(again.noise, with_noise.noise, "the noise model stays with the IMU's calibration");
    assert_eq!(again.accel, first.accel);
    let _ = std::fs::remove_dir_all(dir);
}
