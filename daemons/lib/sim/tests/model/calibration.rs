//! The static-poses scenario is what imu_tk-style calibration needs: `kestrel-method`'s
//! calibration on it recovers the device's true calibration.

use kestrel_method::calibration::{CalibrationInput, CalibrationSettings, calibrate};
use kestrel_sim::{Scenario, ScenarioName, SimConfig, Simulation};
use nalgebra::Vector3;

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

#[test]
fn calibration_on_static_poses_recovers_the_true_calibration() {
    let sim = Simulation::new(
        Scenario::new(ScenarioName::StaticPoses),
        SimConfig { seed: 3, device: 1, ..SimConfig::default() },
    );
    let samples: Vec<_> = sim.imu().collect();
    let t: Vec<f64> = samples.iter().map(|s| s.stamp_ns as f64 * 1e-9).collect();
    let accel: Vec<Vector3<f64>> = samples.iter().map(|s| Vector3::from(s.accel_m_s2)).collect();
    let gyro: Vec<Vector3<f64>> = samples.iter().map(|s| Vector3::from(s.gyro_rad_s)).collect();
    let input = CalibrationInput { accel_t_s: &t, accel: &accel, gyro_t_s: &t, gyro: &gyro };
    let report = calibrate(input, &CalibrationSettings::default()).expect("calibration");
    let (found, truth) = (&report.calibration, sim.truth_calibration());
    let figures = [
        ("accel misalignment (rad)", max_abs_diff(&found.accel.misalignment, &truth.accel.misalignment), 5e-4),
        ("accel scale", max_abs_diff(&found.accel.scale, &truth.accel.scale), 2e-4),
        ("accel bias (m/s²)", max_abs_diff(&found.accel.bias, &truth.accel.bias), 3e-3),
        ("gyro misalignment (rad)", max_abs_diff(&found.gyro.misalignment, &truth.gyro.misalignment), 1e-3),
        ("gyro scale", max_abs_diff(&found.gyro.scale, &truth.gyro.scale), 1e-3),
        ("gyro bias (rad/s)", max_abs_diff(&found.gyro.bias, &truth.gyro.bias), 1e-4),
    ];
    eprintln!(
        "{} static intervals, {} orientations; |a| {:.3} ± {:.3} before, {:.4} ± {:.4} m/s² after",
        report.static_intervals,
        report.distinct_orientations,
        report.accel_norm_before[0],
        report.accel_norm_before[1],
        report.accel_norm_after[0],
        report.accel_norm_after[1]
    );
    for (name, error, limit) in figures {
        eprintln!("  {name}: largest error {error:.2e} (limit {limit:.0e})");
    }
    for (name, error, limit) in figures {
        assert!(error < limit, "{name}: {error} ≥ {limit}");
    }
    assert!(report.distinct_orientations >= 20);
}
