//! The calibration of one IMU: misalignment `T`, scale `K` and bias `b` of accelerometer and
//! gyroscope, `a = T_a K_a (â − b_a)`, `ω = T_g K_g (ω̂ − b_g)`, and its TOML form.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::noise::NoiseModel;

/// Accelerometer calibration. The orthogonalised accelerometer frame is the body frame, so
/// `T_a = [[1, −yz, zy], [0, 1, −zx], [0, 0, 1]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AccelCalibration {
    /// `[yz, zy, zx]`, rad (small-angle).
    pub misalignment: [f64; 3],
    /// Diagonal of `K_a`: from input units to m/s².
    pub scale: [f64; 3],
    /// `b_a`, input units.
    pub bias: [f64; 3],
}

/// Gyroscope calibration, `T_g = [[1, −yz, zy], [xz, 1, −zx], [−xy, yx, 1]]` (also rotates
/// the gyro frame into the body frame).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GyroCalibration {
    /// `[yz, zy, zx, xz, xy, yx]`, rad (small-angle).
    pub misalignment: [f64; 6],
    /// Diagonal of `K_g`: from input units to rad/s.
    pub scale: [f64; 3],
    /// `b_g`, input units.
    pub bias: [f64; 3],
}

/// How well the calibration fits the data it came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitSummary {
    /// Static intervals used in the accelerometer fit.
    pub static_intervals: usize,
    /// `[mean, std]` of `|a|` over the static samples used, calibrated, m/s².
    pub accel_norm_after: [f64; 2],
}

/// A full IMU calibration, as the estimator applies it and as `kestrel calibrate` writes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    /// Accelerometer part.
    pub accel: AccelCalibration,
    /// Gyroscope part.
    pub gyro: GyroCalibration,
    /// Fit figures; absent in hand-written files.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fit: Option<FitSummary>,
    /// The noise model from a static recording (`kestrel calibrate --noise`), if measured.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<NoiseModel>,
}

/// A calibration TOML that could not be read.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationParseError {
    /// Not TOML, or not this schema (unknown or missing keys are named by the parser).
    #[error("calibration TOML: {0}")]
    Toml(#[from] toml::de::Error),
    /// A value that cannot be a calibration.
    #[error("calibration key `{key}`: {reason}")]
    Invalid {
        /// Dotted key.
        key: &'static str,
        /// What is wrong.
        reason: &'static str,
    },
}

impl Default for Calibration {
    fn default() -> Self {
        Self::identity()
    }
}

impl Calibration {
    /// No correction: unit scale, no misalignment, no bias.
    pub fn identity() -> Self {
        Self {
            accel: AccelCalibration { misalignment: [0.0; 3], scale: [1.0; 3], bias: [0.0; 3] },
            gyro: GyroCalibration { misalignment: [0.0; 6], scale: [1.0; 3], bias: [0.0; 3] },
            fit: None,
            noise: None,
        }
    }

    /// `T_a K_a`.
    pub fn accel_matrix(&self) -> Matrix3<f64> {
        accel_misalignment(&self.accel.misalignment) * Matrix3::from_diagonal(&Vector3::from(self.accel.scale))
    }

    /// `T_g K_g`.
    pub fn gyro_matrix(&self) -> Matrix3<f64> {
        gyro_misalignment(&self.gyro.misalignment) * Matrix3::from_diagonal(&Vector3::from(self.gyro.scale))
    }

    /// The matrices and biases in the form the hot path applies.
    pub fn model(&self) -> CalibrationModel {
        CalibrationModel {
            accel_matrix: self.accel_matrix(),
            accel_bias: Vector3::from(self.accel.bias),
            gyro_matrix: self.gyro_matrix(),
            gyro_bias: Vector3::from(self.gyro.bias),
        }
    }

