//! Standstill from the IMU alone, for setups and data without a LiDAR (a foot-mounted IMU
//! stands still at every step). Two tests, and their union:
//! - `variance`: over a sliding window of the last `window_s` (0.1 s), the device is still
//!   while the accelerometer's spread (square root of the summed per-axis variance) and the
//!   gyro's RMS rate stay below their thresholds and the mean specific force is about g. The
//!   gyro uses RMS rather than variance: a steady turn has no variance but is motion. It finds
//!   the whole stance of a walk, but a run's stance is shorter than its window.
//! - `shoe`: the stance hypothesis optimal detector of the foot-mounted literature over a
//!   few samples (20 ms), scaled by the sensor's noise, with a threshold that follows the
//!   stance level of the last strides ([`super::shoe`]). It finds a run's stances, but only
//!   their quietest part.
//! - `either` (the default): still while either says so. On the real foot-mounted walks of
//!   `../shared/data` it is the only one that misses no walk's stances (docs/imu-standstill.md
//!   has the figures).
//!
//! `gyro_rms_rad_s` and `gravity_tolerance_m_s2` bound every test.
//!
//! Times: a standstill is decided when the window is full of still samples; the device
//! stopped at the window's first sample, which is the reported stop time. Motion is
//! reported `pre_motion_margin_s` before the first moving sample: the last instants before a
//! foot lifts off already move, below what the window resolves.

use kestrel_config::{Invalid, Validate, positive};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::shoe::{Limits, Shoe, ShoeConfig};

/// Which test decides.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ImuTest {
    /// The stance hypothesis optimal detector with a data-driven threshold.
    Shoe,
    /// The windowed variance and RMS-rate thresholds.
    Variance,
    /// Still while either test says so.
    Either,
}

/// Settings of the IMU detector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImuStandstillConfig {
    /// Which test decides.
    pub test: ImuTest,
    /// The SHOE test.
    pub shoe: ShoeConfig,
    /// Variance test: window length, s.
    pub window_s: f64,
    /// Variance test: most samples a window holds (preallocated); a faster IMU gets a
    /// shorter window.
    pub window_capacity: usize,
    /// Variance test: still while the accelerometer spread stays below this, m/s².
    pub accel_std_m_s2: f64,
    /// Still while the RMS angular rate stays below this, rad/s.
    pub gyro_rms_rad_s: f64,
    /// Still only while `| mean |a| − g |` stays below this, m/s².
    pub gravity_tolerance_m_s2: f64,
    /// Motion is reported this long before the first moving sample, s.
    pub pre_motion_margin_s: f64,
}

impl Default for ImuStandstillConfig {
    fn default() -> Self {
        Self {
            test: ImuTest::Either,
            shoe: ShoeConfig::default(),
            window_s: 0.1,
            window_capacity: 256,
            accel_std_m_s2: 0.4,
            gyro_rms_rad_s: 1.0,
            gravity_tolerance_m_s2: 1.0,
            pre_motion_margin_s: 0.0,
        }
    }
}

