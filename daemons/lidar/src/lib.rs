//! `kestrel-lidar`: the LiDAR acquisition daemon. It reads one 2D LiDAR through a source,
//! publishes every revolution on `lidar/scan` (lossy: a stuck consumer never stalls
//! acquisition) with a `seq` counting revolutions, and a [`kestrel_types::Health`] about
//! once a second on `lidar/health`.
//!
//! Sources ([`SourceKind`]): `ydlidar` (X2/X4 family and 3-byte intensity models) and
//! `ld06` (LDROBOT LD06/LD19), both serial. The source is picked by `source = ...` in the
//! configuration or `--source NAME --port PATH` on the command line (which override it).
//!
//! Adding a source (the pipeline's `replay` of a recording, `sim` for the live simulator):
//! add a variant to [`SourceKind`] (with its config section in [`LidarConfig`] if it needs
//! one), implement [`LidarSource`] for it — `poll` waits at most ~50 ms and hands out whole
//! revolutions, `status` reports link state and counters — and construct it in
//! [`open_source`]. The acquisition loop ([`run`]), sequence numbers, health and shutdown
//! then work unchanged.
//!
//! Not for: decoding (that is `kestrel-drivers`), filtering or motion compensation (the
//! estimator), or offline captures (`kestrel decode`).

mod config;
mod source;

pub use config::{Cli, LidarConfig, SourceKind};
pub use source::{LidarSource, SourceStatus, open_source};

use std::time::{Duration, Instant};

use kestrel_drivers::link::{HealthEvent, HealthTracker};
use kestrel_runtime::daemon::{BodyResult, Context};
use kestrel_runtime::{Delivery, shutdown};
use kestrel_types::{Health, LidarScan, Topic, clock};

/// The daemon body: applies the command line, opens the ports and the source, and runs
/// the acquisition loop until SIGINT/SIGTERM.
pub fn run(ctx: &mut Context<LidarConfig>, cli: Cli) -> BodyResult {
    cli.apply(&mut ctx.config);
    let config = &ctx.config;
    let scans = ctx.bus.publisher::<LidarScan>(Topic::LidarScan, Delivery::Lossy)?;
    let health_out = ctx.bus.publisher::<Health>(Topic::LidarHealth, Delivery::Lossy)?;
    let mut source = open_source(config);
    let mut tracker = HealthTracker::new(source.name());
    let period = Duration::from_millis(config.health.period_ms);
    let mut next_health = Instant::now() + period;
    tracing::info!(source = source.name(), service = scans.service(), "acquiring");
    ctx.systemd.ready();
    let mut seq = 0u64;
    let mut publish_error = None;
    while !shutdown::requested() {
        source.poll(&mut |scan: &LidarScan| {
            if publish_error.is_some() {
                return;
            }
            let result = scans.publish_in_place(|slot| {
                let out = LidarScan::init_in(slot);
                out.copy_from(scan);
                out.seq = seq;
                out
            });
            match result {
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
            let (health, event) = tracker.report(clock::monotonic_ns(), status.link, &status.stats, status.reconnects, scans.dropped());
            log_event(source.name(), event);
            health_out.publish(health)?;
            ctx.systemd.status(&format!("{} revolutions, state {:?}", seq, health.health_state()));
        }
    }
    tracing::info!(revolutions = seq, "shutting down");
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
