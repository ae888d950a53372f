//! The IMU reads what the trajectory implies: integrating an ideal IMU recovers the
//! trajectory, and at rest it reads gravity through its own errors plus its biases.

use kestrel_sim::imu::{ImuDevice, ImuParams, STANDARD_GRAVITY_M_S2};
use kestrel_sim::{Scenario, ScenarioName, SimConfig, Simulation};
use nalgebra::{UnitQuaternion, Vector3};

/// Strapdown integration of the IMU samples from the true initial state; returns the
/// largest position and orientation error against the truth at the sample times.
fn integrate_and_compare(scenario: ScenarioName, rate_hz: f64) -> (f64, f64, f64) {
    let config = SimConfig { imu: ImuParams::ideal(rate_hz), ..SimConfig::default() };
    let sim = Simulation::with_device(Scenario::new(scenario), config, ImuDevice::ideal());
    let motion = sim.scenario().motion.clone();
    let g = Vector3::new(0.0, 0.0, -STANDARD_GRAVITY_M_S2);
    let start = motion.state(0.0);
    let (mut p, mut v, mut q) = (start.position_m, start.velocity_m_s, start.world_from_body);
    let dt = 1.0 / rate_hz;
    let mut last: Option<(Vector3<f64>, Vector3<f64>)> = None;
    let (mut max_pos, mut max_angle) = (0.0f64, 0.0f64);
    for (k, s) in sim.imu().enumerate() {
        let w = Vector3::from(s.gyro_rad_s);
        let f = Vector3::from(s.accel_m_s2);
        if let Some((w0, f0)) = last {
            let a0 = q * f0 + g;
            // Rotation over the step: mean rate plus the coning term of a rate changing
            // linearly (second order in dt).
            let rot = (w0 + w) * 0.5 * dt + w0.cross(&w) * dt * dt / 12.0;
            q *= UnitQuaternion::from_scaled_axis(rot);
            let a1 = q * f + g;
            p += v * dt + (a0 / 3.0 + a1 / 6.0) * dt * dt;
            v += (a0 + a1) * 0.5 * dt;
        }
        last = Some((w, f));
        let truth = motion.state(k as f64 * dt);
        max_pos = max_pos.max((p - truth.position_m).norm());
        max_angle = max_angle.max(q.angle_to(&truth.world_from_body));
    }
    let end = motion.state(motion.duration_s());
    (max_pos, max_angle.to_degrees(), (p - end.position_m).norm())
}

#[test]
fn integrating_the_ideal_imu_recovers_the_corridor_walk() {
    // At 1 kHz the integration's own error is far below what a wrong model gives (a specific
    // force in the wrong frame, a missing gravity term, or a velocity that jumps — as a
    // sideways sway on a path whose curvature jumps did — are off by decimetres to metres).
    let (max_pos, max_deg, end) = integrate_and_compare(ScenarioName::Corridor, 1000.0);
    eprintln!("corridor at 1 kHz: max position error {max_pos:.2e} m, max angle error {max_deg:.2e}°, end {end:.2e} m");
    assert!(max_pos < 0.01, "{max_pos} m");
    assert!(max_deg < 0.01, "{max_deg}°");
    // And what is left is the integrator's: it shrinks with the square of the step.
    let (finer, _, _) = integrate_and_compare(ScenarioName::Corridor, 2000.0);
    eprintln!("corridor at 2 kHz: max position error {finer:.2e} m");
    assert!(finer < 0.35 * max_pos, "{finer} vs {max_pos}: an error that does not shrink is the model's");
}

#[test]
fn integrating_the_ideal_imu_at_250_hz_stays_close() {
    let (max_pos, max_deg, end) = integrate_and_compare(ScenarioName::Loop, 250.0);
    eprintln!("loop at 250 Hz: max position error {max_pos:.2e} m, max angle error {max_deg:.2e}°, end {end:.2e} m");
    // The integrator's own error at 250 Hz over the 90 s loop (16× the 1 kHz one).
    assert!(max_pos < 0.25, "{max_pos} m");
    assert!(max_deg < 0.01, "{max_deg}°");
}

#[test]
fn integrating_the_ideal_imu_recovers_the_static_poses() {
    let (max_pos, max_deg, _) = integrate_and_compare(ScenarioName::StaticPoses, 1000.0);
    eprintln!("static poses at 1 kHz: max position error {max_pos:.2e} m, max angle error {max_deg:.2e}°");
    assert!(max_pos < 0.01 && max_deg < 0.01, "{max_pos} m, {max_deg}°");
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    (m, (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n).sqrt())
}

