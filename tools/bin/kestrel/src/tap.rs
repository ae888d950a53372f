//! Subscribing to any kestrel service by name and seeing its samples: what `echo` and `hz`
//! share. Samples are shown by their payload type (a line and a JSON object for each of
//! kestrel's payloads); a payload this file does not know is shown from its field table, so
//! a new topic is echoed without a change here.

use core::any::Any;
use std::time::Duration;

use anyhow::Result;
use kestrel_runtime::gaps::GapStats;
use kestrel_runtime::receive::{self, Exit, Flow, WaitMode, Wake};
use kestrel_runtime::{Bus, BusError};
use kestrel_types::*;
use serde_json::{Value, json};

/// One received sample of any kestrel topic.
pub use kestrel_types::SampleRef as Item;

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
        self.visit(Line(t))
    }

    fn json(&self, full: bool) -> Value {
        self.visit(Json(full))
    }
}

/// A sample's line, by its payload type.
struct Line(f64);

impl<'a> SampleVisitor<'a> for Line {
    type Output = String;

    fn sample<T: SamplePayload>(self, _: SampleTopic<T>, value: &'a T) -> String {
        let t = self.0;
        let any = value as &dyn Any;
        if let Some(s) = any.downcast_ref::<ImuSample>() {
            format!(
                "seq {} t {t:.6} gyro_rad_s {} accel_m_s2 {} flags {:#06x}",
                s.seq,
                v3(s.gyro_rad_s),
                v3(s.accel_m_s2),
                s.flags
            )
        } else if let Some(s) = any.downcast_ref::<LidarScan>() {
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
        } else if let Some(p) = any.downcast_ref::<Pose>() {
            format!(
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
            )
        } else if let Some(m) = any.downcast_ref::<MotionEvent>() {
            format!(
                "seq {} t {t:.6} {} at {:.6} source {} epoch {} phase_samples {} velocity_removed_m_s {}",
                m.seq,
                m.event_kind().map_or("unknown", MotionEventKind::name),
                clock::ns_to_s(m.event_time_ns),
                m.standstill_source().map_or("unknown", StandstillSource::name),
                m.correction_epoch,
                m.phase_samples,
                v3(m.velocity_removed_m_s)
            )
        } else if let Some(h) = any.downcast_ref::<Health>() {
            format!(
                "seq {} t {t:.6} {} {} ok {} checksum_errors {} resyncs {} reconnects {} dropped {}",
                h.seq,
                h.source_name(),
                h.health_state().map_or("unknown", HealthState::name),
                h.frames_ok,
                h.checksum_errors,
                h.resyncs,
                h.reconnects,
                h.dropped
            )
        } else if let Some(h) = any.downcast_ref::<LinkHealth>() {
            format!(
                "seq {} t {t:.6} {} {} sent {} odometry {} dropped {} write_errors {} received {} checksum_errors {} autopilot_losses {} offset_ms {:.3} rtt_ms {:.3} time_base {} reset_counter {} quality {}",
                h.seq,
                h.link_name(),
                h.health_state().map_or("unknown", HealthState::name),
                h.sent,
                h.odometry_sent,
                h.dropped,
                h.write_errors,
                h.frames_received,
                h.checksum_errors,
                h.autopilot_losses,
                h.time_offset_ns as f64 * 1e-6,
                h.timesync_rtt_ns as f64 * 1e-6,
                h.base().map_or("unknown", TimeBase::name),
                h.reset_counter,
                h.quality
            )
        } else {
            format!("seq {} t {t:.6} {}", value.seq(), fields_json(value))
        }
    }

    fn chunk<H: ChunkHeader, E: ChunkElement>(self, _: ChunkTopic<H, E>, chunk: ChunkRef<'a, H, E>) -> String {
        let t = self.0;
        let any = chunk.header as &dyn Any;
        let n = chunk.elements.len();
        if let Some(h) = any.downcast_ref::<PoseChunkHeader>() {
            format!(
                "seq {} t {t:.6} corrected poses {n} epoch {} chunk {}/{} from {:.6}",
                h.seq,
                h.correction_epoch,
                h.chunk_index + 1,
                h.chunk_count,
                clock::ns_to_s(h.first_stamp_ns)
            )
        } else if let Some(h) = any.downcast_ref::<PointChunkHeader>() {
            format!(
                "seq {} t {t:.6} points {n} scan_seq {} epoch {} from {:.6}",
                h.seq,
                h.scan_seq,
                h.correction_epoch,
                clock::ns_to_s(h.first_stamp_ns)
            )
        } else {
            format!("seq {} t {t:.6} {} elements {n}", chunk.header.seq(), fields_json(chunk.header))
        }
    }
}

