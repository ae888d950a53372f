//! A scenario with its sensors: the IMU and LiDAR streams, the truth they follow, and the
//! two merged in time order as a recorder would have seen them.

use kestrel_method::Calibration;
use kestrel_types::{ImuSample, LidarScan, RangeSample, clock};

use crate::body::BodyState;
use crate::imu::{DeviceErrorParams, ImuDevice, ImuParams, ImuStream};
use crate::lidar::{LidarParams, LidarStream};
use crate::rangefinder::{RangeStream, RangefinderParams};
use crate::scenario::{Scenario, ScenarioName};

/// Scenario time 0 is this stamp in offline runs (a live run uses the clock's now). Not 0,
/// which readers may take for "unset".
pub const DEFAULT_BASE_STAMP_NS: u64 = 1_000_000_000;

/// Everything that makes one run: seeds, device and sensor models.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// Seed of the noise (`--seed`).
    pub seed: u64,
    /// Number of the simulated IMU whose systematic errors are used (`--device`).
    pub device: u64,
    /// The IMU's sampling and noise.
    pub imu: ImuParams,
    /// The spread of systematic errors among devices.
    pub device_errors: DeviceErrorParams,
    /// The LiDAR.
    pub lidar: LidarParams,
    /// The downward rangefinder.
    pub rangefinder: RangefinderParams,
    /// Stamp of scenario time 0, ns.
    pub base_stamp_ns: u64,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            device: 1,
            imu: ImuParams::default(),
            device_errors: DeviceErrorParams::default(),
            lidar: LidarParams::default(),
            rangefinder: RangefinderParams::default(),
            base_stamp_ns: DEFAULT_BASE_STAMP_NS,
        }
    }
}

/// One sample of the merged stream.
#[derive(Debug)]
pub enum SimEvent<'a> {
    /// An IMU sample, available at its stamp.
    Imu(&'a ImuSample),
    /// A complete revolution, available at the stamp of its last point.
    Scan(&'a LidarScan),
    /// A rangefinder distance, available at its stamp.
    Range(&'a RangeSample),
}

/// A scenario, a device and seeds: a reproducible run.
#[derive(Debug, Clone)]
pub struct Simulation {
    scenario: Scenario,
    config: SimConfig,
    device: ImuDevice,
}

impl Simulation {
    /// A run of `scenario` with `config`.
    pub fn new(scenario: Scenario, config: SimConfig) -> Self {
        let device = ImuDevice::simulated(config.device, &config.device_errors);
        Self { scenario, config, device }
    }

    /// A run with an explicit device (e.g. an ideal one for tests).
    pub fn with_device(scenario: Scenario, config: SimConfig, device: ImuDevice) -> Self {
        Self { scenario, config, device }
    }

    /// The scenario.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// The simulated IMU.
    pub fn device(&self) -> &ImuDevice {
        &self.device
    }

    /// The calibration that undoes the device's systematic errors exactly: what
    /// `kestrel calibrate` should find.
    pub fn truth_calibration(&self) -> &Calibration {
        self.device.calibration()
    }

    /// The IMU's samples from the start.
    pub fn imu(&self) -> ImuStream {
        ImuStream::new(
            self.scenario.motion.clone(),
            self.config.imu.clone(),
            self.device.clone(),
            self.config.seed,
            self.config.base_stamp_ns,
        )
    }

    /// The LiDAR's revolutions from the start.
    pub fn lidar(&self) -> LidarStream {
        LidarStream::new(
            self.scenario.motion.clone(),
            self.scenario.world.clone(),
            self.config.lidar.clone(),
            self.config.seed,
            self.config.base_stamp_ns,
        )
    }

    /// The rangefinder's samples from the start, when the device carries one
    /// (`[sim.rangefinder] enabled`, unset: the drone does).
    pub fn rangefinder(&self) -> Option<RangeStream> {
        let carried = self.config.rangefinder.enabled.unwrap_or(self.scenario.name == ScenarioName::Drone);
        carried.then(|| self.rangefinder_stream())
    }

    /// The rangefinder's samples from the start, whether or not the device carries one.
    pub fn rangefinder_stream(&self) -> RangeStream {
        RangeStream::new(
            self.scenario.motion.clone(),
            self.scenario.world.clone(),
            self.config.rangefinder.clone(),
            self.config.seed,
            self.config.base_stamp_ns,
        )
    }

    /// The body's true state at every IMU sample time, with that sample's stamp.
    pub fn truth(&self) -> impl Iterator<Item = (u64, BodyState)> + '_ {
        let rate = self.config.imu.rate_hz;
        let duration = self.scenario.duration_s();
        (0u64..)
            .map(move |k| k as f64 / rate)
            .take_while(move |&t| t <= duration)
            .map(move |t| (self.config.base_stamp_ns + clock::s_to_ns(t), self.scenario.motion.state(t)))
    }

    /// Runs the whole scenario, handing every IMU sample, scan and rangefinder sample to
    /// `sink` in the order they become available (a scan when its last point is measured;
    /// on a tie the IMU first, then the rangefinder). Stops at the first error of `sink`.
    pub fn run<E>(&self, mut sink: impl FnMut(SimEvent<'_>) -> Result<(), E>) -> Result<(), E> {
        let mut imu = self.imu();
        let mut lidar = self.lidar();
        let mut ranges = self.rangefinder();
        let mut scan = LidarScan::boxed();
        let mut next_imu = imu.next();
        let mut have_scan = lidar.next_scan(&mut scan);
        let mut next_range = ranges.as_mut().and_then(Iterator::next);
        loop {
            let scan_ns = have_scan.then(|| scan.stamp_ns + scan.duration_ns);
            let imu_ns = next_imu.as_ref().map(|s| s.stamp_ns);
            let range_ns = next_range.as_ref().map(|s| s.stamp_ns);
            let first = |a: Option<u64>, b: Option<u64>| a.is_some_and(|a| b.is_none_or(|b| a <= b));
            if first(imu_ns, range_ns.into_iter().chain(scan_ns).min()) {
                let Some(s) = next_imu.as_ref() else { unreachable!("imu_ns is set") };
                sink(SimEvent::Imu(s))?;
                next_imu = imu.next();
            } else if first(range_ns, scan_ns) {
                let Some(s) = next_range.as_ref() else { unreachable!("range_ns is set") };
                sink(SimEvent::Range(s))?;
                next_range = ranges.as_mut().and_then(Iterator::next);
            } else if scan_ns.is_some() {
                sink(SimEvent::Scan(&scan))?;
                have_scan = lidar.next_scan(&mut scan);
            } else {
                return Ok(());
            }
        }
    }
}
