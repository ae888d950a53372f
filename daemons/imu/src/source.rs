//! Where samples come from: the [`ImuSource`] trait and the sources the daemon has.

use std::time::Duration;

use kestrel_drivers::link::LinkState;
use kestrel_drivers::mavlink_imu::MavlinkImuDecoder;
use kestrel_drivers::serial::{SerialLink, SerialSource};
use kestrel_drivers::usb::{PhidgetsLink, PhidgetsSource};
use kestrel_drivers::witmotion::WitmotionDecoder;
use kestrel_drivers::{ArrivalClock, ParseStats, StreamDecoder};
use kestrel_types::ImuSample;

use crate::config::{ImuConfig, SourceKind};

/// How a source is doing, for `imu/health`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SourceStatus {
    /// Device link state.
    pub link: LinkState,
    /// Parser counters (totals).
    pub stats: ParseStats,
    /// Times the device was reopened.
    pub reconnects: u64,
}

/// A source of IMU samples.
pub trait ImuSource {
    /// Waits at most about 100 ms for data and hands every sample to `out` (its `seq` is
    /// set by the daemon). Never fails: device trouble is absorbed, counted and visible in
    /// [`ImuSource::status`].
    fn poll(&mut self, out: &mut dyn FnMut(&ImuSample));
    /// Link state and counters.
    fn status(&self) -> SourceStatus;
    /// A short name for logs and health, e.g. `witmotion:/dev/ttyUSB0`.
    fn name(&self) -> &str;
}

impl<D: StreamDecoder<Item = ImuSample>> ImuSource for SerialSource<D> {
    fn poll(&mut self, out: &mut dyn FnMut(&ImuSample)) {
        SerialSource::poll(self, out);
    }
    fn status(&self) -> SourceStatus {
        let (link, stats, reconnects) = SerialSource::status(self);
        SourceStatus { link, stats, reconnects }
    }
    fn name(&self) -> &str {
        SerialSource::name(self)
    }
}

impl ImuSource for PhidgetsSource {
    fn poll(&mut self, out: &mut dyn FnMut(&ImuSample)) {
        PhidgetsSource::poll(self, out);
    }
    fn status(&self) -> SourceStatus {
        let (link, stats, reconnects) = PhidgetsSource::status(self);
        SourceStatus { link, stats, reconnects }
    }
    fn name(&self) -> &str {
        PhidgetsSource::name(self)
    }
}

/// The source `config` asks for.
pub fn open_source(config: &ImuConfig) -> Box<dyn ImuSource> {
    let baud = config.baud();
    let name = format!("{}:{}", config.source.name(), config.serial.port.display());
    let serial = || SerialLink::new(config.serial.clone(), baud);
    let clock = ArrivalClock::for_baud(baud);
    match config.source {
        SourceKind::Witmotion => Box::new(SerialSource::new(name, serial(), WitmotionDecoder::new(config.witmotion, clock))),
        SourceKind::Mavlink => Box::new(SerialSource::new(name, serial(), MavlinkImuDecoder::new(config.mavlink, clock))),
        SourceKind::Phidgets => {
            let p = &config.phidgets;
            let serial_number = (!p.serial_number.is_empty()).then(|| p.serial_number.clone());
            let link = PhidgetsLink::new(serial_number, Duration::from_millis(p.silence_timeout_ms));
            Box::new(PhidgetsSource::new(link, (p.sample_period_ms * 1e6) as u64))
        }
    }
}
