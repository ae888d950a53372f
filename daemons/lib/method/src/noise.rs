//! The IMU's noise model from a static recording: the overlapping Allan deviation of each
//! gyro and accelerometer axis, and the white noise, bias instability and random walk read
//! off it (IEEE Std 952), as imu_utils and allan_variance_ros report them.
//!
//! Conventions:
//! - The sample period `τ₀` is the mean period of the stamps, `(t_last − t_first) / (n − 1)`:
//!   the samples are taken as evenly spaced, and jitter or a dropout only shows in
//!   [`NoiseReport::largest_step_s`]. The Allan deviation needs even spacing, and resampling
//!   would filter the very noise being measured.
//! - Averaging times are τ = m τ₀ with ten log-spaced `m` per decade from 1 up to `n / 9`
//!   ([`allan::averaging_factors`]); the deviation is the overlapping one
//!   ([`allan::overlapping_adev`], equal to `allantools.oadev` at the same τ).
//! - The coefficients are read as [`fit`] describes: `N` at τ = 1 s on the −½ line, `B` the
//!   minimum over 0.664, `K` at τ = 3 s on the +½ line, each "not reached" with its reason
//!   when the curve does not show it.
//! - Units: `N` in unit/√Hz (rad/s/√Hz = rad/√s; m/s²/√Hz = m/s/√s), `B` in the unit,
//!   `K` in unit·√Hz (rad/s²/√Hz, m/s³/√Hz). Input in rad/s and m/s².
//!
//! [`NoiseModel`] is the `[noise]` section of the calibration TOML; the estimator keeps it
//! ([`crate::Estimator::noise_model`]) for the uncertainty it reports.

pub mod allan;
pub mod fit;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

pub use fit::{AxisFit, NotReached, Reading};

/// Fewest samples [`analyse`] takes: ten averaging times, τ₀ to 11 τ₀.
pub const MIN_SAMPLES: usize = 100;

/// A static recording: stamps and raw (uncalibrated or calibrated) readings in SI units.
#[derive(Debug, Clone, Copy)]
pub struct NoiseInput<'a> {
    /// Sample times, s.
    pub t_s: &'a [f64],
    /// Angular rate, rad/s.
    pub gyro_rad_s: &'a [Vector3<f64>],
    /// Specific force, m/s².
    pub accel_m_s2: &'a [Vector3<f64>],
}

/// Why a recording gives no noise model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NoiseError {
    /// Stamps and readings differ in length.
    #[error("{times} times but {gyro} gyro and {accel} accelerometer readings")]
    LengthMismatch {
        /// Number of stamps.
        times: usize,
        /// Number of gyro readings.
        gyro: usize,
        /// Number of accelerometer readings.
        accel: usize,
    },
    /// A stamp or a reading is NaN or infinite: the model would not be finite.
    #[error("sample {index} ({what}) is not a finite number")]
    NotFinite {
        /// Index of the sample, from 0.
        index: usize,
        /// `time`, `gyro` or `accelerometer`.
        what: &'static str,
    },
    /// Too few samples for a curve.
    #[error("{samples} samples: at least {needed} are needed for an Allan deviation curve")]
    TooShort {
        /// Samples given.
        samples: usize,
        /// [`MIN_SAMPLES`].
        needed: usize,
    },
    /// The last stamp is not after the first.
    #[error("the stamps do not increase (first {first_s} s, last {last_s} s): no sample period")]
    NoDuration {
        /// First stamp, s.
        first_s: f64,
        /// Last stamp, s.
        last_s: f64,
    },
}

/// One axis: its curve and what was read off it.
#[derive(Debug, Clone, PartialEq)]
pub struct AxisNoise {
    /// Overlapping Allan deviation at [`NoiseReport::tau_s`], in the sensor's unit.
    pub adev: Vec<f64>,
    /// `N`, `B`, `K`.
    pub fit: AxisFit,
}

