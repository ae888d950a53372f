//! The IMU model: a Phidgets 1044 (PhidgetSpatial Precision 3/3/3) by default.
//!
//! A reading is the ideal one passed through the device's systematic errors, the exact
//! inverse of kestrel's calibration model `a = T_a K_a (raw − b_a)`, `ω = T_g K_g (raw − b_g)`:
//! `raw = (T K)⁻¹ x + b`. Then per axis: white noise, a bias random walk, quantisation, and
//! the 1044's two ranges (a precise one, and a backup chip beyond it with more noise and a
//! coarser step), saturating at the end of the backup range.
//!
//! Data sheet figures (1044_0): accelerometer ±2 g precise, 76.3 µg resolution, white noise
//! σ 280 µg, minimum drift σ 40.6 µg at 398 s; backup ±8 g, 976.7 µg, 2.8 mg. Gyro ±400 °/s
//! (x, y) and ±300 °/s (z) precise, 0.02 °/s (x, y) and 0.013 °/s (z) resolution, white noise
//! σ 0.095 °/s, minimum drift σ 0.0042 °/s at 7743 s; backup ±2000 °/s, 0.07 °/s, 0.59 °/s.
//! The bias random walk is sized so its Allan deviation at the data sheet's averaging period
//! equals the minimum drift there: `K = σ_min / √(τ/3)`.

use std::sync::Arc;

use kestrel_config::{Invalid, check_range};
use kestrel_method::calibration::{AccelCalibration, Calibration, GyroCalibration};
use kestrel_types::{ImuFlags, ImuSample, clock};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::motion::Motion;
use crate::rng::{Rand, Stream};

/// Standard gravity, m/s²: what the simulated world pulls with (and `kestrel calibrate`'s
/// default).
pub const STANDARD_GRAVITY_M_S2: f64 = 9.80665;

const G: f64 = STANDARD_GRAVITY_M_S2;
const DEG: f64 = std::f64::consts::PI / 180.0;

/// Noise, resolution and ranges of one three-axis sensor (accelerometer or gyro), in SI
/// units (m/s² or rad/s): what the sensor model works with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelParams {
    /// White noise σ per sample within the precise range, per axis.
    pub noise: [f64; 3],
    /// Quantisation step within the precise range, per axis (0: none).
    pub resolution: [f64; 3],
    /// End of the precise range, per axis.
    pub precise_range: [f64; 3],
    /// White noise σ per sample beyond the precise range.
    pub backup_noise: f64,
    /// Quantisation step beyond the precise range (0: none).
    pub backup_resolution: f64,
    /// Saturation: readings are clamped to ±this.
    pub range: f64,
    /// Bias random walk, units per √s.
    pub bias_walk: f64,
}

impl ChannelParams {
    /// No noise, no drift, no quantisation, no saturation.
    pub const PERFECT: ChannelParams = ChannelParams {
        noise: [0.0; 3],
        resolution: [0.0; 3],
        precise_range: [f64::INFINITY; 3],
        backup_noise: 0.0,
        backup_resolution: 0.0,
        range: f64::INFINITY,
        bias_walk: 0.0,
    };

    fn validate(&self, section: &str) -> Result<(), Invalid> {
        let key = |k: &str| format!("{section}.{k}");
        let all = |v: &[f64]| v.iter().all(|x| *x >= 0.0);
        let checks = [
            ("noise", all(&self.noise)),
            ("resolution", all(&self.resolution)),
            ("precise_range", self.precise_range.iter().all(|x| *x > 0.0)),
            ("backup_noise", self.backup_noise >= 0.0),
            ("backup_resolution", self.backup_resolution >= 0.0),
            ("range", self.range > 0.0),
            ("bias_walk", self.bias_walk >= 0.0),
        ];
        match checks.iter().find(|(_, ok)| !ok) {
            Some((k, _)) => Err(Invalid::new(key(k), "must be a number ≥ 0 (ranges > 0)")),
            None => Ok(()),
        }
    }
}

