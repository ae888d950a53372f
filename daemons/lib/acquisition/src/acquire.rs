//! The acquisition loop both daemons run.

use std::time::{Duration, Instant};

use kestrel_drivers::link::{HealthEvent, HealthTracker};
use kestrel_runtime::daemon::{BodyResult, Context, DaemonConfig};
use kestrel_runtime::{Delivery, shutdown};
use kestrel_types::{Health, ImuSample, LidarScan, RangeSample, SamplePayload, SampleTopic, Topic, clock};

use crate::Source;

/// A sample kind the loop publishes, and the topics it goes out on: the kind decides the
/// topics, so `kestrel-imu` cannot publish IMU samples anywhere but `imu/raw`.
pub trait Acquired: SamplePayload {
    /// What one sample is called in logs ("samples", "revolutions").
    const UNIT: &'static str;
    /// Where the samples are published.
    const DATA: SampleTopic<Self>;
    /// Where the source's health is published.
    const HEALTH: SampleTopic<Health>;
    /// The topics [`acquire`] claims before it publishes, which `kestrel run` claims too
    /// before it starts anything. The data alone: a second daemon of the kind is refused on
    /// it, so its health needs no claim of its own.
    const CLAIMS: &'static [Topic] = &[Self::DATA.topic()];
    /// Sets the sequence number the publishing process gives it.
    fn set_seq(&mut self, seq: u64);
}

impl Acquired for ImuSample {
    const UNIT: &'static str = "samples";
    const DATA: SampleTopic<Self> = kestrel_types::IMU_RAW;
    const HEALTH: SampleTopic<Health> = kestrel_types::IMU_HEALTH;
    fn set_seq(&mut self, seq: u64) {
        self.seq = seq;
    }
}

impl Acquired for LidarScan {
    const UNIT: &'static str = "revolutions";
    const DATA: SampleTopic<Self> = kestrel_types::LIDAR_SCAN;
    const HEALTH: SampleTopic<Health> = kestrel_types::LIDAR_HEALTH;
    fn set_seq(&mut self, seq: u64) {
        self.seq = seq;
    }
}

impl Acquired for RangeSample {
    const UNIT: &'static str = "distances";
    const DATA: SampleTopic<Self> = kestrel_types::RANGE_DOWN;
    const HEALTH: SampleTopic<Health> = kestrel_types::RANGE_HEALTH;
    fn set_seq(&mut self, seq: u64) {
        self.seq = seq;
    }
}

fn log_event(source: &str, event: Option<HealthEvent>) {
    match event {
        Some(HealthEvent::FaultsBegan { checksum_errors, resyncs, malformed }) => {
            tracing::warn!(
                source,
                checksum_errors,
                resyncs,
                malformed,
                "corrupt data from the sensor (logged again when it stops)"
            )
        }
        Some(HealthEvent::FaultsEnded { checksum_errors, resyncs, malformed }) => {
            tracing::info!(source, checksum_errors, resyncs, malformed, "sensor data clean again after a fault burst")
        }
        None => {}
    }
}

/// Publishes what `source` yields on [`Acquired::DATA`] and its health on
/// [`Acquired::HEALTH`] every `health_period`, until SIGINT/SIGTERM. Sequence numbers count
/// what this process published, from 0.
pub fn acquire<T: Acquired, C: DaemonConfig>(
    ctx: &mut Context<C>,
    source: &mut dyn Source<T>,
    health_period: Duration,
) -> BodyResult {
    for &topic in T::CLAIMS {
        ctx.bus.claim(topic)?;
    }
    let samples = ctx.bus.publisher(T::DATA, Delivery::Lossy)?;
    let health_out = ctx.bus.publisher(T::HEALTH, Delivery::Lossy)?;
    let mut tracker = HealthTracker::new(source.name());
    let mut next_health = Instant::now() + health_period;
    tracing::info!(source = source.name(), service = samples.service(), "acquiring");
    ctx.systemd.ready();
    let mut seq = 0u64;
    let mut publish_error = None;
    while !shutdown::requested() {
        source.poll(&mut |sample: &T| {
            if publish_error.is_some() {
                return;
            }
            // Written straight into shared memory (a scan is 57 KB), never through the stack.
            let published = samples.publish_in_place(|slot| {
                let out = sample.write_into(slot);
                out.set_seq(seq);
                out
            });
            match published {
                Ok(_) => seq += 1,
                Err(e) => publish_error = Some(e),
            }
        });
        if let Some(e) = publish_error.take() {
            return Err(e.into());
        }
        ctx.systemd.tick();
        if Instant::now() >= next_health {
            next_health += health_period;
            let status = source.status();
            let (report, event) =
                tracker.report(clock::monotonic_ns(), status.link, &status.stats, status.reconnects, samples.dropped());
            log_event(source.name(), event);
            health_out.publish(&report)?;
            ctx.systemd.status(&format!("{seq} {}, state {:?}", T::UNIT, report.health_state()));
        }
    }
    tracing::info!(published = seq, unit = T::UNIT, "shutting down");
    Ok(())
}
