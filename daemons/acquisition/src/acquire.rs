//! The acquisition loop both daemons run.

use std::fmt::Debug;
use std::time::{Duration, Instant};

use iceoryx2::prelude::ZeroCopySend;
use kestrel_drivers::link::{HealthEvent, HealthTracker};
use kestrel_runtime::daemon::{BodyResult, Context, DaemonConfig};
use kestrel_runtime::{BusError, Delivery, Publisher, shutdown};
use kestrel_types::{Health, ImuSample, LidarScan, Stamped, Topic, clock};

use crate::Source;

/// A sample kind the loop publishes, with how it goes into shared memory.
pub trait Acquired: Debug + ZeroCopySend + Stamped + 'static {
    /// What one sample is called in logs ("samples", "revolutions").
    const UNIT: &'static str;
    /// Publishes `sample` with `seq`.
    fn publish(publisher: &Publisher<Self>, sample: &Self, seq: u64) -> Result<usize, BusError>
    where
        Self: Sized;
}

impl Acquired for ImuSample {
    const UNIT: &'static str = "samples";
    fn publish(publisher: &Publisher<Self>, sample: &Self, seq: u64) -> Result<usize, BusError> {
        publisher.publish(ImuSample { seq, ..*sample })
    }
}

impl Acquired for LidarScan {
    const UNIT: &'static str = "revolutions";
    fn publish(publisher: &Publisher<Self>, scan: &Self, seq: u64) -> Result<usize, BusError> {
        // 57 KB: written straight into shared memory, never through the stack.
        publisher.publish_in_place(|slot| {
            let out = LidarScan::init_in(slot);
            out.copy_from(scan);
            out.seq = seq;
            out
        })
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

/// Publishes what `source` yields on `data` and its health on `health` every
/// `health_period`, until SIGINT/SIGTERM. Sequence numbers count what this process
/// published, from 0.
pub fn acquire<T: Acquired, C: DaemonConfig>(
    ctx: &mut Context<C>,
    source: &mut dyn Source<T>,
    data: Topic,
    health: Topic,
    health_period: Duration,
) -> BodyResult {
    ctx.bus.claim(data)?;
    let samples = ctx.bus.publisher::<T>(data, Delivery::Lossy)?;
    let health_out = ctx.bus.publisher::<Health>(health, Delivery::Lossy)?;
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
            match T::publish(&samples, sample, seq) {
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
            health_out.publish(report)?;
            ctx.systemd.status(&format!("{seq} {}, state {:?}", T::UNIT, report.health_state()));
        }
    }
    tracing::info!(published = seq, unit = T::UNIT, "shutting down");
    Ok(())
}
