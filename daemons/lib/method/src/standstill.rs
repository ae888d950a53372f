//! When the device is at rest: from LiDAR scans ([`lidar`], the paper's eq. 8–9), from the
//! IMU alone ([`imu`]), or from both together ([`StandstillMode::Both`]: still only while
//! both say so). [`StandstillDetector`] turns the per-sample verdicts into transitions with
//! the time the device actually stopped or started to move, which lies before the moment
//! the detector could tell; [`timing`] then dates them more sharply with the IMU.

pub mod imu;
pub mod lidar;
pub mod shoe;
pub mod timing;

use kestrel_types::{LidarScan, StandstillSource};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

pub use imu::{ImuStandstill, ImuStandstillConfig, ImuTest};
pub use lidar::{LidarStandstill, LidarStandstillConfig};
pub use shoe::ShoeConfig;
pub use timing::TimingConfig;

/// Which detector decides.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StandstillMode {
    /// The IMU variance detector.
    Imu,
    /// The LiDAR scan detector.
    Lidar,
    /// Still only while both are.
    Both,
}

impl StandstillMode {
    /// The source recorded in motion events.
    pub fn source(self) -> StandstillSource {
        match self {
            Self::Imu => StandstillSource::Imu,
            Self::Lidar => StandstillSource::Lidar,
            Self::Both => StandstillSource::Both,
        }
    }
}

/// Settings of standstill detection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StandstillConfig {
    /// Which detector decides.
    pub mode: StandstillMode,
    /// The LiDAR detector.
    pub lidar: LidarStandstillConfig,
    /// The IMU detector.
    pub imu: ImuStandstillConfig,
    /// Dating the deciding detector's transitions with the IMU.
    pub timing: TimingConfig,
}

impl Default for StandstillConfig {
    fn default() -> Self {
        Self {
            mode: StandstillMode::Lidar,
            lidar: LidarStandstillConfig::default(),
            imu: ImuStandstillConfig::default(),
            timing: TimingConfig::default(),
        }
    }
}

/// A change of state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transition {
    /// The device came to rest at `at_ns`.
    Began {
        /// When it stopped, ns.
        at_ns: u64,
    },
    /// The device started to move at `at_ns`.
    Ended {
        /// When it started, ns.
        at_ns: u64,
    },
}

/// Both detectors and the mode that combines them.
#[derive(Debug, Clone)]
pub struct StandstillDetector {
    mode: StandstillMode,
    imu: ImuStandstill,
    lidar: LidarStandstill,
    /// Each detector's verdict and the time it last changed, ns.
    imu_state: (bool, u64),
    lidar_state: (bool, u64),
    /// The IMU's veto of a LiDAR standstill (vertical motion the scans cannot see).
    veto: Veto,
    still: bool,
}

/// Averaging time of the veto's short and long mean of |a|, s.
const VETO_SHORT_S: f64 = 0.1;
const VETO_LONG_S: f64 = 5.0;
/// The veto holds this long after the means last disagreed, s: a climb's acceleration passes
/// through zero half-way up, which must not look like rest.
const VETO_HOLD_S: f64 = 1.0;

/// Refuses a LiDAR standstill while the specific force's magnitude departs from its recent
/// level: two exponential means of |a| (0.1 s and 5 s) further apart than a threshold, and
/// for [`VETO_HOLD_S`] after. When it lifts, rest is dated from the last disagreement.
#[derive(Debug, Clone)]
struct Veto {
    threshold_m_s2: f64,
    short: f64,
    long: f64,
    last_ns: Option<u64>,
    last_moving_ns: Option<u64>,
    /// Refusing, and since when (the first disagreement; when lifted, the last), ns.
    state: (bool, u64),
}

impl Veto {
    fn new(threshold_m_s2: f64) -> Self {
        Self { threshold_m_s2, short: 0.0, long: 0.0, last_ns: None, last_moving_ns: None, state: (false, 0) }
    }

