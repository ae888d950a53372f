//! The accelerometer fit of Tedaldi et al.: the 9 parameters `[yz, zy, zx, sx, sy, sz, bx,
//! by, bz]` that make the calibrated specific force of every static sample as long as
//! gravity, `min Σ (g − ‖T K (â − b)‖)²`.

use nalgebra::{DVector, Matrix3, Vector3};

use super::lm::{self, LmOptions};
use super::model::{AccelCalibration, accel_misalignment};

/// Initial guess from the data: per axis, the largest and smallest static mean are `+g` and
/// `−g`, so scale = 2g / (max − min) and bias = (max + min) / 2. An axis that never pointed
/// both ways (span below the mean norm) falls back to scale = g / mean norm and bias = 0.
pub fn initial_guess(static_means: &[Vector3<f64>], gravity: f64) -> AccelCalibration {
    let mean_norm = static_means.iter().map(|m| m.norm()).sum::<f64>() / static_means.len().max(1) as f64;
    let mut scale = [1.0; 3];
    let mut bias = [0.0; 3];
    for axis in 0..3 {
        let (lo, hi) = static_means
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), m| (lo.min(m[axis]), hi.max(m[axis])));
        let span = hi - lo;
        if span.is_finite() && span > mean_norm {
            scale[axis] = 2.0 * gravity / span;
            bias[axis] = 0.5 * (hi + lo);
        } else if mean_norm > 0.0 {
            scale[axis] = gravity / mean_norm;
        }
    }
    AccelCalibration { misalignment: [0.0; 3], scale, bias }
}

fn unpack(p: &DVector<f64>) -> (Matrix3<f64>, Vector3<f64>) {
    let t = accel_misalignment(&[p[0], p[1], p[2]]);
    let k = Matrix3::from_diagonal(&Vector3::new(p[3], p[4], p[5]));
    (t * k, Vector3::new(p[6], p[7], p[8]))
}

/// Result of one accelerometer fit.
#[derive(Debug, Clone)]
pub struct AccelFit {
    /// The fitted parameters.
    pub calibration: AccelCalibration,
    /// Root mean square of `g − ‖a‖` over the samples, m/s².
    pub rms_m_s2: f64,
}

/// Levenberg–Marquardt from `guess` over `samples` (raw static readings).
pub fn fit(samples: &[Vector3<f64>], guess: &AccelCalibration, gravity: f64) -> AccelFit {
    let x0 = DVector::from_iterator(
        9,
        guess.misalignment.iter().chain(guess.scale.iter()).chain(guess.bias.iter()).copied(),
    );
    let typical = DVector::from_iterator(
        9,
        [1.0, 1.0, 1.0]
            .into_iter()
            .chain(guess.scale.iter().map(|s| s.abs()))
            .chain(guess.scale.iter().map(|s| 1.0 / s.abs().max(1e-300))),
    );
    let result = lm::minimize(
        x0,
        &typical,
        samples.len(),
        |p, r| {
            let (tk, b) = unpack(p);
            for (ri, a) in r.iter_mut().zip(samples) {
                *ri = gravity - (tk * (a - b)).norm();
            }
        },
        LmOptions::default(),
    );
    let p = &result.params;
    let calibration =
        AccelCalibration { misalignment: [p[0], p[1], p[2]], scale: [p[3], p[4], p[5]], bias: [p[6], p[7], p[8]] };
    let rms_m_s2 = (2.0 * result.cost / samples.len().max(1) as f64).sqrt();
    AccelFit { calibration, rms_m_s2 }
}