/// A sample's JSON object, by its payload type; with `.0`, scans and chunks include every
/// point.
struct Json(bool);

impl<'a> SampleVisitor<'a> for Json {
    type Output = Value;

    fn sample<T: SamplePayload>(self, _: SampleTopic<T>, value: &'a T) -> Value {
        let any = value as &dyn Any;
        if let Some(s) = any.downcast_ref::<ImuSample>() {
            json!({
                "seq": s.seq, "stamp_ns": s.stamp_ns, "device_stamp_ns": s.device_stamp_ns,
                "gyro_rad_s": s.gyro_rad_s, "accel_m_s2": s.accel_m_s2, "mag_ut": s.mag_ut,
                "temperature_c": s.temperature_c, "flags": s.flags,
            })
        } else if let Some(s) = any.downcast_ref::<LidarScan>() {
            let n = s.len();
            let returns = s.returns().count();
            let mut v = json!({
                "seq": s.seq, "stamp_ns": s.stamp_ns, "device_stamp_ns": s.device_stamp_ns,
                "duration_ns": s.duration_ns, "points": n, "returns": returns, "flags": s.flags,
            });
            if self.0 {
                v["angle_rad"] = json!(&s.angle_rad[..n]);
                v["range_m"] = json!(&s.range_m[..n]);
                v["intensity"] = json!(&s.intensity[..n]);
                v["time_offset_ns"] = json!(&s.time_offset_ns[..n]);
            }
            v
        } else if let Some(p) = any.downcast_ref::<Pose>() {
            pose_json(p)
        } else if let Some(m) = any.downcast_ref::<MotionEvent>() {
            json!({
                "seq": m.seq, "stamp_ns": m.stamp_ns,
                "kind": m.event_kind().map_or("unknown", MotionEventKind::name),
                "event_time_ns": m.event_time_ns, "phase_start_ns": m.phase_start_ns,
                "source": m.standstill_source().map_or("unknown", StandstillSource::name),
                "correction_epoch": m.correction_epoch, "phase_samples": m.phase_samples,
                "velocity_removed_m_s": m.velocity_removed_m_s,
            })
        } else if let Some(h) = any.downcast_ref::<Health>() {
            json!({
                "seq": h.seq, "stamp_ns": h.stamp_ns, "source": h.source_name(),
                "state": h.health_state().map_or("unknown", HealthState::name),
                "frames_ok": h.frames_ok, "checksum_errors": h.checksum_errors,
                "resyncs": h.resyncs, "reconnects": h.reconnects, "dropped": h.dropped,
            })
        } else if let Some(h) = any.downcast_ref::<LinkHealth>() {
            json!({
                "seq": h.seq, "stamp_ns": h.stamp_ns, "link": h.link_name(),
                "state": h.health_state().map_or("unknown", HealthState::name),
                "sent": h.sent, "odometry_sent": h.odometry_sent, "dropped": h.dropped,
                "write_errors": h.write_errors, "frames_received": h.frames_received,
                "checksum_errors": h.checksum_errors, "autopilot_losses": h.autopilot_losses,
                "poses_refused": h.poses_refused, "time_offset_ns": h.time_offset_ns,
                "timesync_rtt_ns": h.timesync_rtt_ns,
                "time_base": h.base().map_or("unknown", TimeBase::name),
                "reset_counter": h.reset_counter, "quality": h.quality,
                "autopilot_system_id": h.autopilot_system_id,
            })
        } else {
            fields_json(value)
        }
    }

    fn chunk<H: ChunkHeader, E: ChunkElement>(self, _: ChunkTopic<H, E>, chunk: ChunkRef<'a, H, E>) -> Value {
        let any = chunk.header as &dyn Any;
        if let Some(h) = any.downcast_ref::<PoseChunkHeader>() {
            let poses = chunk.elements.iter().filter_map(|e| (e as &dyn Any).downcast_ref::<Pose>());
            let mut v = json!({
                "seq": h.seq, "first_stamp_ns": h.first_stamp_ns, "last_stamp_ns": h.last_stamp_ns,
                "poses": chunk.elements.len(), "correction_epoch": h.correction_epoch,
                "chunk_index": h.chunk_index, "chunk_count": h.chunk_count,
            });
            if self.0 {
                v["pose"] = Value::Array(poses.map(pose_json).collect());
            }
            v
        } else if let Some(h) = any.downcast_ref::<PointChunkHeader>() {
            let points: Vec<&WorldPoint> =
                chunk.elements.iter().filter_map(|e| (e as &dyn Any).downcast_ref::<WorldPoint>()).collect();
            let mut v = json!({
                "seq": h.seq, "first_stamp_ns": h.first_stamp_ns, "last_stamp_ns": h.last_stamp_ns,
                "scan_seq": h.scan_seq, "frame": h.frame, "points": chunk.elements.len(),
                "correction_epoch": h.correction_epoch, "voxel_um": h.voxel_um,
            });
            if self.0 {
                v["position_m"] = Value::Array(points.iter().map(|p| json!(p.position_m)).collect());
                v["intensity"] = Value::Array(points.iter().map(|p| json!(p.intensity)).collect());
            }
            v
        } else {
            let mut v = fields_json(chunk.header);
            v["elements"] = json!(chunk.elements.len());
            if self.0 {
                v["element"] = Value::Array(chunk.elements.iter().map(fields_json).collect());
            }
            v
        }
    }
}