    /// Parses the TOML that [`Calibration::to_toml`] writes.
    pub fn from_toml(text: &str) -> Result<Self, CalibrationParseError> {
        let c: Calibration = toml::from_str(text)?;
        match c.invalid_key() {
            Some(key) if key.starts_with("noise.") => {
                Err(CalibrationParseError::Invalid { key, reason: "must be finite and positive" })
            }
            Some(key) => Err(CalibrationParseError::Invalid { key, reason: "must be finite (and scales non-zero)" }),
            None => Ok(c),
        }
    }

    /// The first key whose value is not finite (or a scale that is zero), if any: such a
    /// calibration is never written nor applied.
    pub fn invalid_key(&self) -> Option<&'static str> {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        let checks: [(&'static str, bool); 6] = [
            ("accel.misalignment", finite(&self.accel.misalignment)),
            ("accel.scale", finite(&self.accel.scale) && self.accel.scale.iter().all(|s| *s != 0.0)),
            ("accel.bias", finite(&self.accel.bias)),
            ("gyro.misalignment", finite(&self.gyro.misalignment)),
            ("gyro.scale", finite(&self.gyro.scale) && self.gyro.scale.iter().all(|s| *s != 0.0)),
            ("gyro.bias", finite(&self.gyro.bias)),
        ];
        checks
            .into_iter()
            .find_map(|(key, ok)| (!ok).then_some(key))
            .or_else(|| self.noise.as_ref().and_then(NoiseModel::invalid_key))
    }

    /// The calibration file format: `[accel]`, `[gyro]`, and `[fit]` and `[noise]` when known.
    pub fn to_toml(&self) -> String {
        fn arr(v: &[f64]) -> String {
            let items: Vec<String> = v.iter().map(|x| format!("{x:?}")).collect();
            format!("[{}]", items.join(", "))
        }
        let mut s = String::new();
        s.push_str("[accel]\n");
        s.push_str(&format!("misalignment = {}   # yz, zy, zx\n", arr(&self.accel.misalignment)));
        s.push_str(&format!("scale = {}\n", arr(&self.accel.scale)));
        s.push_str(&format!("bias = {}\n", arr(&self.accel.bias)));
        s.push_str("[gyro]\n");
        s.push_str(&format!("misalignment = {}   # yz, zy, zx, xz, xy, yx\n", arr(&self.gyro.misalignment)));
        s.push_str(&format!("scale = {}\n", arr(&self.gyro.scale)));
        s.push_str(&format!("bias = {}\n", arr(&self.gyro.bias)));
        if let Some(fit) = &self.fit {
            s.push_str("[fit]\n");
            s.push_str(&format!("static_intervals = {}\n", fit.static_intervals));
            s.push_str(&format!(
                "accel_norm_after = {}   # |a| over the static samples used, calibrated, m/s²\n",
                arr(&fit.accel_norm_after)
            ));
        }
        if let Some(noise) = &self.noise {
            s.push_str(&noise.to_toml());
        }
        s
    }
}

/// `T_a` from `[yz, zy, zx]`.
pub fn accel_misalignment(m: &[f64; 3]) -> Matrix3<f64> {
    let [yz, zy, zx] = *m;
    Matrix3::new(1.0, -yz, zy, 0.0, 1.0, -zx, 0.0, 0.0, 1.0)
}

/// `T_g` from `[yz, zy, zx, xz, xy, yx]`.
pub fn gyro_misalignment(m: &[f64; 6]) -> Matrix3<f64> {
    let [yz, zy, zx, xz, xy, yx] = *m;
    Matrix3::new(1.0, -yz, zy, xz, 1.0, -zx, -xy, yx, 1.0)
}

/// A [`Calibration`] ready to apply: two affine maps. Copy, allocation-free.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationModel {
    accel_matrix: Matrix3<f64>,
    accel_bias: Vector3<f64>,
    gyro_matrix: Matrix3<f64>,
    gyro_bias: Vector3<f64>,
}

impl CalibrationModel {
    /// Calibrated specific force in the body frame, m/s².
    pub fn accel(&self, raw: &Vector3<f64>) -> Vector3<f64> {
        self.accel_matrix * (raw - self.accel_bias)
    }

