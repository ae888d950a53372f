//! The simulator as a live sensor that never stops: the scenario repeats, each repetition
//! starting at a multiple of its period on `CLOCK_MONOTONIC`. At any instant every process
//! (the IMU daemon, the LiDAR daemon, a restarted one) simulates the same repetition from
//! the same start stamp, so their samples fit together as one offline run's would, with no
//! coordination between them. Scenarios that end where they began, at rest (`loop`,
//! `static-poses`), repeat seamlessly.

use kestrel_types::{LidarScan, Stamped, clock};

use crate::{ImuStream, LidarStream, RangeStream, Scenario, SimConfig, Simulation};

/// A scenario repeated for ever, aligned to its period.
#[derive(Debug, Clone)]
pub struct Looping {
    scenario: Scenario,
    config: SimConfig,
    period_ns: u64,
}

impl Looping {
    /// `scenario` with `config` (its `base_stamp_ns` is replaced per repetition). The period
    /// is the scenario's IMU samples and one sample interval more: the first sample of a
    /// repetition comes one interval after the last of the one before, as from a sensor
    /// that never stopped. (It was the length rounded up to a whole second, which left the
    /// live IMU silent for up to a second at every repetition: 0.996 s every 105 s of the
    /// `loop` scenario, seen as a pose/live rate of 127 Hz in the LiDAR-restart test.)
    pub fn new(scenario: Scenario, config: SimConfig) -> Self {
        let rate_hz = config.imu.rate_hz;
        let samples = (scenario.duration_s() * rate_hz).floor() + 1.0;
        let period_ns = kestrel_types::clock::s_to_ns(samples / rate_hz).max(1);
        Self { scenario, config, period_ns }
    }

    /// Length of one repetition, ns.
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// Start stamp of the repetition running at `now_ns`.
    pub fn repetition_start_ns(&self, now_ns: u64) -> u64 {
        now_ns - now_ns % self.period_ns
    }

    /// The simulation of the repetition starting at `start_ns`.
    pub fn simulation(&self, start_ns: u64) -> Simulation {
        Simulation::new(self.scenario.clone(), SimConfig { base_stamp_ns: start_ns, ..self.config.clone() })
    }
}

/// A sensor's samples of one repetition, in stamp order: what [`LiveStream`] plays live.
pub trait RepetitionStream: Iterator<Item: Stamped> {
    /// The samples of `looping`'s repetition starting at `start_ns`.
    fn open(looping: &Looping, start_ns: u64) -> Self;
    /// Stamp of the next sample, ns.
    fn next_stamp_ns(&self) -> u64;
}

impl RepetitionStream for ImuStream {
    fn open(looping: &Looping, start_ns: u64) -> Self {
        looping.simulation(start_ns).imu()
    }
    fn next_stamp_ns(&self) -> u64 {
        ImuStream::next_stamp_ns(self)
    }
}

/// The rangefinder's samples whatever the scenario: a rangefinder daemon is the rangefinder
/// (a walk's measures the carried height).
impl RepetitionStream for RangeStream {
    fn open(looping: &Looping, start_ns: u64) -> Self {
        looping.simulation(start_ns).rangefinder_stream()
    }
    fn next_stamp_ns(&self) -> u64 {
        RangeStream::next_stamp_ns(self)
    }
}

/// Live samples of a [`Looping`] scenario: each sample once, at its stamp.
pub struct LiveStream<S> {
    looping: Looping,
    start_ns: u64,
    stream: S,
    not_before_ns: u64,
}

/// Live IMU samples.
pub type LiveImu = LiveStream<ImuStream>;
/// Live rangefinder samples.
pub type LiveRange = LiveStream<RangeStream>;

impl<S: RepetitionStream> LiveStream<S> {
    /// Samples from now on (earlier ones of the current repetition are skipped, as a sensor
    /// switched on mid-run would).
    pub fn new(looping: Looping) -> Self {
        let now = clock::monotonic_ns();
        let start_ns = looping.repetition_start_ns(now);
        let stream = S::open(&looping, start_ns);
        Self { looping, start_ns, stream, not_before_ns: now }
    }

    /// Hands every sample stamped up to now to `out`; returns the stamp of the next one.
    pub fn poll(&mut self, out: &mut dyn FnMut(&S::Item)) -> u64 {
        let now = clock::monotonic_ns();
        loop {
            let end_ns = self.start_ns + self.looping.period_ns;
            let next = self.stream.next_stamp_ns();
            if next > now && next < end_ns {
                return next;
            }
            match self.stream.next() {
                Some(sample) if sample.stamp_ns() < end_ns => {
                    if sample.stamp_ns() >= self.not_before_ns {
                        out(&sample);
                    }
                }
                // The repetition is over: the next one starts at the next multiple.
                _ => {
                    self.start_ns += self.looping.period_ns;
                    self.stream = S::open(&self.looping, self.start_ns);
                }
            }
        }
    }
}

