//! A scenario with its sensors: the IMU and LiDAR streams, the truth they follow, and the
//! two merged in time order as a recorder would have seen them.

use kestrel_method::Calibration;
use kestrel_types::{ImuSample, LidarScan, clock};

use crate::body::BodyState;
use crate::imu::{DeviceErrorParams, ImuDevice, ImuParams, ImuStream};
use crate::lidar::{LidarParams, LidarStream};
use crate::scenario::Scenario;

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

    /// The body's true state at every IMU sample time, with that sample's stamp.
    pub fn truth(&self) -> impl Iterator<Item = (u64, BodyState)> + '_ {
        let rate = self.config.imu.rate_hz;
        let duration = self.scenario.duration_s();
        (0u64..)
            .map(move |k| k as f64 / rate)
            .take_while(move |&t| t <= duration)
            .map(move |t| (self.config.base_stamp_ns + clock::s_to_ns(t), self.scenario.motion.state(t)))
    }

    /// Runs the whole scenario, handing every IMU sample and scan to `sink` in the order
    /// they become available (a scan when its last point is measured; the IMU first on a
    /// tie). Stops at the first error of `sink`.
    pub fn run<E>(&self, mut sink: impl FnMut(SimEvent<'_>) -> Result<(), E>) -> Result<(), E> {
        let mut imu = self.imu();
        let mut lidar = self.lidar();
        let mut scan = LidarScan::boxed();
        let mut next_imu = imu.next();
        let mut have_scan = lidar.next_scan(&mut scan);
        loop {
            let scan_ready_ns = have_scan.then(|| scan.stamp_ns + scan.duration_ns);
            match (&next_imu, scan_ready_ns) {
                (None, None) => return Ok(()),
                (Some(s), ready) if ready.is_none_or(|r| s.stamp_ns <= r) => {
                    sink(SimEvent::Imu(s))?;
                    next_imu = imu.next();
                }
                _ => {
                    sink(SimEvent::Scan(&scan))?;
                    have_scan = lidar.next_scan(&mut scan);
                }
            }
        }
    }
}
