//! The kestrel-estimator daemon: subscribes to `imu/raw`, `lidar/scan` and `range/down`
//! (a downward rangefinder, where there is one), applies the
//! calibration file and runs `kestrel-method`'s streaming [`Estimator`] — the very code
//! `kestrel process` runs offline — and publishes
//! - `pose/live` for every IMU sample, the moment it is computed (the low-latency output);
//! - `motion` when a standstill begins or ends;
//! - `pose/corrected`, the final trajectory (after each standstill, the corrected motion
//!   phase before it);
//! - `points`, the scans of each corrected phase as world points;
//! - `estimator/health` once a second: samples taken, refused and lost
//!   ([`kestrel_runtime::health`]).
//!
//! Samples and scans go through `kestrel-method`'s input stage ([`Input`]), the one
//! `kestrel process` drives offline: a scan goes in just before the first IMU sample
//! stamped at or after its last point. So a recording replayed in order gives the same
//! outputs as processing it offline.
//!
//! Not for: the method itself (that is `kestrel-method`), acquisition, mapping.

mod checkpoint;
mod config;
mod outputs;

use kestrel_method::{Calibration, Estimator, Input, PushError};
use kestrel_runtime::daemon::Context;
use kestrel_runtime::health::Counts;
use kestrel_runtime::receive::{self, Flow, Wake};
use kestrel_runtime::settings::settings;
use kestrel_runtime::{BusError, Wakeable, shutdown};
use kestrel_types::{ImuSample, LidarScan, RangeSample, Topic};

pub use config::EstimatorDaemonConfig;
pub use outputs::CLAIMS;
use outputs::Outputs;

/// The subscriptions, read into the method's input stage on every wake-up.
struct Feed<'a> {
    imu: &'a kestrel_runtime::Subscriber<ImuSample>,
    scans: &'a kestrel_runtime::Subscriber<LidarScan>,
    /// Read on the IMU's wake-ups (a rangefinder's samples matter once the IMU passes
    /// them; the stage holds them until then).
    ranges: &'a kestrel_runtime::Subscriber<RangeSample>,
    rejected: u64,
    /// A checkpoint to go on from, with its age limit, until the first IMU sample.
    resume_from: Option<(kestrel_method::estimator::Checkpoint, f64)>,
}

impl Feed<'_> {
    /// Feeds waiting IMU samples to the input stage, at most [`DRAIN_BATCH`], each after
    /// the scans that were published before it, and publishes the live pose of each; true
    /// when more may wait.
    fn drain(&mut self, input: &mut Input, outputs: &mut Outputs) -> Result<bool, BusError> {
        for _ in 0..DRAIN_BATCH {
            // Scans first: any scan published before the next IMU sample is in the stage
            // before that sample is looked at, so replay order is kept. Only as many as the
            // stage holds: the rest wait, in order, in the subscriber's buffer.
            while input.has_room() {
                let Some(scan) = self.scans.receive()? else { break };
                input.push_scan(scan.payload(), outputs)?;
            }
            // The same for the rangefinder: a queue that is ahead (a replay's) waits in the
            // subscriber, not in the stage, which would hand its oldest in early.
            while input.has_range_room() {
                let Some(range) = self.ranges.receive()? else { break };
                input.push_range(range.payload());
            }
            let Some(sample) = self.imu.receive()? else { return Ok(false) };
            if let Some((c, max_age_s)) = self.resume_from.take() {
                checkpoint::resume(input, &c, sample.payload().stamp_ns, max_age_s);
            }
            match input.push_imu(sample.payload(), outputs) {
                Ok(Some(pose)) => outputs.live(pose)?,
                Ok(None) => {} // a repeated stamp: the estimator skipped it
                Err(PushError::Refused(e)) => {
                    self.rejected += 1;
                    if self.rejected.is_power_of_two() {
                        tracing::warn!(rejected = self.rejected, "IMU sample refused: {e}");
                    }
                }
                Err(PushError::Sink(e)) => return Err(e),
            }
            outputs.flush_full()?;
        }
        Ok(true)
    }

    /// Takes everything that waits, in batches, calling `between` after each full one,
    /// until none waits or a stop is requested.
    fn drain_all(
        &mut self,
        input: &mut Input,
        outputs: &mut Outputs,
        mut between: impl FnMut(),
    ) -> Result<(), BusError> {
        while self.drain(input, outputs)? && !shutdown::requested() {
            between();
        }
        Ok(())
    }

    /// At the stop: what was delivered by then (at most a full input buffer), not a
    /// publisher that goes on publishing.
    fn drain_delivered(&mut self, input: &mut Input, outputs: &mut Outputs) -> Result<(), BusError> {
        let batches = settings(Topic::ImuRaw).subscriber_buffer.div_ceil(DRAIN_BATCH);
        for _ in 0..batches {
            if !self.drain(input, outputs)? {
                break;
            }
        }
        Ok(())
    }
}

/// Most IMU samples one drain takes before the loop gets a turn: a replay at full speed
/// keeps the input full for as long as it plays, and the watchdog must still be pinged
/// (found with `kestrel run`, `watchdog_ms = 500`: every full-speed replay of the corridor
/// walk had the estimator aborted as hung, as systemd's `WatchdogSec` would on a longer one).
const DRAIN_BATCH: usize = 1024;

/// Error of the daemon's body.
pub type BoxError = Box<dyn std::error::Error + Send + Sync>;

