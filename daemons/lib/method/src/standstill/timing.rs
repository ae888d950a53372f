//! Dating a transition with the IMU when the LiDAR decided it.
//!
//! A detector that decides from a window dates its transitions coarsely: the LiDAR detector
//! cannot tell a device creeping a few centimetres from one at rest (its `ε` is 0.1 m), so
//! it dates a stop up to a few tenths of a second before the device stopped, and a start as
//! late (the first revolution that no longer matched). Both errors are costly: the
//! velocity the device still had at a stop dated early is removed as if it were drift, and
//! the accelerometer corrects the orientation at full gain, and the velocity is held at
//! zero, in the first tenths of a second of a walk.
//!
//! The IMU sees both moments sharply against the standstill it brackets: a device at rest
//! reads a constant specific force and rate plus noise. So the held samples are compared
//! with a reference stretch of the same standstill (its mean and the spread of its samples
//! about it): a sample departs when its specific force or its rate is further from the
//! reference mean than `noise_factor` times that spread, or than a floor for sensors
//! quieter than the device's residual vibration.
//! - A stop: the reference is the newest `reference_s` (the detector has just seen a full
//!   window at rest); the stop is the sample after the last departing one between the
//!   detector's stop and the reference. It only ever moves later.
//! - A start: the reference is the oldest `reference_s` held at most `lookback_s` before
//!   the detector's start; the start is the last sample before the first departing one.
//!   It only ever moves earlier.
//!
//! When there are not enough held samples for a reference, the detector's time stands.
//! Dating too early at a start, or too late at a stop, costs little (the device was about
//! still, so integrating those samples as motion changes next to nothing); the opposite is
//! what the detector's own times do.

use kestrel_config::{Invalid, Validate, positive};
use serde::{Deserialize, Serialize};

use crate::integrator::TrajectorySample;

/// Settings of the IMU dating of transitions (`[estimator.standstill.timing]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TimingConfig {
    /// Date the transitions of modes `lidar` and `both` with the IMU (false: the
    /// detector's own times, as in the paper). In mode `imu` the detector's times stand.
    pub refine: bool,
    /// Length of the reference stretch of the standstill, s.
    pub reference_s: f64,
    /// A start is looked for at most this long before the detector's start, s.
    pub lookback_s: f64,
    /// A sample departs when further from the reference mean than this many times the
    /// reference's RMS spread...
    pub noise_factor: f64,
    /// ...and than this for the specific force, m/s²...
    pub min_accel_m_s2: f64,
    /// ...or than this for the rate, rad/s.
    pub min_gyro_rad_s: f64,
}

impl Default for TimingConfig {
    fn default() -> Self {
        Self {
            refine: true,
            reference_s: 0.2,
            lookback_s: 1.0,
            noise_factor: 6.0,
            min_accel_m_s2: 0.05,
            min_gyro_rad_s: 0.02,
        }
    }
}

impl Validate for TimingConfig {
    /// The first key that is out of range, with the reason.
    fn validate(&self) -> Result<(), Invalid> {
        positive(&[
            ("reference_s", self.reference_s),
            ("lookback_s", self.lookback_s),
            ("noise_factor", self.noise_factor),
            ("min_accel_m_s2", self.min_accel_m_s2),
            ("min_gyro_rad_s", self.min_gyro_rad_s),
        ])?;
        Ok(())
    }
}

/// The reference's mean specific force and rate, and the distance from them beyond which a
/// sample departs.
struct Reference {
    accel: nalgebra::Vector3<f64>,
    gyro: nalgebra::Vector3<f64>,
    accel_limit: f64,
    gyro_limit: f64,
}

impl Reference {
    fn of(samples: &[TrajectorySample], config: &TimingConfig) -> Option<Self> {
        if samples.len() < 2 {
            return None;
        }
        let n = samples.len() as f64;
        let accel = samples.iter().map(|s| s.accel_body_m_s2).sum::<nalgebra::Vector3<f64>>() / n;
        let gyro = samples.iter().map(|s| s.gyro_body_rad_s).sum::<nalgebra::Vector3<f64>>() / n;
        let rms = |f: &dyn Fn(&TrajectorySample) -> f64| (samples.iter().map(|s| f(s).powi(2)).sum::<f64>() / n).sqrt();
        let accel_rms = rms(&|s| (s.accel_body_m_s2 - accel).norm());
        let gyro_rms = rms(&|s| (s.gyro_body_rad_s - gyro).norm());
        Some(Self {
            accel,
            gyro,
            accel_limit: (config.noise_factor * accel_rms).max(config.min_accel_m_s2),
            gyro_limit: (config.noise_factor * gyro_rms).max(config.min_gyro_rad_s),
        })
    }