/// The curves and coefficients of all six axes.
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseReport {
    /// Samples used.
    pub samples: usize,
    /// Mean sample period τ₀, s.
    pub sample_period_s: f64,
    /// Largest step between consecutive stamps, s (a dropout if much above τ₀).
    pub largest_step_s: f64,
    /// Averaging times of the curves, s.
    pub tau_s: Vec<f64>,
    /// Gyro x, y, z (rad/s).
    pub gyro: [AxisNoise; 3],
    /// Accelerometer x, y, z (m/s²).
    pub accel: [AxisNoise; 3],
}

/// The `[noise]` section of a calibration: per-axis `[x, y, z]` coefficients (see the module
/// documentation for their definitions). A coefficient is absent when any axis did not
/// reach it, so what is there is always complete.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseModel {
    /// Gyro white noise (angle random walk), rad/s/√Hz.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gyro_white_rad_s_sqrt_hz: Option<[f64; 3]>,
    /// Gyro bias instability, rad/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gyro_bias_instability_rad_s: Option<[f64; 3]>,
    /// Gyro rate random walk, rad/s²/√Hz.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gyro_random_walk_rad_s2_sqrt_hz: Option<[f64; 3]>,
    /// Accelerometer white noise (velocity random walk), m/s²/√Hz.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accel_white_m_s2_sqrt_hz: Option<[f64; 3]>,
    /// Accelerometer bias instability, m/s².
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accel_bias_instability_m_s2: Option<[f64; 3]>,
    /// Accelerometer random walk, m/s³/√Hz.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accel_random_walk_m_s3_sqrt_hz: Option<[f64; 3]>,
}

impl NoiseModel {
    /// The accelerometer's and the gyro's white-noise density, each the RMS over its three
    /// axes (m/s²/√Hz, rad/s/√Hz), when both are known: what the IMU standstill test scales
    /// its statistic by.
    pub fn white_densities(&self) -> Option<(f64, f64)> {
        let rms = |v: &[f64; 3]| (v.iter().map(|x| x * x).sum::<f64>() / 3.0).sqrt();
        Some((rms(self.accel_white_m_s2_sqrt_hz.as_ref()?), rms(self.gyro_white_rad_s_sqrt_hz.as_ref()?)))
    }

    /// The keys with their values, in the order of the file.
    pub fn entries(&self) -> [(&'static str, Option<[f64; 3]>); 6] {
        [
            ("gyro_white_rad_s_sqrt_hz", self.gyro_white_rad_s_sqrt_hz),
            ("gyro_bias_instability_rad_s", self.gyro_bias_instability_rad_s),
            ("gyro_random_walk_rad_s2_sqrt_hz", self.gyro_random_walk_rad_s2_sqrt_hz),
            ("accel_white_m_s2_sqrt_hz", self.accel_white_m_s2_sqrt_hz),
            ("accel_bias_instability_m_s2", self.accel_bias_instability_m_s2),
            ("accel_random_walk_m_s3_sqrt_hz", self.accel_random_walk_m_s3_sqrt_hz),
        ]
    }

    /// The `[noise]` section as the calibration file has it, each key with its unit.
    pub fn to_toml(&self) -> String {
        let mut s = String::from("[noise]\n");
        for (key, value) in self.entries() {
            if let Some(v) = value {
                s.push_str(&format!("{key} = [{:?}, {:?}, {:?}]\n", v[0], v[1], v[2]));
            }
        }
        s
    }

    /// The first key whose values are not finite and positive, if any (as `noise.<key>`).
    pub fn invalid_key(&self) -> Option<&'static str> {
        const KEYS: [&str; 6] = [
            "noise.gyro_white_rad_s_sqrt_hz",
            "noise.gyro_bias_instability_rad_s",
            "noise.gyro_random_walk_rad_s2_sqrt_hz",
            "noise.accel_white_m_s2_sqrt_hz",
            "noise.accel_bias_instability_m_s2",
            "noise.accel_random_walk_m_s3_sqrt_hz",
        ];
        let ok = |v: &Option<[f64; 3]>| v.is_none_or(|v| v.iter().all(|x| x.is_finite() && *x > 0.0));
        KEYS.into_iter().zip(self.entries()).find_map(|(key, (_, v))| (!ok(&v)).then_some(key))
    }
}

