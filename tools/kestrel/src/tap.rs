//! Subscribing to any kestrel service by name and seeing its samples as one enum: what
//! `echo` and `hz` share. The topic-to-type dispatch happens here and only here.

use std::time::Duration;

use anyhow::Result;
use kestrel_runtime::gaps::GapStats;
use kestrel_runtime::receive::{self, Exit, Flow, WaitMode, Wake};
use kestrel_runtime::{Bus, BusError, Wakeable};
use kestrel_types::*;
use serde_json::{Value, json};

/// One received sample of any kestrel topic: the recorder's view of a sample, so the tools
/// and the recorder name the kinds alike.
pub use kestrel_recorder::SampleRef as Item;

/// How the tools show a sample: one human line, or one JSON object.
pub trait Describe {
    /// One human-readable line.
    fn line(&self) -> String;
    /// One JSON object; with `full`, scans and chunks include every point.
    fn json(&self, full: bool) -> Value;
}

fn v3(a: [f64; 3]) -> String {
    format!("[{:+.4}, {:+.4}, {:+.4}]", a[0], a[1], a[2])
}

impl Describe for Item<'_> {
    fn line(&self) -> String {
        let t = clock::ns_to_s(self.stamp_ns());
        match self {
            Item::Imu(s) => format!(
                "seq {} t {t:.6} gyro_rad_s {} accel_m_s2 {} flags {:#06x}",
                s.seq,
                v3(s.gyro_rad_s),
                v3(s.accel_m_s2),
                s.flags
            ),
            Item::Scan(s) => {
                let ranges: Vec<f32> = s.returns().map(|p| p.2).collect();
                let (lo, hi) = ranges.iter().fold((f32::INFINITY, 0.0f32), |(lo, hi), &r| (lo.min(r), hi.max(r)));
                format!(
                    "seq {} t {t:.6} points {} returns {} range_m {:.3}..{:.3} duration_ms {:.1}",
                    s.seq,
                    s.len(),
                    ranges.len(),
                    if ranges.is_empty() { 0.0 } else { lo },
                    hi,
                    s.duration_ns as f64 * 1e-6
                )
            }
            Item::Pose(p) => format!(
                "seq {} t {t:.6} imu_seq {} position_m {} velocity_m_s {} q_wxyz [{:+.5}, {:+.5}, {:+.5}, {:+.5}] {} epoch {}",
                p.seq,
                p.imu_seq,
                v3(p.position_m),
                v3(p.velocity_m_s),
                p.world_from_body[0],
                p.world_from_body[1],
                p.world_from_body[2],
                p.world_from_body[3],
                p.state().map_or("unknown", MotionState::name),
                p.correction_epoch
            ),
            Item::Motion(m) => format!(
                "seq {} t {t:.6} {} at {:.6} source {} epoch {} phase_samples {} velocity_removed_m_s {}",
                m.seq,
                m.event_kind().map_or("unknown", MotionEventKind::name),
                clock::ns_to_s(m.event_time_ns),
                m.standstill_source().map_or("unknown", StandstillSource::name),
                m.correction_epoch,
                m.phase_samples,
                v3(m.velocity_removed_m_s)
            ),
            Item::Health(h) => format!(
                "seq {} t {t:.6} {} {} ok {} checksum_errors {} resyncs {} reconnects {} dropped {}",
                h.seq,
                h.source_name(),
                h.health_state().map_or("unknown", HealthState::name),
                h.frames_ok,
                h.checksum_errors,
                h.resyncs,
                h.reconnects,
                h.dropped
            ),
            Item::Poses(h, poses) => format!(
                "seq {} t {t:.6} corrected poses {} epoch {} chunk {}/{} from {:.6}",
                h.seq,
                poses.len(),
                h.correction_epoch,
                h.chunk_index + 1,
                h.chunk_count,
                clock::ns_to_s(h.first_stamp_ns)
            ),
            Item::Points(h, points) => format!(
                "seq {} t {t:.6} points {} scan_seq {} epoch {} from {:.6}",
                h.seq,
                points.len(),
                h.scan_seq,
                h.correction_epoch,
                clock::ns_to_s(h.first_stamp_ns)
            ),
        }
    }

    fn json(&self, full: bool) -> Value {
        match self {
            Item::Imu(s) => json!({
                "seq": s.seq, "stamp_ns": s.stamp_ns, "device_stamp_ns": s.device_stamp_ns,
                "gyro_rad_s": s.gyro_rad_s, "accel_m_s2": s.accel_m_s2, "mag_ut": s.mag_ut,
                "temperature_c": s.temperature_c, "flags": s.flags,
            }),
            Item::Scan(s) => {
                let n = s.len();
                let returns = s.returns().count();
                let mut v = json!({
                    "seq": s.seq, "stamp_ns": s.stamp_ns, "device_stamp_ns": s.device_stamp_ns,
                    "duration_ns": s.duration_ns, "points": n, "returns": returns, "flags": s.flags,
                });
                if full {
                    v["angle_rad"] = json!(&s.angle_rad[..n]);
                    v["range_m"] = json!(&s.range_m[..n]);
                    v["intensity"] = json!(&s.intensity[..n]);
                    v["time_offset_ns"] = json!(&s.time_offset_ns[..n]);
                }
                v
            }
            Item::Pose(p) => pose_json(p),
            Item::Motion(m) => json!({
                "seq": m.seq, "stamp_ns": m.stamp_ns,
                "kind": m.event_kind().map_or("unknown", MotionEventKind::name),
                "event_time_ns": m.event_time_ns, "phase_start_ns": m.phase_start_ns,
                "source": m.standstill_source().map_or("unknown", StandstillSource::name),
                "correction_epoch": m.correction_epoch, "phase_samples": m.phase_samples,
                "velocity_removed_m_s": m.velocity_removed_m_s,
            }),
            Item::Health(h) => json!({
                "seq": h.seq, "stamp_ns": h.stamp_ns, "source": h.source_name(),
                "state": h.health_state().map_or("unknown", HealthState::name),
                "frames_ok": h.frames_ok, "checksum_errors": h.checksum_errors,
                "resyncs": h.resyncs, "reconnects": h.reconnects, "dropped": h.dropped,
            }),
            Item::Poses(h, poses) => {
                let mut v = json!({
                    "seq": h.seq, "first_stamp_ns": h.first_stamp_ns, "last_stamp_ns": h.last_stamp_ns,
                    "poses": poses.len(), "correction_epoch": h.correction_epoch,
                    "chunk_index": h.chunk_index, "chunk_count": h.chunk_count,
                });
                if full {
                    v["pose"] = Value::Array(poses.iter().map(pose_json).collect());
                }
                v
            }
            Item::Points(h, points) => {
                let mut v = json!({
                    "seq": h.seq, "first_stamp_ns": h.first_stamp_ns, "last_stamp_ns": h.last_stamp_ns,
                    "scan_seq": h.scan_seq, "frame": h.frame, "points": points.len(),
                    "correction_epoch": h.correction_epoch,
                });
                if full {
                    v["position_m"] = Value::Array(points.iter().map(|p| json!(p.position_m)).collect());
                    v["intensity"] = Value::Array(points.iter().map(|p| json!(p.intensity)).collect());
                }
                v
            }
        }
    }
}