    fn departs(&self, s: &TrajectorySample) -> bool {
        (s.accel_body_m_s2 - self.accel).norm() > self.accel_limit
            || (s.gyro_body_rad_s - self.gyro).norm() > self.gyro_limit
    }
}

fn seconds_ns(s: f64) -> u64 {
    (s * 1e9) as u64
}

/// The time the device stopped, given the detector's `stop_ns` and the held samples up to
/// the decision (oldest first). Never before `stop_ns`. Allocation-free.
pub fn refine_stop(samples: &[TrajectorySample], stop_ns: u64, config: &TimingConfig) -> u64 {
    let Some(newest) = samples.last() else { return stop_ns };
    let ref_from = samples.partition_point(|s| s.t_ns + seconds_ns(config.reference_s) <= newest.t_ns);
    let from = samples.partition_point(|s| s.t_ns < stop_ns);
    if ref_from <= from {
        return stop_ns;
    }
    let Some(reference) = Reference::of(&samples[ref_from..], config) else { return stop_ns };
    match (from..ref_from).rev().find(|&j| reference.departs(&samples[j])) {
        Some(j) => samples[j + 1].t_ns.max(stop_ns),
        None => stop_ns,
    }
}

/// The time the device started to move, given the detector's `moved_ns` and the held
/// samples (oldest first, the newest at the decision). Never after `moved_ns`.
/// Allocation-free.
pub fn refine_start(samples: &[TrajectorySample], moved_ns: u64, config: &TimingConfig) -> u64 {
    let from = samples.partition_point(|s| s.t_ns < moved_ns.saturating_sub(seconds_ns(config.lookback_s)));
    let Some(first) = samples.get(from) else { return moved_ns };
    let ref_to = samples.partition_point(|s| s.t_ns < first.t_ns + seconds_ns(config.reference_s));
    let until = samples.partition_point(|s| s.t_ns <= moved_ns);
    if ref_to >= until {
        return moved_ns;
    }
    let Some(reference) = Reference::of(&samples[from..ref_to], config) else { return moved_ns };
    match (ref_to..until).find(|&j| reference.departs(&samples[j])) {
        Some(j) => samples[j - 1].t_ns.min(moved_ns),
        None => moved_ns,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    const DT_NS: u64 = 4_000_000;

    /// At rest with a little noise, then accelerating from `onset` on (or, reversed, coming
    /// to rest at it).
    fn samples(n: usize, moving: impl Fn(usize) -> bool) -> Vec<TrajectorySample> {
        (0..n)
            .map(|k| {
                let wiggle = if k % 2 == 0 { 0.003 } else { -0.003 };
                let a = if moving(k) { 0.3 } else { 0.0 };
                TrajectorySample {
                    t_ns: k as u64 * DT_NS,
                    imu_seq: k as u64,
                    dt_s: 0.004,
                    world_from_body: UnitQuaternion::identity(),
                    accel_world_m_s2: Vector3::zeros(),
                    accel_body_m_s2: Vector3::new(a + wiggle, 0.0, 9.81),
                    gyro_body_rad_s: Vector3::new(0.001, -wiggle, 0.0),
                    mag_body_ut: None,
                    velocity_m_s: Vector3::zeros(),
                    position_m: Vector3::zeros(),
                    still: false,
                }
            })
            .collect()
    }

    #[test]
    fn a_start_the_detector_dated_late_moves_to_the_first_departure() {
        let s = samples(300, |k| k >= 150);
        let c = TimingConfig::default();
        // The detector says 240; the last quiet sample is 149.
        assert_eq!(refine_start(&s, 240 * DT_NS, &c), 149 * DT_NS);
        // Never later than the detector.
        assert_eq!(refine_start(&s, 100 * DT_NS, &c), 100 * DT_NS);
        // No room for a reference before the detector's start: it stands.
        assert_eq!(refine_start(&s, 30 * DT_NS, &c), 30 * DT_NS);
    }

    #[test]
    fn a_stop_the_detector_dated_early_moves_to_after_the_last_departure() {
        let s = samples(300, |k| k < 120);
        let c = TimingConfig::default();
        assert_eq!(refine_stop(&s, 60 * DT_NS, &c), 120 * DT_NS);
        // Never earlier than the detector.
        assert_eq!(refine_stop(&s, 200 * DT_NS, &c), 200 * DT_NS);
        // Inside the reference: it stands.
        assert_eq!(refine_stop(&s, 290 * DT_NS, &c), 290 * DT_NS);
    }
}