/// `[x, y, z]` when every axis has a reading.
fn all_axes(axes: &[AxisNoise; 3], pick: impl Fn(&AxisFit) -> Result<Reading, NotReached>) -> Option<[f64; 3]> {
    let [x, y, z] = axes.each_ref().map(|a| pick(&a.fit).ok().map(|r| r.value));
    Some([x?, y?, z?])
}

impl NoiseReport {
    /// The coefficients every axis reached, as the calibration's `[noise]` section.
    pub fn model(&self) -> NoiseModel {
        NoiseModel {
            gyro_white_rad_s_sqrt_hz: all_axes(&self.gyro, |f| f.white),
            gyro_bias_instability_rad_s: all_axes(&self.gyro, |f| f.bias_instability),
            gyro_random_walk_rad_s2_sqrt_hz: all_axes(&self.gyro, |f| f.random_walk),
            accel_white_m_s2_sqrt_hz: all_axes(&self.accel, |f| f.white),
            accel_bias_instability_m_s2: all_axes(&self.accel, |f| f.bias_instability),
            accel_random_walk_m_s3_sqrt_hz: all_axes(&self.accel, |f| f.random_walk),
        }
    }

    /// Duration the curves cover, s (`samples × τ₀`).
    pub fn duration_s(&self) -> f64 {
        self.samples as f64 * self.sample_period_s
    }
}

fn check(input: &NoiseInput<'_>) -> Result<(), NoiseError> {
    let (t, g, a) = (input.t_s, input.gyro_rad_s, input.accel_m_s2);
    if t.len() != g.len() || t.len() != a.len() {
        return Err(NoiseError::LengthMismatch { times: t.len(), gyro: g.len(), accel: a.len() });
    }
    let finite = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite());
    for i in 0..t.len() {
        let what = if !t[i].is_finite() {
            "time"
        } else if !finite(&g[i]) {
            "gyro"
        } else if !finite(&a[i]) {
            "accelerometer"
        } else {
            continue;
        };
        return Err(NoiseError::NotFinite { index: i, what });
    }
    if t.len() < MIN_SAMPLES {
        return Err(NoiseError::TooShort { samples: t.len(), needed: MIN_SAMPLES });
    }
    let (first_s, last_s) = (t[0], t[t.len() - 1]);
    if !(last_s > first_s) {
        return Err(NoiseError::NoDuration { first_s, last_s });
    }
    Ok(())
}

fn axis(series: &[Vector3<f64>], k: usize, tau0_s: f64, factors: &[usize], tau_s: &[f64]) -> AxisNoise {
    let duration_s = series.len() as f64 * tau0_s;
    let adev = allan::overlapping_adev_of(series.iter().map(|v| v[k]), tau0_s, factors);
    // An axis stuck at one value has σ = 0 everywhere (log σ = −∞; after the mean is removed,
    // rounding would leave a curve of 10⁻¹⁶ to fit): nothing can be read.
    let varies = series.iter().any(|v| v[k] != series[0][k]);
    let usable = varies && adev.iter().all(|s| *s > 0.0 && s.is_finite());
    let fit = if usable {
        fit::fit_axis(tau_s, &adev, duration_s)
    } else {
        let e = Err(NotReached::NoVariation);
        AxisFit { white: e, bias_instability: e, random_walk: e }
    };
    AxisNoise { adev, fit }
}

/// The Allan deviation curves of a static recording and the coefficients read off them.
pub fn analyse(input: NoiseInput<'_>) -> Result<NoiseReport, NoiseError> {
    check(&input)?;
    let n = input.t_s.len();
    let sample_period_s = (input.t_s[n - 1] - input.t_s[0]) / (n - 1) as f64;
    let largest_step_s = input.t_s.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
    let factors = allan::averaging_factors(n);
    let tau_s: Vec<f64> = factors.iter().map(|&m| m as f64 * sample_period_s).collect();
    let gyro = [0, 1, 2].map(|k| axis(input.gyro_rad_s, k, sample_period_s, &factors, &tau_s));
    let accel = [0, 1, 2].map(|k| axis(input.accel_m_s2, k, sample_period_s, &factors, &tau_s));
    Ok(NoiseReport { samples: n, sample_period_s, largest_step_s, tau_s, gyro, accel })
}