fn pose_json(p: &Pose) -> Value {
    json!({
        "seq": p.seq, "stamp_ns": p.stamp_ns, "imu_seq": p.imu_seq,
        "world_from_body": p.world_from_body, "position_m": p.position_m,
        "velocity_m_s": p.velocity_m_s, "source_stamp_ns": p.source_stamp_ns,
        "motion_state": p.state().map_or("unknown", MotionState::name),
        "correction_epoch": p.correction_epoch,
    })
}

/// What the tap's callback is told.
pub enum Event<'a> {
    Item(Item<'a>),
    Tick(GapStats),
}

/// Subscribes to `topic` and hands every sample (and a tick every `tick`) to `f` until it
/// returns [`Flow::Stop`] or a shutdown request arrives. Returns the final gap counts.
pub fn run(
    bus: &Bus,
    topic: Topic,
    mode: WaitMode,
    tick: Duration,
    mut f: impl FnMut(Event<'_>) -> Flow,
) -> Result<(Exit, GapStats)> {
    macro_rules! sample_topic {
        ($t:ty, $variant:ident) => {{
            let sub = bus.subscriber::<$t>(topic)?;
            let sources: [&dyn Wakeable; 1] = [&sub];
            let exit = receive::run::<BusError>(&sources, mode, tick, |wake| {
                if wake == Wake::Tick {
                    return Ok(f(Event::Tick(sub.gap_stats())));
                }
                while let Some(s) = sub.receive()? {
                    if f(Event::Item(Item::$variant(s.payload()))) == Flow::Stop {
                        return Ok(Flow::Stop);
                    }
                }
                Ok(Flow::Continue)
            })?;
            Ok((exit, sub.gap_stats()))
        }};
    }
    macro_rules! chunk_topic {
        ($t:ty, $h:ty, $variant:ident) => {{
            let sub = bus.chunk_subscriber::<$t, $h>(topic)?;
            let sources: [&dyn Wakeable; 1] = [&sub];
            let exit = receive::run::<BusError>(&sources, mode, tick, |wake| {
                if wake == Wake::Tick {
                    return Ok(f(Event::Tick(sub.gap_stats())));
                }
                while let Some(s) = sub.receive()? {
                    if f(Event::Item(Item::$variant(s.user_header(), s.payload()))) == Flow::Stop {
                        return Ok(Flow::Stop);
                    }
                }
                Ok(Flow::Continue)
            })?;
            Ok((exit, sub.gap_stats()))
        }};
    }
    match topic {
        Topic::ImuRaw => sample_topic!(ImuSample, Imu),
        Topic::LidarScan => sample_topic!(LidarScan, Scan),
        Topic::PoseLive => sample_topic!(Pose, Pose),
        Topic::Motion => sample_topic!(MotionEvent, Motion),
        Topic::ImuHealth | Topic::LidarHealth => sample_topic!(Health, Health),
        Topic::PoseCorrected => chunk_topic!(Pose, PoseChunkHeader, Poses),
        Topic::Points | Topic::Map => chunk_topic!(WorldPoint, PointChunkHeader, Points),
    }
}
