//! `kestrel-imu`: the IMU acquisition daemon. It reads one IMU through a source,
//! publishes every sample on `imu/raw` (lossy: a stuck consumer never stalls acquisition)
//! with a `seq` counting samples, and a [`kestrel_types::Health`] about once a second on
//! `imu/health`.
//!
//! Sources ([`SourceKind`]): `witmotion` (WT901 family, serial), `mavlink` (a flight
//! controller's HIGHRES_IMU / SCALED_IMU / RAW_IMU, serial) and `phidgets` (Spatial 1044,
//! USB). The source is picked by `source = ...` in the configuration or
//! `--source NAME --port PATH` on the command line (which override it).
//!
//! Adding a source (the pipeline's `replay` of a recording, `sim` for the live simulator):
//! add a variant to [`SourceKind`] (with its config section in [`ImuConfig`] if it needs
//! one), implement [`ImuSource`] for it — `poll` waits at most ~100 ms and hands out
//! samples, `status` reports link state and counters — and construct it in
//! [`open_source`]. The acquisition loop ([`run`]), sequence numbers, health and shutdown
//! then work unchanged.
//!
//! Not for: decoding (that is `kestrel-drivers`), calibration or filtering (the
//! estimator), or offline captures (`kestrel decode`).

mod config;
mod source;

pub use config::{Cli, ImuConfig, SourceKind};
pub use source::{ImuSource, SourceStatus, open_source};

use std::time::{Duration, Instant};

use kestrel_drivers::link::{HealthEvent, HealthTracker};
use kestrel_runtime::daemon::{BodyResult, Context};
use kestrel_runtime::{Delivery, shutdown};
use kestrel_types::{Health, ImuSample, Topic, clock};

/// The daemon body: applies the command line, opens the ports and the source, and runs
/// the acquisition loop until SIGINT/SIGTERM.
pub fn run(ctx: &mut Context<ImuConfig>, cli: Cli) -> BodyResult {
    cli.apply(&mut ctx.config);
    let config = &ctx.config;
    let samples = ctx.bus.publisher::<ImuSample>(Topic::ImuRaw, Delivery::Lossy)?;
    let health_out = ctx.bus.publisher::<Health>(Topic::ImuHealth, Delivery::Lossy)?;
    let mut source = open_source(config);
    let mut tracker = HealthTracker::new(source.name());
    let period = Duration::from_millis(config.health.period_ms);
    let mut next_health = Instant::now() + period;
    tracing::info!(source = source.name(), service = samples.service(), "acquiring");
    ctx.systemd.ready();
    let mut seq = 0u64;
    let mut publish_error = None;
    while !shutdown::requested() {
        source.poll(&mut |sample: &ImuSample| {
            if publish_error.is_some() {
                return;
            }
            let mut s = *sample;
            s.seq = seq;
            match samples.publish(s) {
                Ok(_) => seq += 1,
                Err(e) => publish_error = Some(e),
            }
        });
        if let Some(e) = publish_error.take() {
            return Err(e.into());
        }
        ctx.systemd.tick();
        if Instant::now() >= next_health {
            next_health += period;
            let status = source.status();
            let (health, event) = tracker.report(clock::monotonic_ns(), status.link, &status.stats, status.reconnects, samples.dropped());
            log_event(source.name(), event);
            health_out.publish(health)?;
            ctx.systemd.status(&format!("{} samples, state {:?}", seq, health.health_state()));
        }
    }
    tracing::info!(samples = seq, "shutting down");
    Ok(())
}

fn log_event(source: &str, event: Option<HealthEvent>) {
    match event {
        Some(HealthEvent::FaultsBegan { checksum_errors, resyncs, malformed }) => {
            tracing::warn!(source, checksum_errors, resyncs, malformed, "corrupt data from the sensor (logged again when it stops)")
        }
        Some(HealthEvent::FaultsEnded { checksum_errors, resyncs, malformed }) => {
            tracing::info!(source, checksum_errors, resyncs, malformed, "sensor data clean again after a fault burst")
        }
        None => {}
    }
}