/// Live revolutions of a [`Looping`] scenario: each once, when its last point is measured.
pub struct LiveLidar {
    looping: Looping,
    start_ns: u64,
    stream: LidarStream,
    scan: Box<LidarScan>,
    ready: bool,
    not_before_ns: u64,
}

impl LiveLidar {
    /// Revolutions from now on.
    pub fn new(looping: Looping) -> Self {
        let now = clock::monotonic_ns();
        let start_ns = looping.repetition_start_ns(now);
        let stream = looping.simulation(start_ns).lidar();
        Self { looping, start_ns, stream, scan: LidarScan::boxed(), ready: false, not_before_ns: now }
    }

    fn end_ns(scan: &LidarScan) -> u64 {
        scan.stamp_ns + scan.duration_ns
    }

    /// Hands every revolution completed by now to `out`; returns when the next one will be.
    pub fn poll(&mut self, out: &mut dyn FnMut(&LidarScan)) -> u64 {
        let now = clock::monotonic_ns();
        loop {
            if !self.ready {
                // A revolution begun before this sensor was switched on is not published:
                // pass over it without tracing its rays.
                if self.stream.next_scan_stamp_ns() < self.not_before_ns {
                    if !self.stream.skip_scan() {
                        self.start_ns += self.looping.period_ns;
                        self.stream = self.looping.simulation(self.start_ns).lidar();
                    }
                    continue;
                }
                if self.stream.next_scan(&mut self.scan) {
                    self.ready = true;
                } else {
                    self.start_ns += self.looping.period_ns;
                    self.stream = self.looping.simulation(self.start_ns).lidar();
                    continue;
                }
            }
            let end = Self::end_ns(&self.scan);
            if end > now {
                return end;
            }
            if self.scan.stamp_ns >= self.not_before_ns {
                out(&self.scan);
            }
            self.ready = false;
        }
    }
}

#[cfg(test)]
mod tests {
    use kestrel_types::{ImuSample, RangeSample};

    use super::*;
    use crate::ScenarioName;

    #[test]
    fn processes_agree_on_the_repetition() {
        let looping = Looping::new(Scenario::new(ScenarioName::Loop), SimConfig::default());
        let p = looping.period_ns();
        assert_eq!(looping.repetition_start_ns(5 * p + 17), 5 * p);
        assert_eq!(looping.repetition_start_ns(5 * p), 5 * p);
    }

    #[test]
    fn the_imu_goes_on_at_its_rate_across_a_repetition() {
        for name in ScenarioName::ALL {
            let looping = Looping::new(Scenario::new(name), SimConfig::default());
            let interval_ns = clock::s_to_ns(1.0 / SimConfig::default().imu.rate_hz);
            let p = looping.period_ns();
            let last = looping.simulation(p).imu().last().expect("samples");
            let next = looping.simulation(2 * p).imu().next().expect("samples");
            assert!(last.stamp_ns < 2 * p, "{name:?}: a repetition ends inside its period");
            assert_eq!(next.stamp_ns - last.stamp_ns, interval_ns, "{name:?}: the interval across the boundary");
        }
    }

    #[test]
    fn live_imu_samples_are_the_offline_samples_of_the_repetition() {
        let looping = Looping::new(Scenario::new(ScenarioName::Loop), SimConfig::default());
        let mut live = LiveImu::new(looping.clone());
        let mut got = Vec::new();
        // The first poll generates the repetition up to now (up to its whole length late in
        // it, which takes longer than 60 ms in a debug build): the 60 ms start after it.
        live.poll(&mut |s| got.push(*s));
        let deadline = clock::monotonic_ns() + 60_000_000;
        while clock::monotonic_ns() < deadline {
            let next = live.poll(&mut |s| got.push(*s));
            std::thread::sleep(std::time::Duration::from_nanos(
                next.saturating_sub(clock::monotonic_ns()).min(5_000_000),
            ));
        }
        assert!(got.len() >= 10, "{} samples in 60 ms at 250 Hz", got.len());
        let start = looping.repetition_start_ns(got[0].stamp_ns);
        let offline: Vec<ImuSample> = looping.simulation(start).imu().collect();
        for s in &got {
            let same = offline.iter().find(|o| o.stamp_ns == s.stamp_ns).expect("the offline run has the sample");
            assert_eq!(same, s);
        }
        assert!(got.windows(2).all(|w| w[1].stamp_ns > w[0].stamp_ns));
    }