    fn push(&mut self, t_ns: u64, accel_m_s2: &Vector3<f64>) {
        let a = accel_m_s2.norm();
        if !a.is_finite() || self.threshold_m_s2 <= 0.0 {
            return;
        }
        match self.last_ns {
            None => (self.short, self.long) = (a, a),
            Some(last) => {
                let dt = t_ns.saturating_sub(last) as f64 * 1e-9;
                self.short += (1.0 - (-dt / VETO_SHORT_S).exp()) * (a - self.short);
                self.long += (1.0 - (-dt / VETO_LONG_S).exp()) * (a - self.long);
            }
        }
        self.last_ns = Some(t_ns);
        if (self.short - self.long).abs() > self.threshold_m_s2 {
            self.last_moving_ns = Some(t_ns);
        }
        let refusing = self.last_moving_ns.is_some_and(|m| t_ns.saturating_sub(m) as f64 * 1e-9 < VETO_HOLD_S);
        match (self.state.0, refusing) {
            (false, true) => self.state = (true, t_ns),
            (true, false) => self.state = (false, self.last_moving_ns.unwrap_or(t_ns)),
            _ => {}
        }
    }
}

impl StandstillDetector {
    /// Both detectors, preallocated; `imu_noise_density` is the accelerometer's and gyro's
    /// white-noise density (m/s²/√Hz, rad/s/√Hz) when the calibration knows it.
    pub fn new(config: &StandstillConfig, gravity_m_s2: f64, imu_noise_density: Option<(f64, f64)>) -> Self {
        Self {
            mode: config.mode,
            imu: ImuStandstill::new(config.imu.clone(), gravity_m_s2, imu_noise_density),
            lidar: LidarStandstill::new(config.lidar.clone()),
            imu_state: (false, 0),
            lidar_state: (false, 0),
            veto: Veto::new(config.lidar.imu_veto_m_s2),
            still: false,
        }
    }

    /// The combined decision.
    pub fn is_still(&self) -> bool {
        self.still
    }

    /// The IMU detector's own verdict, whatever the mode (it reacts to a start within a
    /// few samples; the LiDAR's decision comes revolutions later).
    pub fn imu_is_still(&self) -> bool {
        self.imu_state.0
    }

    /// The mode in use.
    pub fn mode(&self) -> StandstillMode {
        self.mode
    }

    /// A gap in the IMU's data before the next sample (see [`ImuStandstill::gap`]).
    pub fn imu_gap(&mut self) {
        self.imu.gap();
    }

    /// Feeds a calibrated IMU sample (the IMU detector runs in every mode, so `Both` can
    /// switch over without a warm-up). Allocation-free.
    pub fn push_imu(&mut self, t_ns: u64, accel_m_s2: &Vector3<f64>, gyro_rad_s: &Vector3<f64>) -> Option<Transition> {
        let v = self.imu.push(t_ns, accel_m_s2, gyro_rad_s);
        if v.still != self.imu_state.0 {
            self.imu_state = (v.still, v.since_ns);
        }
        self.veto.push(t_ns, accel_m_s2);
        self.combine()
    }

    /// Feeds a LiDAR revolution. Allocation-free.
    pub fn push_scan(&mut self, scan: &LidarScan) -> Option<Transition> {
        let v = self.lidar.push(scan);
        if v.still != self.lidar_state.0 {
            self.lidar_state = (v.still, v.since_ns);
        }
        self.combine()
    }