#[test]
fn at_rest_the_imu_reads_gravity_through_its_errors_plus_its_biases() {
    let sim = Simulation::new(Scenario::new(ScenarioName::StaticPoses), SimConfig::default());
    let device = sim.device().clone();
    let bias_a = Vector3::from(device.calibration().accel.bias);
    let bias_g = Vector3::from(device.calibration().gyro.bias);
    assert!(bias_a.norm() > 0.01 && bias_g.norm() > 1e-3, "device 1 has biases to find");
    let samples: Vec<_> = sim.imu().collect();
    let model = device.calibration().model();
    let params = &sim.config().imu;
    for [a, b] in sim.scenario().motion.still_intervals() {
        let held: Vec<_> = samples
            .iter()
            .filter(|s| (s.stamp_ns as f64 - 1e9) * 1e-9 > a && (s.stamp_ns as f64 - 1e9) * 1e-9 < b)
            .collect();
        let up_in_body = sim.scenario().motion.state(0.5 * (a + b)).world_from_body.inverse()
            * Vector3::new(0.0, 0.0, STANDARD_GRAVITY_M_S2);
        let expected = device.raw_accel(&up_in_body);
        for k in 0..3 {
            let (m, sd) = mean_std(&held.iter().map(|s| s.accel_m_s2[k]).collect::<Vec<_>>());
            // Mean: white noise over ~1000 samples plus the slow bias walk: well below 2 mm/s².
            assert!((m - expected[k]).abs() < 2e-3, "hold [{a}, {b}] axis {k}: {m} vs {}", expected[k]);
            // Spread: the data sheet's 280 µg (plus the 76.3 µg quantisation step).
            assert!((sd / params.accel.noise[k] - 1.0).abs() < 0.15, "axis {k}: σ {sd}");
            let (mg, sdg) = mean_std(&held.iter().map(|s| s.gyro_rad_s[k]).collect::<Vec<_>>());
            assert!((mg - bias_g[k]).abs() < 2e-4, "gyro axis {k}: {mg} vs bias {}", bias_g[k]);
            assert!((sdg / params.gyro.noise[k] - 1.0).abs() < 0.15, "gyro axis {k}: σ {sdg}");
        }
        // Through the true calibration the reading is gravity, whatever the orientation.
        let mean: Vector3<f64> =
            held.iter().map(|s| Vector3::from(s.accel_m_s2)).sum::<Vector3<f64>>() / held.len() as f64;
        assert!((model.accel(&mean).norm() - STANDARD_GRAVITY_M_S2).abs() < 2e-3);
    }
}

#[test]
fn the_uncalibrated_device_misreads_gravity_as_the_paper_s_did() {
    // Over 24 orientations the raw |a| of device 1 spreads by a few tenths of m/s² (the
    // paper's uncalibrated Phidgets: 9.846 ± 0.509 m/s²).
    let sim = Simulation::new(Scenario::new(ScenarioName::StaticPoses), SimConfig::default());
    let device = sim.device();
    let norms: Vec<f64> = sim
        .scenario()
        .motion
        .still_intervals()
        .iter()
        .map(|[a, b]| {
            let up = sim.scenario().motion.state(0.5 * (a + b)).world_from_body.inverse()
                * Vector3::new(0.0, 0.0, STANDARD_GRAVITY_M_S2);
            device.raw_accel(&up).norm()
        })
        .collect();
    let (m, sd) = mean_std(&norms);
    eprintln!("device 1 uncalibrated |a| = {m:.3} ± {sd:.3} m/s²");
    assert!(sd > 0.03 && sd < 1.0, "{sd}");
}

#[test]
fn devices_differ_and_are_independent_of_the_seed() {
    let scenario = Scenario::new(ScenarioName::StaticPoses);
    let a = Simulation::new(scenario.clone(), SimConfig { seed: 1, device: 1, ..SimConfig::default() });
    let b = Simulation::new(scenario.clone(), SimConfig { seed: 2, device: 1, ..SimConfig::default() });
    let c = Simulation::new(scenario, SimConfig { seed: 1, device: 2, ..SimConfig::default() });
    assert_eq!(a.truth_calibration(), b.truth_calibration());
    assert_ne!(a.truth_calibration(), c.truth_calibration());
    let first = |s: &Simulation| s.imu().next().map(|x| x.accel_m_s2);
    assert_ne!(first(&a), first(&b), "the seed changes the noise");
}
