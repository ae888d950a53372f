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
        SourceKind::Sim => match config.sim.looping() {
            Ok(looping) => Box::new(SimSource::new(looping, format!("sim:{}", config.sim.scenario))),
            // Validation rejects unknown scenarios before the source is opened.
            Err(e) => unreachable!("validated scenario name: {e:?}"),
        },
        SourceKind::Replay => Box::new(ReplaySource::new(&config.replay)),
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

/// The simulator, live (`source = "sim"`): the configured scenario, repeating.
pub struct SimSource {
    live: kestrel_sim::looping::LiveImu,
    name: String,
    samples: u64,
}

impl SimSource {
    /// A live simulation.
    pub fn new(looping: kestrel_sim::looping::Looping, name: String) -> Self {
        Self { live: kestrel_sim::looping::LiveImu::new(looping), name, samples: 0 }
    }
}

impl ImuSource for SimSource {
    fn poll(&mut self, out: &mut dyn FnMut(&ImuSample)) {
        let mut n = 0;
        let next = self.live.poll(&mut |s| {
            out(s);
            n += 1;
        });
        self.samples += n;
        kestrel_runtime::pace::sleep_until(next, Duration::from_millis(100));
    }
    fn status(&self) -> SourceStatus {
        SourceStatus { link: LinkState::Receiving, stats: ParseStats { frames_ok: self.samples, ..ParseStats::default() }, reconnects: 0 }
    }
    fn name(&self) -> &str {
        &self.name
    }
}

/// A recording played at its recorded pace (`source = "replay"`).
pub struct ReplaySource {
    player: Option<kestrel_recorder::Player>,
    name: String,
    samples: u64,
}

impl ReplaySource {
    /// Plays the IMU samples of `config.file`; a file that cannot be opened is reported and
    /// the source stays idle (the daemon keeps running and says so in its health).
    pub fn new(config: &kestrel_recorder::player::ReplayConfig) -> Self {
        let name = format!("replay:{}", config.file.display());
        let player = match kestrel_recorder::Player::open(&config.file, kestrel_types::Topic::ImuRaw, config.rate) {
            Ok(p) => Some(p),
            Err(e) => {
                tracing::error!("cannot replay: {e}");
                None
            }
        };
        Self { player, name, samples: 0 }
    }
}

impl ImuSource for ReplaySource {
    fn poll(&mut self, out: &mut dyn FnMut(&ImuSample)) {
        let Some(player) = &mut self.player else {
            std::thread::sleep(Duration::from_millis(100));
            return;
        };
        let mut n = 0;
        let next = player.poll(&mut |s| {
            if let kestrel_recorder::Sample::Imu(sample) = s {
                out(sample);
                n += 1;
            }
        });
        self.samples += n;
        match next {
            Ok(kestrel_recorder::Next::At(t)) => kestrel_runtime::pace::sleep_until(t, Duration::from_millis(100)),
            Ok(kestrel_recorder::Next::Finished) => {
                tracing::info!(samples = self.samples, "the recording is over; idle until stopped");
                self.player = None;
            }
            Err(e) => {
                tracing::error!("replay stopped: {e}");
                self.player = None;
            }
        }
    }
    fn status(&self) -> SourceStatus {
        let link = if self.player.is_some() { LinkState::Receiving } else { LinkState::Closed };
        SourceStatus { link, stats: ParseStats { frames_ok: self.samples, ..ParseStats::default() }, reconnects: 0 }
    }
    fn name(&self) -> &str {
        &self.name
    }
}