    /// Calibrated angular rate in the body frame, rad/s.
    pub fn gyro(&self, raw: &Vector3<f64>) -> Vector3<f64> {
        self.gyro_matrix * (raw - self.gyro_bias)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Calibration {
        Calibration {
            accel: AccelCalibration {
                misalignment: [0.01, -0.02, 1e-20],
                scale: [1.0, 0.99, 1.01],
                bias: [0.1, -0.2, 0.3],
            },
            gyro: GyroCalibration {
                misalignment: [0.001, 0.002, 0.003, -0.004, 0.005, -0.006],
                scale: [1.1, 0.9, 1.0],
                bias: [0.01, 0.02, -0.03],
            },
            fit: Some(FitSummary { static_intervals: 38, accel_norm_after: [9.808, 0.017] }),
            noise: None,
        }
    }

    #[test]
    fn toml_round_trips_exactly() {
        let c = sample();
        let text = c.to_toml();
        assert!(text.contains("[accel]\nmisalignment = [0.01, -0.02, 1e-20]"), "{text}");
        assert!(text.contains("static_intervals = 38"));
        assert_eq!(Calibration::from_toml(&text).expect("parses"), c);
    }

    #[test]
    fn noise_is_optional_round_trips_and_keeps_unknown_keys_out() {
        // A file without [noise] (every calibration before it existed) still parses.
        let before = sample().to_toml();
        assert!(!before.contains("[noise]"));
        assert_eq!(Calibration::from_toml(&before).expect("parses").noise, None);
        let c = Calibration {
            noise: Some(NoiseModel {
                gyro_white_rad_s_sqrt_hz: Some([1.5e-4, 1.6e-4, 1.4e-4]),
                accel_bias_instability_m_s2: Some([3e-4, 2e-4, 5e-4]),
                ..NoiseModel::default()
            }),
            ..sample()
        };
        let text = c.to_toml();
        assert!(text.contains("[noise]\ngyro_white_rad_s_sqrt_hz = [0.00015, 0.00016, 0.00014]"), "{text}");
        assert!(!text.contains("gyro_random_walk"), "a value not reached is left out: {text}");
        assert_eq!(Calibration::from_toml(&text).expect("parses"), c);
        let typo = text.replace("gyro_white_rad_s_sqrt_hz", "gyro_white_rad_s");
        let err = Calibration::from_toml(&typo).expect_err("unknown key").to_string();
        assert!(err.contains("gyro_white_rad_s"), "{err}");
        let negative = text.replace("[0.00015, ", "[-0.00015, ");
        let err = Calibration::from_toml(&negative).expect_err("negative").to_string();
        assert!(err.contains("noise.gyro_white_rad_s_sqrt_hz"), "{err}");
    }

    #[test]
    fn unknown_key_is_named() {
        let text = sample().to_toml().replace("bias = [0.1", "bais = [0.1");
        let err = Calibration::from_toml(&text).expect_err("unknown key").to_string();
        assert!(err.contains("bais"), "{err}");
    }

    #[test]
    fn zero_scale_is_rejected() {
        let text = sample().to_toml().replace("scale = [1.1, 0.9, 1.0]", "scale = [1.1, 0.0, 1.0]");
        let err = Calibration::from_toml(&text).expect_err("zero scale").to_string();
        assert!(err.contains("gyro.scale"), "{err}");
    }

    #[test]
    fn model_applies_t_k_and_bias() {
        let c = sample();
        let m = c.model();
        let raw = Vector3::new(1.0, 2.0, 3.0);
        let expected = c.accel_matrix() * (raw - Vector3::new(0.1, -0.2, 0.3));
        assert!((m.accel(&raw) - expected).norm() < 1e-15);
        // T_a is upper triangular with unit diagonal.
        let t = accel_misalignment(&[0.1, 0.2, 0.3]);
        assert_eq!(t[(1, 0)], 0.0);
        assert_eq!(t[(0, 1)], -0.1);
        assert_eq!(Calibration::identity().model().gyro(&raw), raw);
    }
}
