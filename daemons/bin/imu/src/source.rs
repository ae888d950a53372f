//! The source the configuration asks for.

use std::time::Duration;

use kestrel_acquisition::Source;
use kestrel_acquisition::replay::ReplaySource;
use kestrel_acquisition::sim::SimSource;
use kestrel_drivers::ArrivalClock;
use kestrel_drivers::link::StreamSource;
use kestrel_drivers::mavlink_imu::MavlinkImuDecoder;
use kestrel_drivers::serial::{SerialLink, SerialSource};
use kestrel_drivers::udp::UdpLink;
use kestrel_drivers::usb::{PhidgetsLink, PhidgetsSource};
use kestrel_drivers::witmotion::WitmotionDecoder;
use kestrel_sim::looping::LiveImu;
use kestrel_types::ImuSample;

use crate::config::{ImuConfig, SourceKind};

/// The source `config` asks for. A configuration that passed validation always opens (the
/// device itself may still be absent: that is reported, and retried, by the source).
pub fn open_source(config: &ImuConfig) -> Result<Box<dyn Source<ImuSample>>, String> {
    let baud = config.baud();
    let name = format!("{}:{}", config.source.name(), config.serial.port.display());
    let serial = || SerialLink::new(config.serial.clone(), baud);
    let clock = ArrivalClock::for_baud(baud);
    Ok(match config.source {
        SourceKind::Sim => Box::new(SimSource::<LiveImu>::new(&config.sim).map_err(|e| format!("sim.scenario: {e}"))?),
        SourceKind::Replay => Box::new(ReplaySource::new::<ImuSample>(&config.replay)),
        SourceKind::Witmotion => {
            Box::new(SerialSource::new(name, serial(), WitmotionDecoder::new(config.witmotion, clock)))
        }
        SourceKind::Mavlink => match config.udp.listen_addr() {
            Some(listen) => {
                let link = UdpLink::new(listen, Duration::from_millis(config.udp.silence_timeout_ms));
                // A datagram arrives whole: every byte of it at the time it was read.
                let clock = ArrivalClock::with_byte_ns(0);
                Box::new(StreamSource::new(
                    format!("mavlink:udp:{listen}"),
                    link,
                    MavlinkImuDecoder::new(config.mavlink, clock),
                ))
            }
            None => Box::new(SerialSource::new(name, serial(), MavlinkImuDecoder::new(config.mavlink, clock))),
        },
        SourceKind::Phidgets => {
            let p = &config.phidgets;
            let serial_number = (!p.serial_number.is_empty()).then(|| p.serial_number.clone());
            let link = PhidgetsLink::new(serial_number, Duration::from_millis(p.silence_timeout_ms));
            Box::new(PhidgetsSource::new(link, (p.sample_period_ms * 1e6) as u64))
        }
    })
}
