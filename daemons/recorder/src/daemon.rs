//! The `kestrel-recorder` daemon: subscribes to the configured services and writes what
//! arrives to rotating MCAP files ([`segments`]), logged at the time it was received.

pub mod config;
pub mod segments;

use std::time::{Duration, Instant};

use kestrel_runtime::daemon::Context;
use kestrel_runtime::gaps::GapStats;
use kestrel_runtime::receive::{self, Exit, Flow, Wake};
use kestrel_runtime::settings::settings;
use kestrel_runtime::systemd::Systemd;
use kestrel_runtime::{Bus, BusError, ChunkSubscriber, Subscriber, Wakeable, shutdown};
use kestrel_types::{
    Health, ImuSample, LidarScan, MotionEvent, PointChunkHeader, Pose, PoseChunkHeader, Topic, WorldPoint, clock,
};

use crate::sample::SampleRef;
use config::RecorderConfig;
use segments::Segments;

/// A subscriber of one topic, whatever its type.
enum Sub {
    Imu(Subscriber<ImuSample>),
    Scan(Subscriber<LidarScan>),
    Pose(Subscriber<Pose>),
    Motion(Subscriber<MotionEvent>),
    Health(Subscriber<Health>),
    Poses(ChunkSubscriber<Pose, PoseChunkHeader>),
    Points(ChunkSubscriber<WorldPoint, PointChunkHeader>),
}

impl Sub {
    fn open(bus: &Bus, topic: Topic) -> Result<Self, BusError> {
        Ok(match topic {
            Topic::ImuRaw => Sub::Imu(bus.subscriber(topic)?),
            Topic::LidarScan => Sub::Scan(bus.subscriber(topic)?),
            Topic::PoseLive => Sub::Pose(bus.subscriber(topic)?),
            Topic::Motion => Sub::Motion(bus.subscriber(topic)?),
            Topic::ImuHealth | Topic::LidarHealth => Sub::Health(bus.subscriber(topic)?),
            Topic::PoseCorrected => Sub::Poses(bus.chunk_subscriber(topic)?),
            Topic::Points | Topic::Map => Sub::Points(bus.chunk_subscriber(topic)?),
        })
    }

    fn wakeable(&self) -> &dyn Wakeable {
        match self {
            Sub::Imu(s) => s,
            Sub::Scan(s) => s,
            Sub::Pose(s) => s,
            Sub::Motion(s) => s,
            Sub::Health(s) => s,
            Sub::Poses(s) => s,
            Sub::Points(s) => s,
        }
    }

    /// Hands at most `max` waiting samples to `f` with their receive time; returns how many.
    fn drain(&self, max: usize, mut f: impl FnMut(u64, SampleRef<'_>)) -> Result<usize, BusError> {
        match self {
            Sub::Imu(s) => s.drain_up_to(max, |v| f(clock::monotonic_ns(), SampleRef::Imu(v))),
            Sub::Scan(s) => s.drain_up_to(max, |v| f(clock::monotonic_ns(), SampleRef::Scan(v))),
            Sub::Pose(s) => s.drain_up_to(max, |v| f(clock::monotonic_ns(), SampleRef::Pose(v))),
            Sub::Motion(s) => s.drain_up_to(max, |v| f(clock::monotonic_ns(), SampleRef::Motion(v))),
            Sub::Health(s) => s.drain_up_to(max, |v| f(clock::monotonic_ns(), SampleRef::Health(v))),
            Sub::Poses(s) => s.drain_up_to(max, |h, p| f(clock::monotonic_ns(), SampleRef::Poses(h, p))),
            Sub::Points(s) => s.drain_up_to(max, |h, p| f(clock::monotonic_ns(), SampleRef::Points(h, p))),
        }
    }

    fn gap_stats(&self) -> GapStats {
        match self {
            Sub::Imu(s) => s.gap_stats(),
            Sub::Scan(s) => s.gap_stats(),
            Sub::Pose(s) => s.gap_stats(),
            Sub::Motion(s) => s.gap_stats(),
            Sub::Health(s) => s.gap_stats(),
            Sub::Poses(s) => s.gap_stats(),
            Sub::Points(s) => s.gap_stats(),
        }
    }
}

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

/// Writes up to `max(topic)` waiting samples of every topic; true when a topic may have
/// more.
fn drain_round(subs: &[(Topic, Sub)], segments: &mut Segments, max: impl Fn(Topic) -> usize) -> Result<bool, BusError> {
    let mut more = false;
    for (topic, sub) in subs {
        let m = max(*topic);
        more |= sub.drain(m, |received_ns, sample| segments.write(*topic, received_ns, sample))? == m;
    }
    Ok(more)
}

/// Writes everything waiting, round by round, until none is left or a stop is requested.
fn drain_all(subs: &[(Topic, Sub)], segments: &mut Segments, systemd: &mut Systemd) -> Result<(), BusError> {
    while drain_round(subs, segments, |_| DRAIN_BATCH)? && !shutdown::requested() {
        segments.tick(Instant::now());
        systemd.tick();
    }
    Ok(())
}

/// Interval of the one-line status log.
const STATUS_EVERY: Duration = Duration::from_secs(30);

/// The daemon body: records until SIGINT/SIGTERM, then finishes the open file.
pub fn run(ctx: &mut Context<RecorderConfig>) -> Result<(), RecorderError> {
    let topics = ctx.config.topics();
    let subs: Vec<(Topic, Sub)> =
        topics.iter().map(|&t| Sub::open(&ctx.bus, t).map(|s| (t, s))).collect::<Result<_, _>>()?;
    // Files a crash left get their summary back, in the background: recording starts now.
    let leftovers =
        if ctx.config.output.recover { crate::recover::unfinished_in(&ctx.config.output.dir) } else { Vec::new() };
    let mut segments = Segments::start(&ctx.config)?;
    if !leftovers.is_empty() {
        crate::recover::spawn_recovery(leftovers);
    }
    let sources: Vec<&dyn Wakeable> = subs.iter().map(|(_, s)| s.wakeable()).collect();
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
                if now.duration_since(last_status) >= STATUS_EVERY {
                    last_status = now;
                    let s = segments.stats();
                    let missed: u64 = subs.iter().map(|(_, sub)| sub.gap_stats().missed).sum();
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
    drain_round(&subs, &mut segments, |t| settings(t).subscriber_buffer)?;
    segments.finish();
    let s = segments.stats();
    for (topic, sub) in &subs {
        let g = sub.gap_stats();
        if g.received > 0 || g.missed > 0 {
            tracing::info!(
                topic = topic.path(),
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