    #[test]
    fn live_range_samples_are_the_offline_samples_of_the_repetition() {
        let config: LiveSimConfig = toml::from_str("scenario = \"drone\"\n").expect("a [sim] section");
        let looping = config.looping().expect("a scenario");
        let mut live = LiveRange::new(looping.clone());
        let mut got = Vec::new();
        live.poll(&mut |s| got.push(*s));
        let deadline = clock::monotonic_ns() + 100_000_000;
        while clock::monotonic_ns() < deadline {
            let next = live.poll(&mut |s| got.push(*s));
            std::thread::sleep(std::time::Duration::from_nanos(
                next.saturating_sub(clock::monotonic_ns()).min(5_000_000),
            ));
        }
        assert!(got.len() >= 5, "{} samples in 100 ms at 100 Hz", got.len());
        let start = looping.repetition_start_ns(got[0].stamp_ns);
        let offline: Vec<RangeSample> = RangeStream::open(&looping, start).collect();
        for s in &got {
            let same = offline.iter().find(|o| o.stamp_ns == s.stamp_ns).expect("the offline run has the sample");
            assert_eq!(same, s);
        }
        assert!(got.windows(2).all(|w| w[1].stamp_ns > w[0].stamp_ns));
        // A walk's repetition has one too: the daemon is the rangefinder.
        let walk = Looping::new(Scenario::new(ScenarioName::Loop), SimConfig::default());
        assert!(RangeStream::open(&walk, 0).take(10).all(|s| s.is_valid()), "the carried height is within range");
    }

    #[test]
    fn the_live_sim_flies_the_drone_with_an_ld06() {
        let config: LiveSimConfig =
            toml::from_str("scenario = \"drone\"\nlidar = \"ld06\"\n").expect("a [sim] section");
        let sim = config.looping().expect("a scenario").simulation(1_000_000_000);
        let mut lidar = sim.lidar();
        let mut scan = LidarScan::boxed();
        assert!(lidar.next_scan(&mut scan));
        // 4 500 samples a second at 10 revolutions.
        assert!((f64::from(scan.point_count) - 450.0).abs() < 10.0, "{}", scan.point_count);
        assert!(toml::from_str::<LiveSimConfig>("lidar = \"x4\"\n").is_err());
    }

    #[test]
    fn a_skipped_revolution_leaves_the_later_ones_as_a_full_run_makes_them() {
        let sim = Looping::new(Scenario::new(ScenarioName::Loop), SimConfig::default()).simulation(1_000_000_000);
        let (mut full, mut skipping) = (sim.lidar(), sim.lidar());
        let (mut a, mut b) = (LidarScan::boxed(), LidarScan::boxed());
        for _ in 0..3 {
            assert!(full.next_scan(&mut a));
            let stamp = skipping.next_scan_stamp_ns();
            assert_eq!(stamp, a.stamp_ns, "the stamp of the revolution to come");
            assert!(skipping.skip_scan());
        }
        for _ in 0..5 {
            assert!(full.next_scan(&mut a));
            assert!(skipping.next_scan(&mut b));
            assert_eq!((a.seq, a.stamp_ns, a.duration_ns), (b.seq, b.stamp_ns, b.duration_ns));
            assert_eq!(a.returns().collect::<Vec<_>>(), b.returns().collect::<Vec<_>>());
        }
    }
}

/// The `[sim]` section of the acquisition daemons: which scenario they simulate live.
#[derive(Debug, Clone, PartialEq, Eq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LiveSimConfig {
    /// `loop` (a closed walk that repeats seamlessly), `corridor`, `drone` or `static-poses`.
    pub scenario: String,
    /// Seed of the sensor noise.
    pub seed: u64,
    /// Which simulated IMU (its systematic errors).
    pub device: u64,
    /// The LiDAR model: `x2` (YDLIDAR X2) or `ld06` (LDROBOT LD06).
    pub lidar: crate::lidar::LidarModel,
}

impl Default for LiveSimConfig {
    fn default() -> Self {
        Self { scenario: "loop".to_string(), seed: 1, device: 1, lidar: crate::lidar::LidarModel::X2 }
    }
}

impl LiveSimConfig {
    /// The looping scenario; an unknown scenario name is an error naming the known ones.
    pub fn looping(&self) -> Result<Looping, crate::scenario::UnknownScenario> {
        let name: crate::ScenarioName = self.scenario.parse()?;
        Ok(Looping::new(
            Scenario::new(name),
            SimConfig { seed: self.seed, device: self.device, lidar: self.lidar.params(), ..SimConfig::default() },
        ))
    }
}