/// Any payload as a JSON object of its fields, read through its field table.
fn fields_json<T: Payload>(value: &T) -> Value {
    let bytes = value.as_bytes();
    let mut out = serde_json::Map::new();
    for f in T::FIELDS {
        let at = |i: usize| &bytes[f.offset + i * f.elem_size..f.offset + (i + 1) * f.elem_size];
        let one = |i: usize| -> Value {
            let b = at(i);
            let le8 = |b: &[u8]| b.iter().rev().fold(0u64, |acc, &x| (acc << 8) | u64::from(x));
            match f.c_type {
                "float" => json!(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
                "double" => json!(f64::from_bits(le8(b))),
                "int32_t" => json!(le8(b) as u32 as i32),
                "int64_t" => json!(le8(b) as i64),
                _ => json!(le8(b)),
            }
        };
        let v = if f.c_type == "char" {
            let raw = &bytes[f.offset..f.offset + f.size()];
            json!(String::from_utf8_lossy(raw.split(|&c| c == 0).next().unwrap_or(&[])))
        } else if f.count == 1 {
            one(0)
        } else {
            Value::Array((0..f.count).map(one).collect())
        };
        out.insert(f.name.to_string(), v);
    }
    Value::Object(out)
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
    let sub = bus.any_subscriber(topic)?;
    let sources = [sub.as_wakeable()];
    let exit = receive::run::<BusError>(&sources, mode, tick, |wake| {
        if wake == Wake::Tick {
            return Ok(f(Event::Tick(sub.gap_stats())));
        }
        let mut stop = false;
        // One at a time, so a stop (`echo -n 5`) takes no sample more than it shows.
        while !stop && sub.drain_any(1, &mut |s| stop = f(Event::Item(s)) == Flow::Stop)? == 1 {}
        Ok(if stop { Flow::Stop } else { Flow::Continue })
    })?;
    Ok((exit, sub.gap_stats()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_payload_is_shown_from_its_field_table() {
        let imu = ImuSample::new(5_000_000_000, 6, [0.5, 0.0, -1.0], [0.0, 0.0, 9.81]);
        let v = fields_json(&imu);
        assert_eq!(v["seq"], 6);
        assert_eq!(v["stamp_ns"], 5_000_000_000u64);
        assert_eq!(v["gyro_rad_s"], json!([0.5, 0.0, -1.0]));
        let mut health = <Health as SamplePayload>::zeroed();
        health.source[..4].copy_from_slice(b"sim\0");
        health.frames_ok = 12;
        let v = fields_json(&health);
        assert_eq!((v["source"].as_str(), v["frames_ok"].as_u64()), (Some("sim"), Some(12)));
        let p = WorldPoint { position_m: [1.0, -2.5, 3.0], intensity: 7.0 };
        assert_eq!(fields_json(&p), json!({"position_m": [1.0, -2.5, 3.0], "intensity": 7.0}));
    }

    #[test]
    fn known_payloads_keep_their_lines() {
        let imu = ImuSample::new(1_500_000_000, 6, [0.5, 0.0, -1.0], [0.0, 0.0, 9.81]);
        assert_eq!(
            IMU_RAW.wrap(&imu).line(),
            "seq 6 t 1.500000 gyro_rad_s [+0.5000, +0.0000, -1.0000] accel_m_s2 [+0.0000, +0.0000, +9.8100] flags 0x0003"
        );
        let header = PointChunkHeader { seq: 2, point_count: 1, last_stamp_ns: 2_000_000_000, ..Default::default() };
        let points = [WorldPoint::default()];
        let c = MAP.wrap(&header, &points);
        assert_eq!(c.line(), "seq 2 t 2.000000 points 1 scan_seq 0 epoch 0 from 0.000000");
        assert_eq!(c.json(true)["position_m"], json!([[0.0, 0.0, 0.0]]));
    }
}
