//! The accelerometer fit of Tedaldi et al.: the 9 parameters `[yz, zy, zx, sx, sy, sz, bx,
//! by, bz]` that make the calibrated specific force of every static sample as long as
//! gravity, `min Σ (g − ‖T K (â − b)‖)²`.

use nalgebra::{DVector, Matrix3, Vector3};

use super::lm::{self, LmOptions};
use super::model::{AccelCalibration, accel_misalignment};

/// Initial guess from the data. Per axis, the largest and smallest static mean are `+g`
/// and `−g`, so scale = 2g / (max − min) and bias = (max + min) / 2, when every axis
/// clearly pointed both ways (span above the mean norm: true for readings centred near zero,
/// SI units or signed counts). Otherwise the readings may sit on an offset (unsigned ADC
/// counts centred at 32 768, where every mean is far longer than any span): then the
/// centre and semi-axes of an axis-aligned ellipsoid through the means give bias and scale.
/// An axis that cannot be told falls back to scale = g / mean norm and bias = 0.
pub fn initial_guess(static_means: &[Vector3<f64>], gravity: f64) -> AccelCalibration {
    let mean_norm = static_means.iter().map(|m| m.norm()).sum::<f64>() / static_means.len().max(1) as f64;
    let mut scale = [1.0; 3];
    let mut bias = [0.0; 3];
    let mut both_ways = true;
    for axis in 0..3 {
        let (lo, hi) = static_means
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), m| (lo.min(m[axis]), hi.max(m[axis])));
        let span = hi - lo;
        if span.is_finite() && span > mean_norm {
            scale[axis] = 2.0 * gravity / span;
            bias[axis] = 0.5 * (hi + lo);
        } else {
            both_ways = false;
            if mean_norm > 0.0 {
                scale[axis] = gravity / mean_norm;
            }
        }
    }
    if !both_ways && let Some((centre, semi_axes)) = ellipsoid(static_means) {
        for axis in 0..3 {
            scale[axis] = gravity / semi_axes[axis];
            bias[axis] = centre[axis];
        }
    }
    AccelCalibration { misalignment: [0.0; 3], scale, bias }
}

/// The axis-aligned ellipsoid `Σ aᵢ (xᵢ − cᵢ)² = 1` nearest to `points` in least squares:
/// its centre and semi-axes, or `None` when the points do not determine one (fewer than
/// six, or all near a plane). The points are centred and scaled first, so readings near
/// 32 768 counts stay well conditioned.
fn ellipsoid(points: &[Vector3<f64>]) -> Option<(Vector3<f64>, Vector3<f64>)> {
    if points.len() < 6 {
        return None;
    }
    let n = points.len() as f64;
    let mu = points.iter().sum::<Vector3<f64>>() / n;
    let spread = (points.iter().map(|p| (p - mu).norm_squared()).sum::<f64>() / n).sqrt();
    if !(spread.is_finite() && spread > 0.0) {
        return None;
    }
    // a·u² + b·u = 1 in the normalised coordinates u = (x − μ) / spread.
    let rows: Vec<[f64; 6]> = points
        .iter()
        .map(|p| {
            let u = (p - mu) / spread;
            [u.x * u.x, u.y * u.y, u.z * u.z, u.x, u.y, u.z]
        })
        .collect();
    let a = nalgebra::DMatrix::from_fn(rows.len(), 6, |i, j| rows[i][j]);
    let ones = DVector::from_element(rows.len(), 1.0);
    let p = a.svd(true, true).solve(&ones, 1e-12).ok()?;
    let quad = Vector3::new(p[0], p[1], p[2]);
    if quad.iter().any(|q| !(q.is_finite() && *q > 0.0)) {
        return None;
    }
    let c = Vector3::new(-p[3] / (2.0 * p[0]), -p[4] / (2.0 * p[1]), -p[5] / (2.0 * p[2]));
    let r = 1.0 + (0..3).map(|i| quad[i] * c[i] * c[i]).sum::<f64>();
    if !(r.is_finite() && r > 0.0) {
        return None;
    }
    let semi = Vector3::new((r / quad.x).sqrt(), (r / quad.y).sqrt(), (r / quad.z).sqrt()) * spread;
    Some((mu + c * spread, semi))
}

/// A static mean through the guess, as a direction: what tells orientations apart, whatever
/// offset the raw readings sit on.
pub fn guessed_direction(guess: &AccelCalibration, raw_mean: &Vector3<f64>) -> Vector3<f64> {
    let v = Vector3::from_fn(|i, _| guess.scale[i] * (raw_mean[i] - guess.bias[i]));
    v.normalize()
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
    // Solved for the bias's correction around the guess: readings on a large offset (counts
    // near 32 768) would otherwise put parameters of 10⁻³ and 10⁴ side by side.
    let offset = Vector3::from(guess.bias);
    let centred: Vec<Vector3<f64>> = samples.iter().map(|a| a - offset).collect();
    let x0 = DVector::from_iterator(9, guess.misalignment.iter().chain(guess.scale.iter()).copied().chain([0.0; 3]));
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
        centred.len(),
        |p, r| {
            let (tk, b) = unpack(p);
            for (ri, a) in r.iter_mut().zip(&centred) {
                *ri = gravity - (tk * (a - b)).norm();
            }
        },
        LmOptions::default(),
    );
    let p = &result.params;
    let calibration = AccelCalibration {
        misalignment: [p[0], p[1], p[2]],
        scale: [p[3], p[4], p[5]],
        bias: [offset.x + p[6], offset.y + p[7], offset.z + p[8]],
    };
    let rms_m_s2 = (2.0 * result.cost / samples.len().max(1) as f64).sqrt();
    AccelFit { calibration, rms_m_s2 }
}