#[cfg(test)]
mod tests {
    use super::*;

    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};

    /// `n` samples at 100 Hz of white noise, σ 1e-3 rad/s and 1e-2 m/s² per sample, at rest.
    fn still(n: usize) -> (Vec<f64>, Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut normal = move || -> f64 { StandardNormal.sample(&mut rng) };
        let t: Vec<f64> = (0..n).map(|i| i as f64 * 0.01).collect();
        let g = (0..n).map(|_| Vector3::new(normal(), normal(), normal()) * 1e-3).collect();
        let a = (0..n).map(|_| Vector3::new(normal(), normal(), 980.0 + normal()) * 1e-2).collect();
        (t, g, a)
    }

    #[test]
    fn a_non_finite_sample_is_refused_by_its_index() {
        let (t, mut g, a) = still(500);
        g[321].y = f64::NAN;
        let input = NoiseInput { t_s: &t, gyro_rad_s: &g, accel_m_s2: &a };
        let err = analyse(input).expect_err("NaN");
        assert_eq!(err, NoiseError::NotFinite { index: 321, what: "gyro" });
        assert_eq!(err.to_string(), "sample 321 (gyro) is not a finite number");
    }

    #[test]
    fn short_or_timeless_input_is_refused() {
        let (t, g, a) = still(99);
        let err = analyse(NoiseInput { t_s: &t, gyro_rad_s: &g, accel_m_s2: &a }).expect_err("short");
        assert_eq!(err, NoiseError::TooShort { samples: 99, needed: MIN_SAMPLES });
        let (_, g, a) = still(200);
        let t = vec![5.0; 200];
        let err = analyse(NoiseInput { t_s: &t, gyro_rad_s: &g, accel_m_s2: &a }).expect_err("no time");
        assert!(matches!(err, NoiseError::NoDuration { .. }), "{err}");
    }

    #[test]
    fn the_mean_period_is_used_and_the_largest_step_reported() {
        let (mut t, g, a) = still(1000);
        // Jitter that averages out, and one late sample.
        for (i, ti) in t.iter_mut().enumerate() {
            *ti += if i % 2 == 1 { 0.002 } else { 0.0 };
        }
        t[500] += 0.004;
        let last = t.len() - 1;
        t[last] = 9.99;
        let r = analyse(NoiseInput { t_s: &t, gyro_rad_s: &g, accel_m_s2: &a }).expect("analyses");
        assert!((r.sample_period_s - 0.01).abs() < 1e-12, "{}", r.sample_period_s);
        assert!((r.largest_step_s - 0.012).abs() < 1e-9, "{}", r.largest_step_s);
        assert_eq!(r.tau_s[0], r.sample_period_s);
        assert!(r.gyro.iter().chain(&r.accel).all(|a| a.adev.len() == r.tau_s.len()));
    }

    #[test]
    fn the_model_leaves_out_what_an_axis_did_not_reach() {
        let (t, g, mut a) = still(2000);
        // A stuck accelerometer z: no curve, so no accelerometer coefficient at all.
        for v in &mut a {
            v.z = 9.81;
        }
        let r = analyse(NoiseInput { t_s: &t, gyro_rad_s: &g, accel_m_s2: &a }).expect("analyses");
        assert_eq!(r.accel[2].fit.white, Err(NotReached::NoVariation));
        let m = r.model();
        assert!(m.gyro_white_rad_s_sqrt_hz.is_some(), "{m:?}");
        assert_eq!(
            (m.accel_white_m_s2_sqrt_hz, m.accel_bias_instability_m_s2, m.accel_random_walk_m_s3_sqrt_hz),
            (None, None, None)
        );
        assert_eq!(m.invalid_key(), None);
        let bad = NoiseModel { accel_bias_instability_m_s2: Some([1.0, 0.0, 1.0]), ..m };
        assert_eq!(bad.invalid_key(), Some("noise.accel_bias_instability_m_s2"));
    }
}
