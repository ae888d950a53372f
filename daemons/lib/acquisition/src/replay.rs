//! A recording as a source (`source = "replay"`): one topic played at its recorded pace,
//! payloads (stamps included) as recorded, once.

use std::time::Duration;

use kestrel_drivers::ParseStats;
use kestrel_drivers::link::LinkState;
pub use kestrel_recording::player::ReplayConfig;
use kestrel_recording::{Next, Player};
use kestrel_types::{IMU_RAW, ImuSample, LIDAR_SCAN, LidarScan, RANGE_DOWN, RangeSample, SamplePayload, SampleTopic};

use crate::{Source, SourceStatus};

/// Which recorded samples a source of `Self` plays.
pub trait Replayed: SamplePayload {
    /// The topic played.
    const TOPIC: SampleTopic<Self>;
}

impl Replayed for ImuSample {
    const TOPIC: SampleTopic<Self> = IMU_RAW;
}

impl Replayed for LidarScan {
    const TOPIC: SampleTopic<Self> = LIDAR_SCAN;
}

impl Replayed for RangeSample {
    const TOPIC: SampleTopic<Self> = RANGE_DOWN;
}

/// A recording played at its recorded pace.
pub struct ReplaySource {
    player: Option<Player>,
    name: String,
    played: u64,
}

impl ReplaySource {
    /// Plays the `T` samples of `config.file`; a file that cannot be opened is reported and
    /// the source stays idle (the daemon keeps running and says so in its health).
    pub fn new<T: Replayed>(config: &ReplayConfig) -> Self {
        let name = format!("replay:{}", config.file.display());
        let player = match Player::open(&config.file, T::TOPIC.topic(), config.rate) {
            Ok(p) => Some(p),
            Err(e) => {
                tracing::error!("cannot replay: {e}");
                None
            }
        };
        Self { player, name, played: 0 }
    }
}

impl<T: Replayed> Source<T> for ReplaySource {
    fn poll(&mut self, out: &mut dyn FnMut(&T)) {
        let Some(player) = &mut self.player else {
            std::thread::sleep(Duration::from_millis(50));
            return;
        };
        let mut n = 0;
        let next = player.poll(&mut |s| {
            if let Some(sample) = T::TOPIC.get(s.as_ref()) {
                out(sample);
                n += 1;
            }
        });
        self.played += n;
        match next {
            Ok(Next::At(t)) => kestrel_runtime::pace::sleep_until(t, Duration::from_millis(50)),
            Ok(Next::Finished) => {
                tracing::info!(played = self.played, "the recording is over; idle until stopped");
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
        SourceStatus { link, stats: ParseStats { frames_ok: self.played, ..ParseStats::default() }, reconnects: 0 }
    }
    fn name(&self) -> &str {
        &self.name
    }
}