impl Validate for ImuStandstillConfig {
    /// The first key that is out of range, with the reason.
    fn validate(&self) -> Result<(), Invalid> {
        positive(&[("window_s", self.window_s)])?;
        if !(2..=1_000_000).contains(&self.window_capacity) {
            return Err(Invalid::new("window_capacity", "must be between 2 and 1000000"));
        }
        positive(&[
            ("accel_std_m_s2", self.accel_std_m_s2),
            ("gyro_rms_rad_s", self.gyro_rms_rad_s),
            ("gravity_tolerance_m_s2", self.gravity_tolerance_m_s2),
        ])?;
        if !(self.pre_motion_margin_s.is_finite() && self.pre_motion_margin_s >= 0.0) {
            return Err(Invalid::new("pre_motion_margin_s", "must be a non-negative number"));
        }
        self.shoe.validate().map_err(|e| e.within("shoe"))
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct Entry {
    t_ns: u64,
    accel: Vector3<f64>,
    gyro: Vector3<f64>,
}

/// What one sample showed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuVerdict {
    /// Standstill according to this sample.
    pub still: bool,
    /// When the device stopped (for a new standstill) or started to move (for a new
    /// motion), ns; otherwise the sample's time.
    pub since_ns: u64,
}

/// The IMU detector. Allocates its ring once, at construction.
#[derive(Debug, Clone)]
pub struct ImuStandstill {
    config: ImuStandstillConfig,
    gravity_m_s2: f64,
    ring: Vec<Entry>,
    head: usize,
    len: usize,
    still: bool,
    variance_still: bool,
    shoe_still: bool,
    /// A standstill has ended.
    moved: bool,
    shoe: Box<Shoe>,
}

impl ImuStandstill {
    /// A detector with nothing seen yet; `noise_density` is the accelerometer's and the
    /// gyro's white-noise density (m/s²/√Hz, rad/s/√Hz) when the calibration knows it.
    pub fn new(config: ImuStandstillConfig, gravity_m_s2: f64, noise_density: Option<(f64, f64)>) -> Self {
        let limits = Limits {
            gyro_rms_rad_s: config.gyro_rms_rad_s,
            gravity_tolerance_m_s2: config.gravity_tolerance_m_s2,
            gravity_m_s2,
        };
        Self {
            ring: vec![Entry::default(); config.window_capacity],
            head: 0,
            len: 0,
            still: false,
            variance_still: false,
            shoe_still: false,
            moved: false,
            gravity_m_s2,
            shoe: Box::new(Shoe::new(config.shoe.clone(), limits, noise_density)),
            config,
        }
    }

    /// The current decision.
    pub fn is_still(&self) -> bool {
        self.still
    }

    fn entry(&self, i: usize) -> &Entry {
        // i = 0 is the oldest.
        let cap = self.ring.len();
        &self.ring[(self.head + cap - self.len + i) % cap]
    }

    /// A gap in the IMU's data: the windows start again with the next sample, so no
    /// decision rests on samples from both sides of the gap (two samples that happen to
    /// agree across it looked like rest).
    pub fn gap(&mut self) {
        self.len = 0;
        self.shoe.gap();
    }

    /// Feeds one calibrated sample (body frame, m/s² and rad/s). Allocation-free.
    pub fn push(&mut self, t_ns: u64, accel_m_s2: &Vector3<f64>, gyro_rad_s: &Vector3<f64>) -> ImuVerdict {
        let v = match self.config.test {
            ImuTest::Shoe => self.push_shoe(t_ns, accel_m_s2, gyro_rad_s),
            ImuTest::Variance => self.push_variance(t_ns, accel_m_s2, gyro_rad_s),
            ImuTest::Either => {
                let (was_v, was_s) = (self.variance_still, self.shoe_still);
                let v = self.push_variance(t_ns, accel_m_s2, gyro_rad_s);
                let s = self.push_shoe(t_ns, accel_m_s2, gyro_rad_s);
                // The variance test's limits are a foot's stance: they count in a gait, and for
                // the still start (before any motion nothing tells a foot from a body, and the
                // long window dates the start's end, which the whole walk's biases rest on).
                let variance_counts = self.shoe.in_gait() || !self.moved;
                let still = (v.still && variance_counts) || s.still;
                let since_ns = if still && !self.still {
                    // The test that turned still dates the stop.
                    if v.still && !was_v {
                        v.since_ns
                    } else if s.still && !was_s {
                        s.since_ns
                    } else {
                        t_ns
                    }
                } else if !still && self.still {
                    // The later start of the tests that were still until now.
                    let v_start = (was_v && !v.still).then_some(v.since_ns);
                    let s_start = (was_s && !s.still).then_some(s.since_ns);
                    v_start.into_iter().chain(s_start).max().unwrap_or(t_ns)
                } else {
                    t_ns
                };
                ImuVerdict { still, since_ns }
            }
        };
        self.moved |= self.still && !v.still;
        self.still = v.still;
        v
    }

