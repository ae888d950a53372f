//! Calibration recovers a known IMU: a synthetic multi-pose sequence (an initial still
//! period, then the sensor turned into many orientations and held a few seconds in each),
//! generated from known misalignment, scale and bias, in SI units and in raw counts.

use kestrel_method::calibration::{
    CalibrationError, CalibrationInput, CalibrationSettings, accel_misalignment, calibrate, gyro_misalignment,
};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

const G: f64 = 9.80665;
const RATE_HZ: f64 = 100.0;

/// A deterministic normal-ish noise source (sum of 4 uniforms from an LCG), unit variance.
struct Noise(u64);

impl Noise {
    fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        (0..4).map(|_| self.uniform()).sum::<f64>().mul_add(1.0, -2.0) * 3f64.sqrt()
    }
    fn vector(&mut self, sigma: f64) -> Vector3<f64> {
        Vector3::new(self.normal(), self.normal(), self.normal()) * sigma
    }
}

/// The sensor that produced the raw readings: true value = T K (raw − b).
#[derive(Clone)]
pub struct Truth {
    pub accel_misalignment: [f64; 3],
    pub accel_scale: [f64; 3],
    pub accel_bias: [f64; 3],
    pub gyro_misalignment: [f64; 6],
    pub gyro_scale: [f64; 3],
    pub gyro_bias: [f64; 3],
}

impl Truth {
    fn accel_tk(&self) -> Matrix3<f64> {
        accel_misalignment(&self.accel_misalignment) * Matrix3::from_diagonal(&Vector3::from(self.accel_scale))
    }
    fn gyro_tk(&self) -> Matrix3<f64> {
        gyro_misalignment(&self.gyro_misalignment) * Matrix3::from_diagonal(&Vector3::from(self.gyro_scale))
    }
}

pub fn si_truth() -> Truth {
    Truth {
        accel_misalignment: [0.012, -0.008, 0.005],
        accel_scale: [1.03, 0.97, 1.015],
        accel_bias: [0.15, -0.22, 0.31],
        gyro_misalignment: [0.004, -0.006, 0.009, 0.003, -0.005, 0.007],
        gyro_scale: [1.05, 0.96, 1.02],
        gyro_bias: [0.012, -0.021, 0.006],
    }
}

/// A ±4 g accelerometer and ±1000 °/s gyro with 16-bit counts.
pub fn counts_truth() -> Truth {
    let a = G / 8192.0;
    let w = (1000.0f64).to_radians() / 32768.0;
    Truth {
        accel_misalignment: [0.012, -0.008, 0.005],
        accel_scale: [a * 1.01, a * 0.985, a * 1.02],
        accel_bias: [140.0, -95.0, 260.0],
        gyro_misalignment: [0.004, -0.006, 0.009, 0.003, -0.005, 0.007],
        gyro_scale: [w * 1.04, w * 0.97, w * 1.01],
        gyro_bias: [23.0, -41.0, 12.0],
    }
}

/// The same sensor read out as unsigned 16-bit counts, zero at 32 768, as imu_tk's own data
/// (Xsens raw ADC values) and many ADCs give them.
pub fn offset_counts_truth() -> Truth {
    let t = counts_truth();
    let offset = |b: [f64; 3]| [32768.0 + b[0], 32768.0 + b[1], 32768.0 + b[2]];
    Truth { accel_bias: offset(t.accel_bias), gyro_bias: offset(t.gyro_bias), ..t }
}

/// Orientations spread over the sphere (deterministic).
pub fn orientations(n: usize) -> Vec<UnitQuaternion<f64>> {
    let mut noise = Noise(7);
    (0..n)
        .map(|i| {
            if i == 0 {
                UnitQuaternion::identity()
            } else {
                let roll = (noise.uniform() * 2.0 - 1.0) * std::f64::consts::PI;
                let pitch = (noise.uniform() * 2.0 - 1.0) * std::f64::consts::FRAC_PI_2;
                let yaw = (noise.uniform() * 2.0 - 1.0) * std::f64::consts::PI;
                UnitQuaternion::from_euler_angles(roll, pitch, yaw)
            }
        })
        .collect()
}

pub struct Sequence {
    pub t_s: Vec<f64>,
    pub accel: Vec<Vector3<f64>>,
    pub gyro: Vec<Vector3<f64>>,
}

