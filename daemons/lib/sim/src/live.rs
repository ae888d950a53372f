//! Running a simulation live, step by step in real time, as the `sim` source of the
//! acquisition daemons will: make the [`Simulation`](crate::Simulation) with
//! `base_stamp_ns` = [`RealTime::start_ns`], take samples from its streams one at a time and
//! publish each when [`RealTime`] says its time has come. The IMU and LiDAR streams are
//! independent (own noise streams), so two processes with the same scenario, seed and start
//! stamp produce exactly the samples of one offline run.

use std::time::Duration;

use kestrel_types::clock;

/// Maps stamps to the kestrel clock's now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RealTime {
    start_ns: u64,
}

impl RealTime {
    /// Scenario time 0 is now.
    pub fn starting_now() -> Self {
        Self { start_ns: clock::monotonic_ns() }
    }

    /// Scenario time 0 at `start_ns` of `CLOCK_MONOTONIC` (processes that must agree take
    /// the same value).
    pub fn starting_at(start_ns: u64) -> Self {
        Self { start_ns }
    }

    /// The stamp of scenario time 0: the `base_stamp_ns` for the simulation.
    pub fn start_ns(&self) -> u64 {
        self.start_ns
    }

    /// How long until `stamp_ns` is now (zero if it has passed).
    pub fn time_until(&self, stamp_ns: u64) -> Duration {
        Duration::from_nanos(stamp_ns.saturating_sub(clock::monotonic_ns()))
    }

    /// Sleeps until `stamp_ns`. A sample is published at the time it was measured; a
    /// revolution at the time of its last point.
    pub fn sleep_until(&self, stamp_ns: u64) {
        let wait = self.time_until(stamp_ns);
        if !wait.is_zero() {
            std::thread::sleep(wait);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Scenario, ScenarioName, SimConfig, Simulation};

    #[test]
    fn live_stream_paces_samples_on_the_kestrel_clock() {
        let pace = RealTime::starting_now();
        let sim = Simulation::new(
            Scenario::new(ScenarioName::StaticPoses),
            SimConfig { base_stamp_ns: pace.start_ns(), ..SimConfig::default() },
        );
        let mut imu = sim.imu();
        let mut last = None;
        for sample in imu.by_ref().take(10) {
            pace.sleep_until(sample.stamp_ns);
            assert!(clock::monotonic_ns() >= sample.stamp_ns);
            last = Some(sample.stamp_ns);
        }
        // Ten samples at 250 Hz: the last is 36 ms after the start.
        assert_eq!(last, Some(pace.start_ns() + 36_000_000));
    }
}