/// The daemon body.
pub fn run(ctx: &mut Context<EstimatorDaemonConfig>) -> Result<(), BoxError> {
    let config = ctx.config.clone();
    let calibration = match config.calibration.file.as_str() {
        "" => {
            tracing::warn!("no calibration file configured: raw IMU readings are used as they are");
            Calibration::identity()
        }
        path => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| ctx.invalid("calibration.file", format!("cannot read {path}: {e}")))?;
            Calibration::from_toml(&text).map_err(|e| ctx.invalid("calibration.file", format!("{path}: {e}")))?
        }
    };
    let estimator = Estimator::new(config.estimator.clone(), &calibration)?;
    let checkpoint_path = checkpoint::path(&config.checkpoint, &config.bus.prefix);
    let resume_from = (config.checkpoint.interval_ms > 0)
        .then(|| checkpoint::load(&checkpoint_path, config.checkpoint.max_age_s))
        .flatten()
        .map(|c| (c, config.checkpoint.max_age_s));
    let mut checkpoints = checkpoint::Writer::start(checkpoint_path, config.checkpoint.interval_ms);
    let mut input = Input::new(estimator, config.outputs.scan_queue);
    let bus = &ctx.bus;
    let imu = bus.subscriber(kestrel_types::IMU_RAW)?;
    let scans = bus.subscriber(kestrel_types::LIDAR_SCAN)?;
    let ranges = bus.subscriber(kestrel_types::RANGE_DOWN)?;
    let mut outputs = Outputs::new(bus, config.outputs.delivery())?;

    let tick = ctx.systemd.suggested_tick(config.bus.tick());
    ctx.systemd.ready();
    let systemd = &mut ctx.systemd;
    let sources: [&dyn Wakeable; 2] = [&imu, &scans];
    let mut drops = DropLog::default();
    let mut gaps_logged = 0;
    let mut feed = Feed { imu: &imu, scans: &scans, ranges: &ranges, rejected: 0, resume_from };
    let exit = receive::run::<BoxError>(&sources, config.bus.wait, tick, |wake| {
        match wake {
            Wake::Data => {
                feed.drain_all(&mut input, &mut outputs, || systemd.tick())?;
                checkpoints.offer(input.estimator());
            }
            Wake::PublisherDied => tracing::warn!("a publisher of imu/raw or lidar/scan died"),
            Wake::Tick => {
                systemd.tick();
                // A LiDAR without IMU samples: do not hold its scans forever.
                input.tick(&mut outputs)?;
                outputs.flush_all()?;
                drops.check(outputs.dropped());
                checkpoints.offer(input.estimator());
                let now = counts(&input, &feed, &outputs);
                outputs.health.offer(now)?;
                let stats = input.estimator().stats();
                if stats.imu_gaps > gaps_logged {
                    gaps_logged = stats.imu_gaps;
                    tracing::warn!(
                        gaps = stats.imu_gaps,
                        longest_ms = stats.longest_imu_gap_ns as f64 * 1e-6,
                        "a gap in the IMU data: not integrated across; pose/live is degraded until the next standstill"
                    );
                }
            }
        }
        Ok(Flow::Continue)
    })?;
    // What was already delivered when the stop came is part of the run (a replay that
    // just ended has its last samples still queued here).
    feed.drain_delivered(&mut input, &mut outputs)?;
    let rejected = feed.rejected;

    // Everything held becomes final, so recorder and mapper get the last phase too.
    checkpoints.finish(input.estimator());
    let finished = input.finish(&mut outputs);
    let flushed = finished.and(outputs.flush_all());
    let last = counts(&input, &feed, &outputs);
    let reported = outputs.health.publish(last);
    let flushed = flushed.and(reported);
    let stats = input.estimator().stats();
    tracing::info!(
        ?exit,
        imu_samples = stats.imu_samples,
        scans = stats.scans,
        ranges = stats.ranges,
        standstills = stats.standstills,
        imu_gaps = stats.imu_gaps,
        rejected,
        imu_missed = imu.gap_stats().missed,
        scans_missed = scans.gap_stats().missed,
        late_scans = input.late_scans(),
        "estimator finished"
    );
    let [live, motion, corrected, points] = outputs.dropped();
    if live + motion + corrected + points > 0 {
        tracing::warn!(live, motion, corrected, points, "outputs not delivered to some subscriber (full, or gave up)");
    }
    flushed.map_err(|e: BusError| e.into())
}

/// The figures of `estimator/health`.
fn counts(input: &Input, feed: &Feed<'_>, outputs: &Outputs) -> Counts {
    let stats = input.estimator().stats();
    let (imu, scans) = (feed.imu.gap_stats(), feed.scans.gap_stats());
    Counts {
        taken: stats.imu_samples,
        refused: feed.rejected,
        time_gaps: stats.imu_gaps,
        restarts: imu.new_publishers + scans.new_publishers,
        lost: imu.missed + scans.missed + outputs.dropped().iter().sum::<u64>(),
    }
}

/// Warns when outputs were not delivered, at most once a second, with the totals.
#[derive(Default)]
struct DropLog {
    reported: [u64; 4],
    last: Option<std::time::Instant>,
}

impl DropLog {
    fn check(&mut self, now: [u64; 4]) {
        if now == self.reported || self.last.is_some_and(|t| t.elapsed() < std::time::Duration::from_secs(1)) {
            return;
        }
        let [live, motion, corrected, points] = now;
        tracing::warn!(
            live,
            motion,
            corrected,
            points,
            "outputs not delivered to some subscriber (full, or gave up) so far"
        );
        self.reported = now;
        self.last = Some(std::time::Instant::now());
    }
}