/// Still for `init_s`, then each orientation held `hold_s` and reached by a smooth turn of
/// `turn_s` about a body-fixed axis; noise in SI units before conversion to raw.
pub fn sequence(
    truth: &Truth,
    poses: &[UnitQuaternion<f64>],
    init_s: f64,
    accel_sigma: f64,
    gyro_sigma: f64,
) -> Sequence {
    let (hold_s, turn_s) = (3.0, 2.0);
    let dt = 1.0 / RATE_HZ;
    let accel_raw_from_true = truth.accel_tk().try_inverse().expect("invertible");
    let gyro_raw_from_true = truth.gyro_tk().try_inverse().expect("invertible");
    let mut noise = Noise(42);
    let mut out = Sequence { t_s: Vec::new(), accel: Vec::new(), gyro: Vec::new() };
    let mut t = 0.0;
    let mut emit = |t: f64, world_from_body: &UnitQuaternion<f64>, w_body: Vector3<f64>, noise: &mut Noise| {
        let f_body = world_from_body.inverse() * Vector3::new(0.0, 0.0, G) + noise.vector(accel_sigma);
        let w = w_body + noise.vector(gyro_sigma);
        out.t_s.push(t);
        out.accel.push(accel_raw_from_true * f_body + Vector3::from(truth.accel_bias));
        out.gyro.push(gyro_raw_from_true * w + Vector3::from(truth.gyro_bias));
    };
    for (i, pose) in poses.iter().enumerate() {
        let hold = if i == 0 { init_s } else { hold_s };
        for _ in 0..(hold * RATE_HZ) as usize {
            emit(t, pose, Vector3::zeros(), &mut noise);
            t += dt;
        }
        let Some(next) = poses.get(i + 1) else { break };
        let delta = pose.inverse() * next;
        let (axis, angle) = delta.axis_angle().map_or((Vector3::x(), 0.0), |(a, th)| (a.into_inner(), th));
        let steps = (turn_s * RATE_HZ) as usize;
        for k in 0..steps {
            let s = k as f64 * dt / turn_s;
            let theta = angle * (s - (2.0 * std::f64::consts::PI * s).sin() / (2.0 * std::f64::consts::PI));
            let rate = angle / turn_s * (1.0 - (2.0 * std::f64::consts::PI * s).cos());
            let q = pose * UnitQuaternion::from_scaled_axis(axis * theta);
            emit(t, &q, axis * rate, &mut noise);
            t += dt;
        }
    }
    out
}

fn run(
    seq: &Sequence,
    settings: &CalibrationSettings,
) -> Result<kestrel_method::calibration::CalibrationReport, CalibrationError> {
    calibrate(
        CalibrationInput { accel_t_s: &seq.t_s, accel: &seq.accel, gyro_t_s: &seq.t_s, gyro: &seq.gyro },
        settings,
    )
}

fn assert_recovered(truth: &Truth, report: &kestrel_method::calibration::CalibrationReport, tol: f64) {
    let c = &report.calibration;
    for i in 0..3 {
        assert!(
            (c.accel.misalignment[i] - truth.accel_misalignment[i]).abs() < tol,
            "accel misalignment {i}: {:?}",
            c.accel.misalignment
        );
        assert!((c.accel.scale[i] / truth.accel_scale[i] - 1.0).abs() < tol, "accel scale {i}: {:?}", c.accel.scale);
        // Bias in output units (m/s²), relative to g.
        let bias_error = (c.accel.bias[i] - truth.accel_bias[i]) * truth.accel_scale[i];
        assert!(bias_error.abs() < tol * G, "accel bias {i}: {:?}", c.accel.bias);
        assert!((c.gyro.scale[i] / truth.gyro_scale[i] - 1.0).abs() < tol, "gyro scale {i}: {:?}", c.gyro.scale);
        let gyro_bias_error = (c.gyro.bias[i] - truth.gyro_bias[i]) * truth.gyro_scale[i];
        assert!(gyro_bias_error.abs() < tol, "gyro bias {i}: {:?}", c.gyro.bias);
    }
    for i in 0..6 {
        assert!(
            (c.gyro.misalignment[i] - truth.gyro_misalignment[i]).abs() < tol,
            "gyro misalignment {i}: {:?}",
            c.gyro.misalignment
        );
    }
}

#[test]
fn recovers_a_known_imu_in_si_units_to_1e_4() {
    let truth = si_truth();
    let seq = sequence(&truth, &orientations(30), 30.0, 0.002, 0.0002);
    let report = run(&seq, &CalibrationSettings::default()).expect("calibrates");
    eprintln!(
        "SI: {} static intervals ({} distinct), k = {}, |a| {:.3} ± {:.4} -> {:.4} ± {:.4} m/s², gyro rms {:.2e}",
        report.static_intervals,
        report.distinct_orientations,
        report.threshold_multiplier,
        report.accel_norm_before[0],
        report.accel_norm_before[1],
        report.accel_norm_after[0],
        report.accel_norm_after[1],
        report.gyro_rms
    );
    assert_eq!(report.static_intervals, 30);
    assert_recovered(&truth, &report, 1e-4);
}

