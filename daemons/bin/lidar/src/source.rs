//! The source the configuration asks for.

use kestrel_acquisition::Source;
use kestrel_acquisition::replay::ReplaySource;
use kestrel_acquisition::sim::SimSource;
use kestrel_drivers::ArrivalClock;
use kestrel_drivers::ld06::Ld06Decoder;
use kestrel_drivers::serial::{SerialLink, SerialSource};
use kestrel_drivers::ydlidar::YdlidarDecoder;
use kestrel_sim::looping::LiveLidar;
use kestrel_types::LidarScan;

use crate::config::{LidarConfig, SourceKind};

/// The source `config` asks for. A configuration that passed validation always opens (the
/// device itself may still be absent: that is reported, and retried, by the source).
pub fn open_source(config: &LidarConfig) -> Result<Box<dyn Source<LidarScan>>, String> {
    let baud = config.baud();
    let name = format!("{}:{}", config.source.name(), config.serial.port.display());
    let link = || SerialLink::new(config.serial.clone(), baud);
    let clock = ArrivalClock::for_baud(baud);
    Ok(match config.source {
        SourceKind::Sim => {
            Box::new(SimSource::<LiveLidar>::new(&config.sim).map_err(|e| format!("sim.scenario: {e}"))?)
        }
        SourceKind::Replay => Box::new(ReplaySource::new::<LidarScan>(&config.replay)),
        SourceKind::Ydlidar => Box::new(SerialSource::new(name, link(), YdlidarDecoder::new(config.ydlidar, clock))),
        SourceKind::Ld06 => Box::new(SerialSource::new(name, link(), Ld06Decoder::new(config.ld06, clock))),
    })
}
