//! The `kestrel-recorder` daemon: subscribes to the configured services and writes what
//! arrives to rotating MCAP files ([`segments`]), logged at the time it was received. The
//! file format (writer, reader, codecs, recovery) is `kestrel-recording`; this crate is the
//! process around it.
//!
//! Not for: reading or writing recordings without the bus (use `kestrel-recording`).

pub mod config;
pub mod segments;

use std::time::{Duration, Instant};

use kestrel_runtime::Bus;
use kestrel_runtime::daemon::Context;
use kestrel_runtime::health::{Counts, Reporter};
use kestrel_runtime::receive::{self, Exit, Flow, Wake};
use kestrel_runtime::settings::settings;
use kestrel_runtime::systemd::Systemd;
use kestrel_runtime::{AnySubscriber, BusError, Wakeable, shutdown};
use kestrel_types::clock;

use config::RecorderConfig;
use segments::Segments;

/// Why the recorder stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    /// A bus port failed.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// The recording directory or first file cannot be created.
    #[error(transparent)]
    Start(#[from] segments::StartError),
}

/// Most samples of one topic written per round: a flood (a replay at full speed) is taken
/// in rounds, with the watchdog pinged and the segments' timers run between them.
const DRAIN_BATCH: usize = 1024;

type Subs = [Box<dyn AnySubscriber>];

/// Writes up to `max(subscriber)` waiting samples of every topic, each logged at the time it
/// was received; true when a topic may have more.
fn drain_round(
    subs: &Subs,
    segments: &mut Segments,
    max: impl Fn(&dyn AnySubscriber) -> usize,
) -> Result<bool, BusError> {
    let mut more = false;
    for sub in subs {
        let m = max(sub.as_ref());
        more |= sub.drain_any(m, &mut |sample| segments.write(clock::monotonic_ns(), sample))? == m;
    }
    Ok(more)
}

/// Writes everything waiting, round by round, until none is left or a stop is requested.
fn drain_all(subs: &Subs, segments: &mut Segments, systemd: &mut Systemd) -> Result<(), BusError> {
    while drain_round(subs, segments, |_| DRAIN_BATCH)? && !shutdown::requested() {
        segments.tick(Instant::now());
        systemd.tick();
    }
    Ok(())
}

/// `recorder/health`: samples received, file write errors, publishers restarted, and lost
/// (missed on the bus, or received and not written: no space, a failed file).
fn counts(subs: &Subs, segments: &Segments) -> Counts {
    let s = segments.stats();
    let (mut received, mut missed, mut restarts) = (0, 0, 0);
    for sub in subs {
        let g = sub.gap_stats();
        received += g.received;
        missed += g.missed;
        restarts += g.new_publishers;
    }
    Counts { taken: received, refused: s.write_errors, time_gaps: 0, restarts, lost: missed + s.dropped }
}

/// The reporter of `recorder/health`, unless another recorder on the prefix already
/// publishes it (a bare recorder beside a pipeline's: it records, and says so).
fn health_reporter(bus: &Bus) -> Result<Option<Reporter>, BusError> {
    match bus.claim(kestrel_types::Topic::RecorderHealth) {
        Ok(()) => Reporter::new(bus, kestrel_types::RECORDER_HEALTH, "recorder").map(Some),
        Err(e @ BusError::AlreadyPublished { .. }) => {
            tracing::info!("another recorder reports on recorder/health, this one does not: {e}");
            Ok(None)
        }
        Err(e) => Err(e),
    }
}

/// Interval of the one-line status log.
const STATUS_EVERY: Duration = Duration::from_secs(30);

/// The daemon body: records until SIGINT/SIGTERM, then finishes the open file.
pub fn run(ctx: &mut Context<RecorderConfig>) -> Result<(), RecorderError> {
    let topics = ctx.config.topics();
    let subs: Vec<Box<dyn AnySubscriber>> =
        topics.iter().map(|&t| ctx.bus.any_subscriber(t)).collect::<Result<_, _>>()?;
    // Files a crash left get their summary back, in the background: recording starts now.
    let leftovers = if ctx.config.output.recover {
        kestrel_recording::recover::unfinished_in(&ctx.config.output.dir)
    } else {
        Vec::new()
    };
    let mut segments = Segments::start(&ctx.config)?;
    let mut health = health_reporter(&ctx.bus)?;
    if !leftovers.is_empty() {
        kestrel_recording::recover::spawn_recovery(leftovers);
    }
    let sources: Vec<&dyn Wakeable> = subs.iter().map(|s| s.as_wakeable()).collect();
    let tick = ctx.systemd.suggested_tick(ctx.config.bus.tick());
    let names: Vec<&str> = topics.iter().map(|t| t.path()).collect();
    tracing::info!(topics = %names.join(","), dir = %ctx.config.output.dir.display(), "recorder ready");
    ctx.systemd.ready();
    let mut last_status = Instant::now();
    let systemd = &mut ctx.systemd;
    let exit = receive::run::<RecorderError>(&sources, ctx.config.bus.wait, tick, |wake| {
        match wake {
            Wake::Data | Wake::PublisherDied => drain_all(&subs, &mut segments, systemd)?,
            Wake::Tick => {
                // Samples that arrived since the last wake-up go in before the flush.
                drain_all(&subs, &mut segments, systemd)?;
                let now = Instant::now();
                segments.tick(now);
                systemd.tick();
                if let Some(h) = &mut health {
                    h.offer(counts(&subs, &segments))?;
                }
                if now.duration_since(last_status) >= STATUS_EVERY {
                    last_status = now;
                    let s = segments.stats();
                    let missed: u64 = subs.iter().map(|sub| sub.gap_stats().missed).sum();
                    let file =
                        segments.current_path().map(|p| p.display().to_string()).unwrap_or_else(|| "none".into());
                    tracing::info!(recorded = s.recorded, dropped = s.dropped, missed_on_bus = missed, file = %file, "status");
                    systemd
                        .status(&format!("recorded {} dropped {} missed {missed} file {file}", s.recorded, s.dropped));
                }
            }
        }
        Ok(Flow::Continue)
    })?;
    // Whatever was delivered by the stop is part of the run (at most a full buffer of each
    // topic: not a publisher that goes on publishing).
    drain_round(&subs, &mut segments, |sub| settings(sub.topic()).subscriber_buffer)?;
    segments.finish();
    if let Some(h) = &mut health {
        h.publish(counts(&subs, &segments))?;
    }
    let s = segments.stats();
    for sub in &subs {
        let g = sub.gap_stats();
        if g.received > 0 || g.missed > 0 {
            tracing::info!(
                topic = sub.topic().path(),
                received = g.received,
                missed = g.missed,
                gaps = g.gaps,
                "subscription totals"
            );
        }
    }
    tracing::info!(
        recorded = s.recorded,
        dropped = s.dropped,
        files = s.files,
        write_errors = s.write_errors,
        reason = if exit == Exit::Shutdown { "shutdown" } else { "stopped" },
        "recorder finished"
    );
    Ok(())
}