#[test]
fn recovers_a_known_imu_from_raw_counts_to_1e_4() {
    let truth = counts_truth();
    let seq = sequence(&truth, &orientations(30), 30.0, 0.002, 0.0002);
    let settings =
        CalibrationSettings { gyro_scale_guess: (1000.0f64).to_radians() / 32768.0, ..CalibrationSettings::default() };
    let report = run(&seq, &settings).expect("calibrates");
    assert_recovered(&truth, &report, 1e-4);
    // And the TOML carries it.
    let text = report.calibration.to_toml();
    let back = kestrel_method::Calibration::from_toml(&text).expect("parses");
    assert_eq!(back, report.calibration);
}

#[test]
fn recovers_a_known_imu_from_offset_counts_to_1e_4() {
    // Regression: every static mean lies near (32768, 32768, 32768), so their raw directions
    // were all one orientation ("only 1 distinct static orientations found").
    let truth = offset_counts_truth();
    let seq = sequence(&truth, &orientations(30), 30.0, 0.002, 0.0002);
    let settings =
        CalibrationSettings { gyro_scale_guess: (1000.0f64).to_radians() / 32768.0, ..CalibrationSettings::default() };
    let report = run(&seq, &settings).expect("calibrates");
    assert_recovered(&truth, &report, 1e-4);
}

#[test]
fn gives_paper_like_figures_for_a_noisy_low_cost_imu() {
    // Scale errors of a few per cent and 0.017 m/s² of noise, as the paper's Phidgets.
    let truth = si_truth();
    let seq = sequence(&truth, &orientations(30), 30.0, 0.017, 0.002);
    let report = run(&seq, &CalibrationSettings::default()).expect("calibrates");
    eprintln!(
        "paper-like: |a| {:.3} ± {:.3} -> {:.3} ± {:.3} m/s² over {} static intervals (paper: 9.846 ± 0.509 -> 9.808 ± 0.017)",
        report.accel_norm_before[0],
        report.accel_norm_before[1],
        report.accel_norm_after[0],
        report.accel_norm_after[1],
        report.static_intervals
    );
    assert!(report.accel_norm_before[1] > 0.1);
    assert!((report.accel_norm_after[0] - G).abs() < 0.01);
    assert!(report.accel_norm_after[1] < 0.03);
}

#[test]
fn too_few_orientations_is_a_clear_error() {
    let seq = sequence(&si_truth(), &orientations(7), 30.0, 0.002, 0.0002);
    let err = run(&seq, &CalibrationSettings::default()).expect_err("7 orientations");
    assert_eq!(err, CalibrationError::TooFewOrientations { found: 7, needed: 9 });
    assert!(err.to_string().contains("only 7 distinct static orientations"), "{err}");
}

#[test]
fn turning_about_gravity_only_does_not_count_as_new_orientations() {
    // 20 poses, all level, only the heading changes: one gravity direction.
    let poses: Vec<_> = (0..20).map(|i| UnitQuaternion::from_euler_angles(0.0, 0.0, i as f64 * 0.3)).collect();
    let seq = sequence(&si_truth(), &poses, 30.0, 0.002, 0.0002);
    let err = run(&seq, &CalibrationSettings::default()).expect_err("one direction");
    assert!(matches!(err, CalibrationError::TooFewOrientations { found: 1, .. }), "{err:?}");
}

#[test]
fn a_nan_time_or_reading_is_named_not_taken_for_time_going_backwards() {
    // Regression: a NaN stamp was reported as "time goes backwards", a NaN reading was used.
    let mut seq = sequence(&si_truth(), &orientations(12), 30.0, 0.002, 0.0002);
    seq.accel[500].y = f64::NAN;
    let err = run(&seq, &CalibrationSettings::default()).expect_err("nan reading");
    assert_eq!(err, CalibrationError::NotFinite { what: "accelerometer", index: 500 });
    let mut seq = sequence(&si_truth(), &orientations(12), 30.0, 0.002, 0.0002);
    seq.t_s[700] = f64::NAN;
    let err = run(&seq, &CalibrationSettings::default()).expect_err("nan time");
    assert_eq!(err, CalibrationError::NotFinite { what: "accelerometer", index: 700 });
    assert!(err.to_string().contains("not a finite number"), "{err}");
}
