//! The gyroscope fit of Tedaldi et al.: the misalignment and scale (and optionally bias)
//! that make the RK4-integrated calibrated rate between two consecutive static intervals
//! carry the first interval's gravity direction onto the second's.

use nalgebra::{DVector, Matrix3, Quaternion, UnitQuaternion, Vector3};

use super::lm::{self, LmOptions};
use super::model::{GyroCalibration, gyro_misalignment};

/// One motion between two static intervals: gravity directions before and after (unit,
/// body frame, from the calibrated accelerometer) and the gyro samples in between.
#[derive(Debug, Clone)]
pub struct Motion<'a> {
    /// Gravity direction measured in the static interval before the motion.
    pub gravity_before: Vector3<f64>,
    /// Gravity direction measured in the static interval after the motion.
    pub gravity_after: Vector3<f64>,
    /// Sample times, s.
    pub t_s: &'a [f64],
    /// Raw gyro readings at those times.
    pub raw: &'a [Vector3<f64>],
}

fn derivative(q: &Quaternion<f64>, w: &Vector3<f64>) -> Quaternion<f64> {
    q * Quaternion::new(0.0, w.x, w.y, w.z) * 0.5
}

/// `start_from_end`: the rotation from the body at the last sample to the body at the first,
/// by fourth-order Runge–Kutta on `q̇ = ½ q ⊗ ω` with the rate linear between samples.
pub fn integrate_rk4(t_s: &[f64], rate: impl Fn(usize) -> Vector3<f64>) -> UnitQuaternion<f64> {
    let mut q = Quaternion::identity();
    for k in 1..t_s.len() {
        let dt = t_s[k] - t_s[k - 1];
        if !(dt > 0.0) {
            continue;
        }
        let w0 = rate(k - 1);
        let w1 = rate(k);
        let wm = (w0 + w1) * 0.5;
        let k1 = derivative(&q, &w0);
        let k2 = derivative(&(q + k1 * (0.5 * dt)), &wm);
        let k3 = derivative(&(q + k2 * (0.5 * dt)), &wm);
        let k4 = derivative(&(q + k3 * dt), &w1);
        q += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0);
        q = q.normalize();
    }
    UnitQuaternion::new_normalize(q)
}

fn unpack(p: &DVector<f64>, fixed_bias: &Vector3<f64>) -> (Matrix3<f64>, Vector3<f64>) {
    let t = gyro_misalignment(&[p[0], p[1], p[2], p[3], p[4], p[5]]);
    let k = Matrix3::from_diagonal(&Vector3::new(p[6], p[7], p[8]));
    let b = if p.len() == 12 { Vector3::new(p[9], p[10], p[11]) } else { *fixed_bias };
    (t * k, b)
}

/// The gravity after the motion that the gyro predicts from the gravity before.
fn predicted_after(m: &Motion<'_>, tk: &Matrix3<f64>, b: &Vector3<f64>) -> Vector3<f64> {
    let start_from_end = integrate_rk4(m.t_s, |k| tk * (m.raw[k] - b));
    start_from_end.inverse() * m.gravity_before
}

/// Result of the gyro fit.
#[derive(Debug, Clone)]
pub struct GyroFit {
    /// The fitted parameters.
    pub calibration: GyroCalibration,
    /// Root mean square of the gravity-direction residual (unitless, ≈ rad).
    pub rms: f64,
}

/// Levenberg–Marquardt from unit misalignment, `scale_guess` on every axis and `bias`
/// (the mean of the initial still period); the bias is refined when `optimise_bias`.
pub fn fit(motions: &[Motion<'_>], bias: Vector3<f64>, scale_guess: f64, optimise_bias: bool) -> GyroFit {
    let n = if optimise_bias { 12 } else { 9 };
    let mut x0 = DVector::zeros(n);
    let mut typical = DVector::from_element(n, 1.0);
    for i in 6..9 {
        x0[i] = scale_guess;
        typical[i] = scale_guess.abs();
    }
    if optimise_bias {
        for i in 0..3 {
            x0[9 + i] = bias[i];
            typical[9 + i] = bias[i].abs().max(1e-3 / scale_guess.abs().max(1e-300));
        }
    }
    let result = lm::minimize(
        x0,
        &typical,
        3 * motions.len(),
        |p, r| {
            let (tk, b) = unpack(p, &bias);
            for (i, m) in motions.iter().enumerate() {
                let d = m.gravity_after - predicted_after(m, &tk, &b);
                r[3 * i] = d.x;
                r[3 * i + 1] = d.y;
                r[3 * i + 2] = d.z;
            }
        },
        LmOptions::default(),
    );
    let p = &result.params;
    let (_, b) = unpack(p, &bias);
    GyroFit {
        calibration: GyroCalibration {
            misalignment: [p[0], p[1], p[2], p[3], p[4], p[5]],
            scale: [p[6], p[7], p[8]],
            bias: [b.x, b.y, b.z],
        },
        rms: (2.0 * result.cost / (3 * motions.len()).max(1) as f64).sqrt(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rk4_integrates_a_constant_rate_exactly() {
        let t: Vec<f64> = (0..=100).map(|i| i as f64 * 0.01).collect();
        let w = Vector3::new(0.3, -0.2, 0.5);
        let q = integrate_rk4(&t, |_| w);
        let expected = UnitQuaternion::from_scaled_axis(w * 1.0);
        assert!(q.angle_to(&expected) < 1e-10, "{}", q.angle_to(&expected));
    }
}
