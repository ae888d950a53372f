//! The simulator as a source (`source = "sim"`): the configured scenario, live, repeating
//! (see `kestrel_sim::looping`: repetitions start at multiples of the scenario's length on
//! `CLOCK_MONOTONIC`, so the IMU and LiDAR daemons agree on the run without talking).

use std::time::Duration;

use kestrel_drivers::ParseStats;
use kestrel_drivers::link::LinkState;
pub use kestrel_sim::looping::LiveSimConfig;
use kestrel_sim::looping::{LiveLidar, LiveStream, Looping, RepetitionStream};
use kestrel_types::LidarScan;

use crate::{Source, SourceStatus};

/// A live simulated stream of `T`.
pub trait Live<T> {
    /// Hands every item due by now to `out`; returns when the next one is due, ns.
    fn poll_live(&mut self, out: &mut dyn FnMut(&T)) -> u64;
    /// Starts the stream now.
    fn start(looping: Looping) -> Self;
}

impl<S: RepetitionStream> Live<S::Item> for LiveStream<S> {
    fn poll_live(&mut self, out: &mut dyn FnMut(&S::Item)) -> u64 {
        self.poll(out)
    }
    fn start(looping: Looping) -> Self {
        LiveStream::new(looping)
    }
}

impl Live<LidarScan> for LiveLidar {
    fn poll_live(&mut self, out: &mut dyn FnMut(&LidarScan)) -> u64 {
        self.poll(out)
    }
    fn start(looping: Looping) -> Self {
        LiveLidar::new(looping)
    }
}

/// The live simulator as a [`Source`].
pub struct SimSource<L> {
    live: L,
    name: String,
    produced: u64,
}

impl<L> SimSource<L> {
    /// The scenario of `config`; an unknown scenario name is an error for the caller's
    /// configuration check to report.
    pub fn new<T>(config: &LiveSimConfig) -> Result<Self, kestrel_sim::scenario::UnknownScenario>
    where
        L: Live<T>,
    {
        Ok(Self { live: L::start(config.looping()?), name: format!("sim:{}", config.scenario), produced: 0 })
    }
}

impl<T, L: Live<T>> Source<T> for SimSource<L> {
    fn poll(&mut self, out: &mut dyn FnMut(&T)) {
        let mut n = 0;
        let next = self.live.poll_live(&mut |s| {
            out(s);
            n += 1;
        });
        self.produced += n;
        kestrel_runtime::pace::sleep_until(next, Duration::from_millis(50));
    }
    fn status(&self) -> SourceStatus {
        SourceStatus {
            link: LinkState::Receiving,
            stats: ParseStats { frames_ok: self.produced, ..ParseStats::default() },
            reconnects: 0,
        }
    }
    fn name(&self) -> &str {
        &self.name
    }
}