/// The same keys for the accelerometer and the gyro, each with its own defaults (so a
/// partial `[sim.imu.accel]` table keeps the accelerometer's other values).
macro_rules! channel_section {
    ($name:ident, $doc:literal, $default:expr) => {
        #[doc = $doc]
        #[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
        #[serde(deny_unknown_fields, default)]
        pub struct $name {
            /// White noise σ per sample within the precise range, per axis.
            pub noise: [f64; 3],
            /// Quantisation step within the precise range, per axis (0: none).
            pub resolution: [f64; 3],
            /// End of the precise range, per axis.
            pub precise_range: [f64; 3],
            /// White noise σ per sample beyond the precise range.
            pub backup_noise: f64,
            /// Quantisation step beyond the precise range (0: none).
            pub backup_resolution: f64,
            /// Saturation: readings are clamped to ±this.
            pub range: f64,
            /// Bias random walk, units per √s.
            pub bias_walk: f64,
        }

        impl Default for $name {
            fn default() -> Self {
                Self::from($default)
            }
        }

        impl From<ChannelParams> for $name {
            fn from(c: ChannelParams) -> Self {
                let ChannelParams {
                    noise,
                    resolution,
                    precise_range,
                    backup_noise,
                    backup_resolution,
                    range,
                    bias_walk,
                } = c;
                Self { noise, resolution, precise_range, backup_noise, backup_resolution, range, bias_walk }
            }
        }

        impl $name {
            /// The values as the sensor model uses them.
            pub fn channel(&self) -> ChannelParams {
                let Self { noise, resolution, precise_range, backup_noise, backup_resolution, range, bias_walk } =
                    *self;
                ChannelParams { noise, resolution, precise_range, backup_noise, backup_resolution, range, bias_walk }
            }
        }
    };
}

/// The Phidgets 1044_0 accelerometer, m/s².
pub const PHIDGETS_1044_ACCEL: ChannelParams = ChannelParams {
    noise: [280e-6 * G; 3],
    resolution: [76.3e-6 * G; 3],
    precise_range: [2.0 * G; 3],
    backup_noise: 2.8e-3 * G,
    backup_resolution: 976.7e-6 * G,
    range: 8.0 * G,
    // 40.6 µg / √(398 s / 3).
    bias_walk: 40.6e-6 * G / 11.518_101_695_447_31,
};

/// The Phidgets 1044_0 gyro, rad/s.
pub const PHIDGETS_1044_GYRO: ChannelParams = ChannelParams {
    noise: [0.095 * DEG; 3],
    resolution: [0.02 * DEG, 0.02 * DEG, 0.013 * DEG],
    precise_range: [400.0 * DEG, 400.0 * DEG, 300.0 * DEG],
    backup_noise: 0.59 * DEG,
    backup_resolution: 0.07 * DEG,
    range: 2000.0 * DEG,
    // 0.0042 °/s / √(7743 s / 3).
    bias_walk: 0.0042 * DEG / 50.803_543_183_522_15,
};

channel_section!(
    AccelParams,
    "The accelerometer, m/s² (`[sim.imu.accel]`); defaults: the Phidgets 1044.",
    PHIDGETS_1044_ACCEL
);
channel_section!(GyroParams, "The gyro, rad/s (`[sim.imu.gyro]`); defaults: the Phidgets 1044.", PHIDGETS_1044_GYRO);

/// The IMU's sampling and noise (`[sim.imu]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImuParams {
    /// Samples per second.
    pub rate_hz: f64,
    /// Local gravity of the simulated world, m/s².
    pub gravity_m_s2: f64,
    /// Accelerometer, m/s².
    pub accel: AccelParams,
    /// Gyroscope, rad/s.
    pub gyro: GyroParams,
}

impl ImuParams {
    /// The Phidgets 1044_0 at 250 samples per second.
    pub fn phidgets_1044() -> Self {
        Self { rate_hz: 250.0, gravity_m_s2: G, accel: AccelParams::default(), gyro: GyroParams::default() }
    }