    fn push_shoe(&mut self, t_ns: u64, accel_m_s2: &Vector3<f64>, gyro_rad_s: &Vector3<f64>) -> ImuVerdict {
        let v = self.shoe.push(t_ns, accel_m_s2, gyro_rad_s);
        let since_ns = if v.still && !self.shoe_still {
            v.window_start_ns
        } else if !v.still && self.shoe_still {
            v.previous_ns.saturating_sub((self.config.pre_motion_margin_s * 1e9) as u64)
        } else {
            t_ns
        };
        self.shoe_still = v.still;
        ImuVerdict { still: v.still, since_ns }
    }

    fn push_variance(&mut self, t_ns: u64, accel_m_s2: &Vector3<f64>, gyro_rad_s: &Vector3<f64>) -> ImuVerdict {
        let cap = self.ring.len();
        self.ring[self.head] = Entry { t_ns, accel: *accel_m_s2, gyro: *gyro_rad_s };
        self.head = (self.head + 1) % cap;
        self.len = (self.len + 1).min(cap);
        let window_ns = (self.config.window_s * 1e9) as u64;
        // Drop samples older than the window, but keep the one that spans its start, so a
        // full window really covers `window_s`.
        while self.len > 2 && t_ns.saturating_sub(self.entry(1).t_ns) >= window_ns {
            self.len -= 1;
        }
        let full = t_ns.saturating_sub(self.entry(0).t_ns) >= window_ns || self.len == cap;
        let n = self.len as f64;
        let (mut sum_a, mut sum_w2) = (Vector3::zeros(), 0.0);
        for i in 0..self.len {
            let e = self.entry(i);
            sum_a += e.accel;
            sum_w2 += e.gyro.norm_squared();
        }
        let mean_a = sum_a / n;
        let mut var_a = 0.0;
        for i in 0..self.len {
            var_a += (self.entry(i).accel - mean_a).norm_squared();
        }
        let accel_std = (var_a / n).sqrt();
        let gyro_rms = (sum_w2 / n).sqrt();
        let sample_still = accel_std < self.config.accel_std_m_s2
            && gyro_rms < self.config.gyro_rms_rad_s
            && (mean_a.norm() - self.gravity_m_s2).abs() < self.config.gravity_tolerance_m_s2;
        let still = full && sample_still;
        let since_ns = if still && !self.variance_still {
            self.entry(0).t_ns
        } else if !still && self.variance_still {
            let margin_ns = (self.config.pre_motion_margin_s * 1e9) as u64;
            let previous = if self.len >= 2 { self.entry(self.len - 2).t_ns } else { t_ns };
            previous.saturating_sub(margin_ns)
        } else {
            t_ns
        };
        self.variance_still = still;
        ImuVerdict { still, since_ns }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn still_once_a_full_window_is_quiet_and_moving_at_the_first_jolt() {
        let mut d = ImuStandstill::new(
            ImuStandstillConfig { test: ImuTest::Variance, pre_motion_margin_s: 0.0, ..ImuStandstillConfig::default() },
            9.81,
            None,
        );
        let g = Vector3::new(0.0, 0.0, 9.81);
        let dt = 2_500_000u64; // 400 Hz
        let mut first_still = None;
        for k in 0..200u64 {
            let v = d.push(k * dt, &g, &Vector3::new(0.01, 0.0, 0.0));
            if v.still && first_still.is_none() {
                first_still = Some((k, v.since_ns));
            }
        }
        let (k, since) = first_still.expect("becomes still");
        assert_eq!(k, 40, "0.1 s at 400 Hz");
        assert_eq!(since, 0);
        let v = d.push(200 * dt, &(g + Vector3::new(8.0, 0.0, 0.0)), &Vector3::zeros());
        assert!(!v.still);
        assert_eq!(v.since_ns, 199 * dt);
    }

    #[test]
    fn a_steady_turn_is_not_a_standstill() {
        for test in [ImuTest::Shoe, ImuTest::Variance] {
            let mut d = ImuStandstill::new(ImuStandstillConfig { test, ..ImuStandstillConfig::default() }, 9.81, None);
            let g = Vector3::new(0.0, 0.0, 9.81);
            let v = (0..400u64).map(|k| d.push(k * 2_500_000, &g, &Vector3::new(0.0, 0.0, 1.5))).last();
            assert!(!v.expect("pushed").still, "{test:?}");
        }
    }
}
