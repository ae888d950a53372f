//! Where revolutions come from: the [`LidarSource`] trait and the sources the daemon has.

use kestrel_drivers::ld06::Ld06Decoder;
use kestrel_drivers::link::LinkState;
use kestrel_drivers::serial::{SerialLink, SerialSource};
use kestrel_drivers::ydlidar::YdlidarDecoder;
use kestrel_drivers::{ArrivalClock, ParseStats, StreamDecoder};
use std::time::Duration;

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
        SourceKind::Sim => match config.sim.looping() {
            Ok(looping) => Box::new(SimSource::new(looping, format!("sim:{}", config.sim.scenario))),
            // Validation rejects unknown scenarios before the source is opened.
            Err(e) => unreachable!("validated scenario name: {e:?}"),
        },
        SourceKind::Replay => Box::new(ReplaySource::new(&config.replay)),
        SourceKind::Ydlidar => Box::new(SerialSource::new(name, link, YdlidarDecoder::new(config.ydlidar, clock))),
        SourceKind::Ld06 => Box::new(SerialSource::new(name, link, Ld06Decoder::new(config.ld06, clock))),
    }
}

/// The simulator, live (`source = "sim"`): the configured scenario, repeating.
pub struct SimSource {
    live: kestrel_sim::looping::LiveLidar,
    name: String,
    revolutions: u64,
}

impl SimSource {
    /// A live simulation.
    pub fn new(looping: kestrel_sim::looping::Looping, name: String) -> Self {
        Self { live: kestrel_sim::looping::LiveLidar::new(looping), name, revolutions: 0 }
    }
}

impl LidarSource for SimSource {
    fn poll(&mut self, out: &mut dyn FnMut(&LidarScan)) {
        let mut n = 0;
        let next = self.live.poll(&mut |s| {
            out(s);
            n += 1;
        });
        self.revolutions += n;
        kestrel_runtime::pace::sleep_until(next, Duration::from_millis(50));
    }
    fn status(&self) -> SourceStatus {
        SourceStatus { link: LinkState::Receiving, stats: ParseStats { frames_ok: self.revolutions, ..ParseStats::default() }, reconnects: 0 }
    }
    fn name(&self) -> &str {
        &self.name
    }
}

/// A recording played at its recorded pace (`source = "replay"`).
pub struct ReplaySource {
    player: Option<kestrel_recorder::Player>,
    name: String,
    revolutions: u64,
}

impl ReplaySource {
    /// Plays the scans of `config.file`; a file that cannot be opened is reported and the
    /// source stays idle (the daemon keeps running and says so in its health).
    pub fn new(config: &kestrel_recorder::player::ReplayConfig) -> Self {
        let name = format!("replay:{}", config.file.display());
        let player = match kestrel_recorder::Player::open(&config.file, kestrel_types::Topic::LidarScan, config.rate) {
            Ok(p) => Some(p),
            Err(e) => {
                tracing::error!("cannot replay: {e}");
                None
            }
        };
        Self { player, name, revolutions: 0 }
    }
}

impl LidarSource for ReplaySource {
    fn poll(&mut self, out: &mut dyn FnMut(&LidarScan)) {
        let Some(player) = &mut self.player else {
            std::thread::sleep(Duration::from_millis(50));
            return;
        };
        let mut n = 0;
        let next = player.poll(&mut |s| {
            if let kestrel_recorder::Sample::Scan(scan) = s {
                out(scan);
                n += 1;
            }
        });
        self.revolutions += n;
        match next {
            Ok(kestrel_recorder::Next::At(t)) => kestrel_runtime::pace::sleep_until(t, Duration::from_millis(50)),
            Ok(kestrel_recorder::Next::Finished) => {
                tracing::info!(revolutions = self.revolutions, "the recording is over; idle until stopped");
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
        SourceStatus { link, stats: ParseStats { frames_ok: self.revolutions, ..ParseStats::default() }, reconnects: 0 }
    }
    fn name(&self) -> &str {
        &self.name
    }
}