    /// A perfect sensor at `rate_hz`: no noise, no drift, no quantisation, no saturation.
    pub fn ideal(rate_hz: f64) -> Self {
        Self { rate_hz, gravity_m_s2: G, accel: ChannelParams::PERFECT.into(), gyro: ChannelParams::PERFECT.into() }
    }

    /// The first value out of range, with its key under `sim.imu`.
    pub fn validate(&self) -> Result<(), Invalid> {
        check_range("sim.imu.rate_hz", self.rate_hz, 1.0, 100_000.0)?;
        check_range("sim.imu.gravity_m_s2", self.gravity_m_s2, 0.0, 100.0)?;
        self.accel.channel().validate("sim.imu.accel")?;
        self.gyro.channel().validate("sim.imu.gyro")
    }
}

impl Default for ImuParams {
    fn default() -> Self {
        Self::phidgets_1044()
    }
}

/// The spread (σ, cut at 3σ) of the systematic errors among simulated devices. Sized so an
/// uncalibrated device reads |g| with a spread of a few tenths of m/s² over orientations, as
/// the paper's uncalibrated Phidgets did (9.846 ± 0.509 m/s²).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DeviceErrorParams {
    /// Accelerometer axis misalignment, rad.
    pub accel_misalignment_rad: f64,
    /// Accelerometer scale error (relative).
    pub accel_scale: f64,
    /// Accelerometer bias, m/s².
    pub accel_bias_m_s2: f64,
    /// Gyro axis misalignment (non-orthogonality and rotation to the body), rad.
    pub gyro_misalignment_rad: f64,
    /// Gyro scale error (relative).
    pub gyro_scale: f64,
    /// Gyro bias, rad/s.
    pub gyro_bias_rad_s: f64,
}

impl DeviceErrorParams {
    /// The first value out of range, with its key under `sim.device_errors`.
    pub fn validate(&self) -> Result<(), Invalid> {
        check_range("sim.device_errors.accel_misalignment_rad", self.accel_misalignment_rad, 0.0, 0.1)?;
        check_range("sim.device_errors.accel_scale", self.accel_scale, 0.0, 0.2)?;
        check_range("sim.device_errors.accel_bias_m_s2", self.accel_bias_m_s2, 0.0, 5.0)?;
        check_range("sim.device_errors.gyro_misalignment_rad", self.gyro_misalignment_rad, 0.0, 0.1)?;
        check_range("sim.device_errors.gyro_scale", self.gyro_scale, 0.0, 0.2)?;
        check_range("sim.device_errors.gyro_bias_rad_s", self.gyro_bias_rad_s, 0.0, 1.0)
    }
}

impl Default for DeviceErrorParams {
    fn default() -> Self {
        Self {
            accel_misalignment_rad: 0.015,
            accel_scale: 0.03,
            accel_bias_m_s2: 0.15,
            gyro_misalignment_rad: 0.01,
            gyro_scale: 0.02,
            gyro_bias_rad_s: 0.5 * DEG,
        }
    }
}

/// One simulated IMU's systematic errors, and the calibration that undoes them exactly.
#[derive(Debug, Clone, PartialEq)]
pub struct ImuDevice {
    calibration: Calibration,
    raw_from_accel: Matrix3<f64>,
    raw_from_gyro: Matrix3<f64>,
}

