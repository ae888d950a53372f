//! Calibration of a real IMU against its published calibration: an InvenSense MPU-9150
//! rotated by hand between about 22 static poses (`mpu9150_multipos`, 100 Hz, SI units), whose
//! scale errors and biases Mikov et al. (ICINS 2020) publish for this very unit.

use kestrel_method::calibration::{CalibrationInput, CalibrationSettings, calibrate};
use nalgebra::Vector3;

use crate::data;

/// `sensor,param → value` of the published calibration.
fn reference(sensor: &str, param: &str) -> f64 {
    let path = data::path("mpu9150_multipos/reference_imu0.csv");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| l.split(',').collect::<Vec<_>>())
        .find(|f| f.len() == 3 && f[0] == sensor && f[1] == param)
        .and_then(|f| f[2].trim().parse().ok())
        .unwrap_or_else(|| panic!("{sensor},{param} in {}", path.display()))
}

#[test]
fn mpu9150_matches_its_published_calibration() {
    let rows = data::numeric_rows("mpu9150_multipos/imu0.csv");
    let t: Vec<f64> = rows.iter().map(|r| r[0]).collect();
    let gyro: Vec<Vector3<f64>> = rows.iter().map(|r| Vector3::new(r[1], r[2], r[3])).collect();
    let accel: Vec<Vector3<f64>> = rows.iter().map(|r| Vector3::new(r[4], r[5], r[6])).collect();
    // The still start lasts about 5 s (as `kestrel calibrate --init-static 5` in the README).
    let settings = CalibrationSettings { init_static_s: 5.0, ..CalibrationSettings::default() };
    let report = calibrate(CalibrationInput { accel_t_s: &t, accel: &accel, gyro_t_s: &t, gyro: &gyro }, &settings)
        .expect("calibrates");
    let c = &report.calibration;
    eprintln!(
        "MPU-9150: |a| after {:.4} ± {:.4} m/s², accel bias {:?} (published 0.103, 0.097, 0.344), scale errors {:?} % (published 0.363, 0.315, 0.647), gyro bias {:?} deg/s",
        report.accel_norm_after[0],
        report.accel_norm_after[1],
        c.accel.bias,
        c.accel.scale.map(|k| (1.0 / k - 1.0) * 100.0),
        c.gyro.bias.map(f64::to_degrees),
    );
    for (i, axis) in ["x", "y", "z"].into_iter().enumerate() {
        let bias = reference("acc", &format!("b_{axis}"));
        assert!((c.accel.bias[i] - bias).abs() < 0.01, "accel bias {axis}: {} vs {bias}", c.accel.bias[i]);
        let scale_pct = (1.0 / c.accel.scale[i] - 1.0) * 100.0;
        let published = reference("acc", &format!("s_{axis}_pct"));
        assert!((scale_pct - published).abs() < 0.05, "accel scale error {axis}: {scale_pct:.3} % vs {published} %");
    }
    for (i, axis) in ["x", "y", "z"].into_iter().enumerate() {
        // kestrel's gyro bias is the still start's mean; the published one comes out of the
        // authors' whole fit, 0.02–0.11 °/s away.
        let (bias, published) = (c.gyro.bias[i].to_degrees(), reference("gyr", &format!("b_{axis}")));
        assert!((bias - published).abs() < 0.15, "gyro bias {axis}: {bias:.3} vs {published} °/s");
    }
    assert!((report.accel_norm_after[0] - 9.80665).abs() < 0.01, "{:?}", report.accel_norm_after);
    assert!(report.accel_norm_after[1] < 0.1, "{:?}", report.accel_norm_after);
}
