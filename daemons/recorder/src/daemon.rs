//! The `kestrel-recorder` daemon: subscribes to the configured services and writes what
//! arrives to rotating MCAP files ([`segments`]), logged at the time it was received.

pub mod config;
pub mod segments;

use std::time::{Duration, Instant};

use kestrel_runtime::daemon::Context;
use kestrel_runtime::gaps::GapStats;
use kestrel_runtime::receive::{self, Exit, Flow, Wake};
use kestrel_runtime::{Bus, BusError, ChunkSubscriber, Subscriber, Wakeable};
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

    /// Hands every waiting sample to `f` with its receive time; returns how many.
    fn drain(&self, mut f: impl FnMut(u64, SampleRef<'_>)) -> Result<usize, BusError> {
        match self {
            Sub::Imu(s) => s.drain(|v| f(clock::monotonic_ns(), SampleRef::Imu(v))),
            Sub::Scan(s) => s.drain(|v| f(clock::monotonic_ns(), SampleRef::Scan(v))),
            Sub::Pose(s) => s.drain(|v| f(clock::monotonic_ns(), SampleRef::Pose(v))),
            Sub::Motion(s) => s.drain(|v| f(clock::monotonic_ns(), SampleRef::Motion(v))),
            Sub::Health(s) => s.drain(|v| f(clock::monotonic_ns(), SampleRef::Health(v))),
            Sub::Poses(s) => s.drain(|h, p| f(clock::monotonic_ns(), SampleRef::Poses(h, p))),
            Sub::Points(s) => s.drain(|h, p| f(clock::monotonic_ns(), SampleRef::Points(h, p))),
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

fn recover_all(files: Vec<std::path::PathBuf>) {
    for file in files {
        match crate::recover::recover(&file) {
            Ok(r) => tracing::info!(
                file = %file.display(),
                messages = r.messages,
                cut = %r.cut.map(|e| e.to_string()).unwrap_or_default(),
                "recovered a recording left unfinished"
            ),
            Err(e) => tracing::warn!(file = %file.display(), "cannot recover an unfinished recording: {e}"),
        }
    }
}

/// Interval of the one-line status log.
const STATUS_EVERY: Duration = Duration::from_secs(30);

/// The daemon body: records until SIGINT/SIGTERM, then finishes the open file.
pub fn run(ctx: &mut Context<RecorderConfig>) -> Result<(), RecorderError> {
    let topics = ctx.config.topics();
    let subs: Vec<(Topic, Sub)> =
        topics.iter().map(|&t| Sub::open(&ctx.bus, t).map(|s| (t, s))).collect::<Result<_, _>>()?;
    // Files a crash left get their summary back, in the background: recording starts now.
    let leftovers = if ctx.config.output.recover { crate::recover::unfinished_in(&ctx.config.output.dir) } else { Vec::new() };
    let mut segments = Segments::start(&ctx.config)?;
    if !leftovers.is_empty() {
        std::thread::spawn(move || recover_all(leftovers));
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
            Wake::Data | Wake::PublisherDied => {
                for (topic, sub) in &subs {
                    sub.drain(|received_ns, sample| segments.write(*topic, received_ns, sample))?;
                }
            }
            Wake::Tick => {
                // Samples that arrived since the last wake-up go in before the flush.
                for (topic, sub) in &subs {
                    sub.drain(|received_ns, sample| segments.write(*topic, received_ns, sample))?;
                }
                let now = Instant::now();
                segments.tick(now);
                systemd.tick();
                if now.duration_since(last_status) >= STATUS_EVERY {
                    last_status = now;
                    let s = segments.stats();
                    let missed: u64 = subs.iter().map(|(_, sub)| sub.gap_stats().missed).sum();
                    let file = segments.current_path().map(|p| p.display().to_string()).unwrap_or_else(|| "none".into());
                    tracing::info!(recorded = s.recorded, dropped = s.dropped, missed_on_bus = missed, file = %file, "status");
                    systemd.status(&format!("recorded {} dropped {} missed {missed} file {file}", s.recorded, s.dropped));
                }
            }
        }
        Ok(Flow::Continue)
    })?;
    // Whatever is still queued is part of the run.
    for (topic, sub) in &subs {
        sub.drain(|received_ns, sample| segments.write(*topic, received_ns, sample))?;
    }
    segments.finish();
    let s = segments.stats();
    for (topic, sub) in &subs {
        let g = sub.gap_stats();
        if g.received > 0 || g.missed > 0 {
            tracing::info!(topic = topic.path(), received = g.received, missed = g.missed, gaps = g.gaps, "subscription totals");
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
