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
    still: bool,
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
