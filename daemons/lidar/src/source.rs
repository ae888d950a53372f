//! Where revolutions come from: the [`LidarSource`] trait and the sources the daemon has.

use kestrel_drivers::ld06::Ld06Decoder;
use kestrel_drivers::link::LinkState;
use kestrel_drivers::serial::{SerialLink, SerialSource};
use kestrel_drivers::ydlidar::YdlidarDecoder;
use kestrel_drivers::{ArrivalClock, ParseStats, StreamDecoder};
use kestrel_types::LidarScan;

use crate::config::{LidarConfig, SourceKind};

/// How a source is doing, for `lidar/health`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SourceStatus {
    /// Device link state.
    pub link: LinkState,
    /// Parser counters (totals).
    pub stats: ParseStats,
    /// Times the device was reopened.
    pub reconnects: u64,
}

/// A source of revolutions.
pub trait LidarSource {
    /// Waits at most about 50 ms for data and hands every completed revolution to `out`
    /// (its `seq` is set by the daemon). Never fails: device trouble is absorbed, counted
    /// and visible in [`LidarSource::status`].
    fn poll(&mut self, out: &mut dyn FnMut(&LidarScan));
    /// Link state and counters.
    fn status(&self) -> SourceStatus;
    /// A short name for logs and health, e.g. `ydlidar:/dev/ttyUSB0`.
    fn name(&self) -> &str;
}

impl<D: StreamDecoder<Item = LidarScan>> LidarSource for SerialSource<D> {
    fn poll(&mut self, out: &mut dyn FnMut(&LidarScan)) {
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

/// The source `config` asks for.
pub fn open_source(config: &LidarConfig) -> Box<dyn LidarSource> {
    let baud = config.baud();
    let name = format!("{}:{}", config.source.name(), config.serial.port.display());
    let link = SerialLink::new(config.serial.clone(), baud);
    let clock = ArrivalClock::for_baud(baud);
    match config.source {
        SourceKind::Ydlidar => Box::new(SerialSource::new(name, link, YdlidarDecoder::new(config.ydlidar, clock))),
        SourceKind::Ld06 => Box::new(SerialSource::new(name, link, Ld06Decoder::new(config.ld06, clock))),
    }
}