    fn combine(&mut self) -> Option<Transition> {
        let (imu, lidar) = (self.imu_state, self.lidar_state);
        let (still, since) = match self.mode {
            StandstillMode::Imu => imu,
            StandstillMode::Lidar => lidar,
            StandstillMode::Both => {
                if imu.0 && lidar.0 {
                    (true, imu.1.max(lidar.1))
                } else if !imu.0 && !lidar.0 {
                    (false, imu.1.min(lidar.1))
                } else if !imu.0 {
                    imu
                } else {
                    lidar
                }
            }
        };
        // The scans' verdict is refused while the IMU sees vertical motion (the IMU test has
        // its own bound on |a|).
        let (still, since) = match self.veto.state {
            _ if !still || self.mode == StandstillMode::Imu => (still, since),
            (true, at) => (false, at),
            (false, at) => (true, since.max(at)),
        };
        if still == self.still {
            return None;
        }
        self.still = still;
        Some(if still { Transition::Began { at_ns: since } } else { Transition::Ended { at_ns: since } })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_mode_needs_both_and_stops_at_the_later_stop() {
        let config = StandstillConfig { mode: StandstillMode::Both, ..StandstillConfig::default() };
        let mut d = StandstillDetector::new(&config, 9.81, None);
        d.imu_state = (true, 100);
        assert_eq!(d.combine(), None);
        d.lidar_state = (true, 250);
        assert_eq!(d.combine(), Some(Transition::Began { at_ns: 250 }));
        d.imu_state = (false, 400);
        assert_eq!(d.combine(), Some(Transition::Ended { at_ns: 400 }));
        assert!(!d.is_still());
    }

    #[test]
    fn vertical_motion_that_the_scans_cannot_see_refuses_their_standstill() {
        let config = StandstillConfig::default();
        let mut d = StandstillDetector::new(&config, 9.81, None);
        d.lidar_state = (true, 0);
        let dt = 4_000_000u64;
        let g = |up: f64| Vector3::new(0.0, 0.0, 9.81 + up);
        let mut events = Vec::new();
        let mut t = 0;
        // 2 s at rest, a 0.5 s push of 0.6 m/s² upwards (a take-off), 2.5 s hovering.
        for k in 0..1250u64 {
            t = k * dt;
            let up = if (500..625).contains(&k) { 0.6 } else { 0.0 };
            events.extend(d.push_imu(t, &g(up), &Vector3::zeros()));
        }
        let push_s = 500.0 * dt as f64 * 1e-9;
        match events.as_slice() {
            [Transition::Began { at_ns: 0 }, Transition::Ended { at_ns: end }, Transition::Began { at_ns: again }] => {
                let (end_s, again_s) = (*end as f64 * 1e-9, *again as f64 * 1e-9);
                // Refused within 0.1 s of the push; rest again dated from the IMU's last
                // disagreement (0.1 s after the push ended), decided a second later.
                assert!(end_s > push_s && end_s < push_s + 0.1, "{end_s}");
                assert!(again_s > push_s + 0.5 && again_s < push_s + 0.7, "{again_s}");
            }
            other => panic!("{other:?}"),
        }
        assert!(d.is_still() && t > 0);
        // Off: the scans decide alone.
        let config = StandstillConfig {
            lidar: LidarStandstillConfig { imu_veto_m_s2: 0.0, ..LidarStandstillConfig::default() },
            ..StandstillConfig::default()
        };
        let mut d = StandstillDetector::new(&config, 9.81, None);
        d.lidar_state = (true, 0);
        let n = (0..1125u64)
            .filter_map(|k| d.push_imu(k * dt, &g(if (500..625).contains(&k) { 0.6 } else { 0.0 }), &Vector3::zeros()))
            .count();
        assert_eq!(n, 1);
    }

    #[test]
    fn imu_mode_reports_the_imu_stop_time() {
        let config = StandstillConfig { mode: StandstillMode::Imu, ..StandstillConfig::default() };
        let mut d = StandstillDetector::new(&config, 9.81, None);
        let g = Vector3::new(0.0, 0.0, 9.81);
        let mut began = None;
        for k in 0..200u64 {
            if let Some(t) = d.push_imu(1_000 + k * 2_500_000, &g, &Vector3::zeros()) {
                began = Some(t);
            }
        }
        assert_eq!(began, Some(Transition::Began { at_ns: 1_000 }));
    }
}
