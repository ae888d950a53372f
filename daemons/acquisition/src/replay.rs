//! A recording as a source (`source = "replay"`): one topic played at its recorded pace,
//! payloads (stamps included) as recorded, once.

use std::time::Duration;

use kestrel_drivers::ParseStats;
use kestrel_drivers::link::LinkState;
pub use kestrel_recorder::player::ReplayConfig;
use kestrel_recorder::{Next, Player, Sample};
use kestrel_types::{ImuSample, LidarScan, Topic};

use crate::{Source, SourceStatus};

/// Which recorded samples a source of `Self` plays.
pub trait Replayed {
    /// The topic played.
    const TOPIC: Topic;
    /// The sample, when `sample` is one of ours.
    fn from_sample(sample: &Sample) -> Option<&Self>;
}

impl Replayed for ImuSample {
    const TOPIC: Topic = Topic::ImuRaw;
    fn from_sample(sample: &Sample) -> Option<&Self> {
        match sample {
            Sample::Imu(s) => Some(s),
            _ => None,
        }
    }
}

impl Replayed for LidarScan {
    const TOPIC: Topic = Topic::LidarScan;
    fn from_sample(sample: &Sample) -> Option<&Self> {
        match sample {
            Sample::Scan(s) => Some(s),
            _ => None,
        }
    }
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
        let player = match Player::open(&config.file, T::TOPIC, config.rate) {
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
            if let Some(sample) = T::from_sample(s) {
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