/// A calibration whose matrices cannot be inverted, so no device has it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("the calibration's {0} matrix T K is singular")]
pub struct SingularCalibration(&'static str);

impl ImuDevice {
    /// Device number `number` (the `--device` of `kestrel sim`): its errors are drawn from
    /// `spread` by a random stream of its own, independent of the noise seed.
    pub fn simulated(number: u64, spread: &DeviceErrorParams) -> Self {
        let mut r = Rand::new(number, Stream::Device);
        let mut draw = |sigma: f64| r.normal_clipped(sigma);
        let accel = AccelCalibration {
            misalignment: [(); 3].map(|_| draw(spread.accel_misalignment_rad)),
            scale: [(); 3].map(|_| 1.0 + draw(spread.accel_scale)),
            bias: [(); 3].map(|_| draw(spread.accel_bias_m_s2)),
        };
        let gyro = GyroCalibration {
            misalignment: [(); 6].map(|_| draw(spread.gyro_misalignment_rad)),
            scale: [(); 3].map(|_| 1.0 + draw(spread.gyro_scale)),
            bias: [(); 3].map(|_| draw(spread.gyro_bias_rad_s)),
        };
        // Scales near 1 and misalignments of a few hundredths keep T K well conditioned.
        Self::from_calibration(Calibration { accel, gyro, fit: None, noise: None }).unwrap_or_else(|_| Self::ideal())
    }

    /// A device without systematic errors.
    pub fn ideal() -> Self {
        Self {
            calibration: Calibration::identity(),
            raw_from_accel: Matrix3::identity(),
            raw_from_gyro: Matrix3::identity(),
        }
    }

    /// The device that `calibration` corrects exactly.
    pub fn from_calibration(calibration: Calibration) -> Result<Self, SingularCalibration> {
        let raw_from_accel = calibration.accel_matrix().try_inverse().ok_or(SingularCalibration("accelerometer"))?;
        let raw_from_gyro = calibration.gyro_matrix().try_inverse().ok_or(SingularCalibration("gyro"))?;
        Ok(Self { calibration, raw_from_accel, raw_from_gyro })
    }

    /// The calibration that turns this device's raw readings back into the truth.
    pub fn calibration(&self) -> &Calibration {
        &self.calibration
    }

    /// Raw accelerometer reading for the true specific force `f` in body axes (no noise).
    pub fn raw_accel(&self, f: &Vector3<f64>) -> Vector3<f64> {
        self.raw_from_accel * f + Vector3::from(self.calibration.accel.bias)
    }

    /// Raw gyro reading for the true body rate `w` (no noise).
    pub fn raw_gyro(&self, w: &Vector3<f64>) -> Vector3<f64> {
        self.raw_from_gyro * w + Vector3::from(self.calibration.gyro.bias)
    }
}

/// Noise, drift, quantisation and range of one channel; returns the reading and whether
/// it saturated.
fn measure(ideal: &Vector3<f64>, drift: &Vector3<f64>, p: &ChannelParams, rand: &mut Rand) -> (Vector3<f64>, bool) {
    let mut out = Vector3::zeros();
    let mut saturated = false;
    for k in 0..3 {
        let x = ideal[k] + drift[k];
        let (sigma, step) = if x.abs() <= p.precise_range[k] {
            (p.noise[k], p.resolution[k])
        } else {
            (p.backup_noise, p.backup_resolution)
        };
        let noisy = if sigma > 0.0 { x + sigma * rand.normal() } else { x };
        let quantised = if step > 0.0 { (noisy / step).round() * step } else { noisy };
        if quantised.abs() > p.range {
            saturated = true;
        }
        out[k] = quantised.clamp(-p.range, p.range);
    }
    (out, saturated)
}

/// The IMU's samples, one at a time, in time order: what a driver would publish.
#[derive(Debug, Clone)]
pub struct ImuStream {
    motion: Arc<Motion>,
    params: ImuParams,
    accel: ChannelParams,
    gyro: ChannelParams,
    device: ImuDevice,
    rand: Rand,
    base_stamp_ns: u64,
    index: u64,
    accel_drift: Vector3<f64>,
    gyro_drift: Vector3<f64>,
}

/// The device's own clock starts this long before the first sample (a device clock of 0
/// would read as "no device clock").
const DEVICE_CLOCK_START_NS: u64 = 1_000_000;

impl ImuStream {
    /// Samples of `device` following `motion`, noise from `seed`, sample `k` stamped
    /// `base_stamp_ns + k / rate`.
    pub fn new(motion: Arc<Motion>, params: ImuParams, device: ImuDevice, seed: u64, base_stamp_ns: u64) -> Self {
        Self {
            motion,
            accel: params.accel.channel(),
            gyro: params.gyro.channel(),
            params,
            device,
            rand: Rand::new(seed, Stream::ImuNoise),
            base_stamp_ns,
            index: 0,
            accel_drift: Vector3::zeros(),
            gyro_drift: Vector3::zeros(),
        }
    }

    /// Scenario time of the next sample, s.
    pub fn next_time_s(&self) -> f64 {
        self.index as f64 / self.params.rate_hz
    }

    /// Host stamp of the next sample, ns.
    pub fn next_stamp_ns(&self) -> u64 {
        self.base_stamp_ns + clock::s_to_ns(self.next_time_s())
    }
}

impl Iterator for ImuStream {
    type Item = ImuSample;

    fn next(&mut self) -> Option<ImuSample> {
        let t = self.next_time_s();
        if t > self.motion.duration_s() {
            return None;
        }
        let state = self.motion.state(t);
        let p = &self.params;
        let ideal_accel = self.device.raw_accel(&state.specific_force_body(p.gravity_m_s2));
        let ideal_gyro = self.device.raw_gyro(&state.rate_body_rad_s);
        let (accel, accel_sat) = measure(&ideal_accel, &self.accel_drift, &self.accel, &mut self.rand);
        let (gyro, gyro_sat) = measure(&ideal_gyro, &self.gyro_drift, &self.gyro, &mut self.rand);
        let step = (1.0 / p.rate_hz).sqrt();
        for k in 0..3 {
            if self.accel.bias_walk > 0.0 {
                self.accel_drift[k] += self.accel.bias_walk * step * self.rand.normal();
            }
            if self.gyro.bias_walk > 0.0 {
                self.gyro_drift[k] += self.gyro.bias_walk * step * self.rand.normal();
            }
        }
        let mut sample = ImuSample::new(self.next_stamp_ns(), self.index, gyro.into(), accel.into());
        sample.device_stamp_ns = DEVICE_CLOCK_START_NS + clock::s_to_ns(t);
        sample.flags |= ImuFlags::DEVICE_STAMP_VALID;
        if accel_sat {
            sample.flags |= ImuFlags::ACCEL_SATURATED;
        }
        if gyro_sat {
            sample.flags |= ImuFlags::GYRO_SATURATED;
        }
        self.index += 1;
        Some(sample)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bias_walk_meets_the_data_sheet_drift_at_its_averaging_period() {
        // A random walk K has Allan deviation K √(τ/3): at τ it must equal the minimum drift.
        let accel = PHIDGETS_1044_ACCEL.bias_walk * (398.0f64 / 3.0).sqrt();
        let gyro = PHIDGETS_1044_GYRO.bias_walk * (7743.0f64 / 3.0).sqrt();
        assert!((accel / (40.6e-6 * G) - 1.0).abs() < 1e-12);
        assert!((gyro / (0.0042 * DEG) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn calibration_undoes_the_device_exactly() {
        let d = ImuDevice::simulated(7, &DeviceErrorParams::default());
        let m = d.calibration().model();
        let f = Vector3::new(1.0, -9.0, 3.0);
        let w = Vector3::new(0.3, 0.1, -2.0);
        assert!((m.accel(&d.raw_accel(&f)) - f).norm() < 1e-12);
        assert!((m.gyro(&d.raw_gyro(&w)) - w).norm() < 1e-12);
    }

    #[test]
    fn the_backup_range_takes_over_and_saturates() {
        let mut r = Rand::new(1, Stream::ImuNoise);
        let p = PHIDGETS_1044_ACCEL;
        let (v, sat) = measure(&Vector3::new(0.0, 3.0 * G, 9.0 * G), &Vector3::zeros(), &p, &mut r);
        assert!(sat && v.z == p.range);
        // Beyond ±2 g the coarse backup step applies.
        let steps = v.y / p.backup_resolution;
        assert!((steps - steps.round()).abs() < 1e-6, "{}", v.y);
    }
}
