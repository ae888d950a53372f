//! kestrel's payloads as Foxglove's messages: the one place where frames, quaternions, times
//! and point layouts are converted.
//!
//! - Frames: kestrel's world is z-up and its body frame is the IMU's; Foxglove's 3D panel
//!   takes any right-handed frames, so nothing is rotated: `world_from_body` is the
//!   `FrameTransform` from parent `world` to child `body` (Foxglove's transform of a child
//!   is its pose in the parent frame, the same direction).
//! - Quaternions: kestrel's are Hamilton `[w, x, y, z]`; Foxglove's `{x, y, z, w}`, also
//!   Hamilton.
//! - Times: kestrel's stamps are `CLOCK_MONOTONIC` ns and stay so (as in kestrel's
//!   recordings, which Foxglove opens with the same times); a `Timestamp` is seconds and
//!   nanoseconds of them.
//! - Points: a [`WorldPoint`] is `x, y, z, intensity` as four little-endian `f32`, which is
//!   a `PointCloud` with a 16-byte stride as it is: the bytes go over unchanged.

use foxglove::messages::packed_element_field::NumericType;
use foxglove::messages::{
    FrameTransform, LaserScan, Log, PackedElementField, PointCloud, Pose as FoxPose, PoseInFrame, Quaternion,
    Timestamp, Vector3, log,
};
use kestrel_types::{
    ImuFlags, ImuSample, LidarScan, MotionEvent, MotionEventKind, Pose, RangeSample, StandstillSource, WorldPoint,
};

/// A `CLOCK_MONOTONIC` stamp as a Foxglove timestamp.
pub fn timestamp(stamp_ns: u64) -> Timestamp {
    let sec = stamp_ns / 1_000_000_000;
    Timestamp::new(u32::try_from(sec).unwrap_or(u32::MAX), (stamp_ns % 1_000_000_000) as u32)
}

/// A Hamilton `[w, x, y, z]` quaternion as Foxglove's, normalised (a zero or non-finite one
/// becomes the identity: a bad sample must not reach a client as NaN).
pub fn quaternion(wxyz: [f64; 4]) -> Quaternion {
    let [w, x, y, z] = wxyz;
    let n = (w * w + x * x + y * y + z * z).sqrt();
    if !(n.is_finite() && n > 0.0) {
        return Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 };
    }
    Quaternion { x: x / n, y: y / n, z: z / n, w: w / n }
}

/// A vector.
pub fn vector3(v: [f64; 3]) -> Vector3 {
    Vector3 { x: v[0], y: v[1], z: v[2] }
}

/// The body's pose in the world.
pub fn body_pose(pose: &Pose) -> FoxPose {
    FoxPose { position: Some(vector3(pose.position_m)), orientation: Some(quaternion(pose.world_from_body)) }
}

/// Writes `world → body` at the pose's time into `out` (its frame names kept, no allocation).
pub fn set_world_from_body(out: &mut FrameTransform, pose: &Pose) {
    out.timestamp = Some(timestamp(pose.stamp_ns));
    out.translation = Some(vector3(pose.position_m));
    out.rotation = Some(quaternion(pose.world_from_body));
}

/// A transform from `parent` to `child`: the child's origin and rotation in the parent.
pub fn frame_transform(parent: &str, child: &str, translation_m: [f64; 3], rotation_wxyz: [f64; 4]) -> FrameTransform {
    FrameTransform {
        timestamp: Some(timestamp(0)),
        parent_frame_id: parent.to_string(),
        child_frame_id: child.to_string(),
        translation: Some(vector3(translation_m)),
        rotation: Some(quaternion(rotation_wxyz)),
    }
}

/// Writes the pose into `out` (its frame name kept).
pub fn set_pose_in_frame(out: &mut PoseInFrame, pose: &Pose) {
    out.timestamp = Some(timestamp(pose.stamp_ns));
    out.pose = Some(body_pose(pose));
}

/// A `PointCloud` of [`WorldPoint`]s without its data: `x, y, z, intensity` as `f32` at
/// offsets 0, 4, 8, 12, stride 16, in `frame`, at the frame's origin.
pub fn point_cloud_header(frame: &str) -> PointCloud {
    let field = |name: &str, offset: u32| PackedElementField {
        name: name.to_string(),
        offset,
        r#type: NumericType::Float32 as i32,
    };
    PointCloud {
        timestamp: Some(timestamp(0)),
        frame_id: frame.to_string(),
        pose: Some(FoxPose { position: Some(vector3([0.0; 3])), orientation: Some(quaternion([1.0, 0.0, 0.0, 0.0])) }),
        point_stride: core::mem::size_of::<WorldPoint>() as u32,
        fields: vec![field("x", 0), field("y", 4), field("z", 8), field("intensity", 12)],
        data: foxglove::bytes::Bytes::new(),
    }
}

/// Protobuf field 6 of `PointCloud` (`bytes data`), length-delimited: tag `(6 << 3) | 2`.
const POINT_CLOUD_DATA_TAG: u8 = (6 << 3) | 2;

fn put_varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8 & 0x7f) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

/// Encodes `header` (whose `data` is empty) followed by `points` as its `data` into `out`,
/// replacing what `out` held: protobuf takes fields in any order, so the points are written
/// straight from the bus sample into the message, without building a `Bytes` of them.
pub fn encode_point_cloud(out: &mut Vec<u8>, header: &PointCloud, points: &[WorldPoint]) {
    out.clear();
    // A Vec grows as needed: encoding into it cannot fail.
    let _ = foxglove::Encode::encode(header, out);
    let n = core::mem::size_of_val(points);
    out.reserve(n + 11);
    out.push(POINT_CLOUD_DATA_TAG);
    put_varint(out, n as u64);
    for p in points {
        for c in p.position_m {
            out.extend_from_slice(&c.to_le_bytes());
        }
        out.extend_from_slice(&p.intensity.to_le_bytes());
    }
}

/// Puts a revolution's returns into `bins` even angular bins over the full circle, for
/// Foxglove's `LaserScan` (evenly spaced beams from `start_angle` to `end_angle`): each
/// return goes to the nearest bin, moving it by at most half a bin; where two fall into one
/// bin the nearer is kept. Bins without a return are NaN, which Foxglove does not draw.
/// `out` keeps its vectors: no allocation once they have grown to `bins`.
pub fn bin_scan(out: &mut LaserScan, scan: &LidarScan, bins: usize) -> BinStats {
    let bins = bins.max(1);
    let step = core::f64::consts::TAU / bins as f64;
    out.timestamp = Some(timestamp(scan.stamp_ns));
    out.start_angle = 0.0;
    out.end_angle = step * (bins - 1) as f64;
    out.ranges.clear();
    out.ranges.resize(bins, f64::NAN);
    out.intensities.clear();
    out.intensities.resize(bins, 0.0);
    let mut stats = BinStats::default();
    let n = scan.len();
    for i in 0..n {
        let range = f64::from(scan.range_m[i]);
        let angle = f64::from(scan.angle_rad[i]);
        if !(range.is_finite() && range > 0.0 && angle.is_finite()) {
            continue;
        }
        stats.returns += 1;
        let bin = ((angle.rem_euclid(core::f64::consts::TAU) / step).round() as usize) % bins;
        let slot = &mut out.ranges[bin];
        if slot.is_nan() || range < *slot {
            if !slot.is_nan() {
                stats.merged += 1;
            }
            *slot = range;
            out.intensities[bin] = f64::from(scan.intensity[i]);
        } else {
            stats.merged += 1;
        }
    }
    stats
}

/// What [`bin_scan`] did with a revolution.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BinStats {
    /// Returns (finite range above zero).
    pub returns: u32,
    /// Returns that shared a bin with a nearer one and were left out.
    pub merged: u32,
}

/// A standstill event as a log line.
pub fn motion_log(event: &MotionEvent) -> Log {
    let source = StandstillSource::from_u32(event.source).map_or("unknown", StandstillSource::name);
    let message = match event.event_kind() {
        Some(MotionEventKind::StandstillBegan) => {
            let v = event.velocity_removed_m_s;
            let removed = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            let phase_s = event.event_time_ns.saturating_sub(event.phase_start_ns) as f64 * 1e-9;
            format!(
                "standstill began ({source}); the {phase_s:.2} s motion phase before it was corrected ({} samples, {removed:.4} m/s of drift removed, epoch {})",
                event.phase_samples, event.correction_epoch
            )
        }
        Some(MotionEventKind::StandstillEnded) => format!("standstill ended ({source}): moving"),
        None => format!("motion event of unknown kind {}", event.kind),
    };
    Log {
        timestamp: Some(timestamp(event.event_time_ns)),
        level: log::Level::Info as i32,
        message,
        name: "kestrel-estimator".to_string(),
        file: String::new(),
        line: 0,
    }
}

/// `/imu`'s JSON (`kestrel.Imu`): a field the sample holds no measurement of is null.
#[derive(Debug, serde::Serialize)]
pub struct ImuJson {
    stamp_ns: u64,
    seq: u64,
    gyro_rad_s: Option<[f64; 3]>,
    accel_m_s2: Option<[f64; 3]>,
    temperature_c: Option<f64>,
    gyro_saturated: bool,
    accel_saturated: bool,
}

/// An `imu/raw` sample as `/imu`'s JSON.
pub fn imu_json(s: &ImuSample) -> ImuJson {
    ImuJson {
        stamp_ns: s.stamp_ns,
        seq: s.seq,
        gyro_rad_s: s.has(ImuFlags::GYRO_VALID).then_some(s.gyro_rad_s),
        accel_m_s2: s.has(ImuFlags::ACCEL_VALID).then_some(s.accel_m_s2),
        temperature_c: s.has(ImuFlags::TEMPERATURE_VALID).then_some(s.temperature_c),
        gyro_saturated: s.has(ImuFlags::GYRO_SATURATED),
        accel_saturated: s.has(ImuFlags::ACCEL_SATURATED),
    }
}

/// `/range`'s JSON (`kestrel.Range`): the distance is null when the sample holds no valid
/// one, so that a plot shows a gap, not a 0.
#[derive(Debug, serde::Serialize)]
pub struct RangeJson {
    stamp_ns: u64,
    seq: u64,
    distance_m: Option<f32>,
    valid: bool,
    strength: f32,
    min_range_m: f32,
    /// Non-finite (a bag's "no maximum") is written as null by serde_json.
    max_range_m: f32,
}

/// A `range/down` sample as `/range`'s JSON.
pub fn range_json(r: &RangeSample) -> RangeJson {
    RangeJson {
        stamp_ns: r.stamp_ns,
        seq: r.seq,
        distance_m: r.is_valid().then_some(r.distance_m),
        valid: r.is_valid(),
        strength: r.strength,
        min_range_m: r.min_range_m,
        max_range_m: r.max_range_m,
    }
}

#[cfg(test)]
mod tests {
    use foxglove::Encode;

    use super::*;

    #[test]
    fn quaternions_keep_their_rotation_and_bad_ones_become_the_identity() {
        // 90° about z: w = cos 45°, z = sin 45°.
        let h = core::f64::consts::FRAC_1_SQRT_2;
        let q = quaternion([h, 0.0, 0.0, h]);
        assert_eq!((q.x, q.y, q.z, q.w), (0.0, 0.0, h, h));
        let q = quaternion([2.0, 0.0, 0.0, 0.0]);
        assert_eq!((q.x, q.w), (0.0, 1.0));
        for bad in [[0.0; 4], [f64::NAN, 0.0, 0.0, 1.0]] {
            let q = quaternion(bad);
            assert_eq!((q.x, q.y, q.z, q.w), (0.0, 0.0, 0.0, 1.0));
        }
    }

    #[test]
    fn a_pose_becomes_world_to_body_at_its_own_time() {
        let pose = Pose {
            stamp_ns: 12_345_678_901,
            seq: 1,
            imu_seq: 1,
            world_from_body: [1.0, 0.0, 0.0, 0.0],
            position_m: [1.0, 2.0, 3.0],
            velocity_m_s: [0.0; 3],
            source_stamp_ns: 0,
            motion_state: 1,
            correction_epoch: 0,
        };
        let mut t = frame_transform("world", "body", [0.0; 3], [1.0, 0.0, 0.0, 0.0]);
        set_world_from_body(&mut t, &pose);
        assert_eq!((t.parent_frame_id.as_str(), t.child_frame_id.as_str()), ("world", "body"));
        let ts = t.timestamp.expect("stamp");
        assert_eq!((ts.sec(), ts.nsec()), (12, 345_678_901));
        let v = t.translation.expect("translation");
        assert_eq!((v.x, v.y, v.z), (1.0, 2.0, 3.0));
    }

    #[test]
    fn a_point_cloud_carries_the_points_bytes_as_prost_would() {
        let points = [
            WorldPoint { position_m: [1.0, -2.0, 3.5], intensity: 7.0 },
            WorldPoint { position_m: [0.25, 0.0, -1.0], intensity: 0.0 },
        ];
        let mut header = point_cloud_header("world");
        header.timestamp = Some(timestamp(5_000_000_001));
        let mut ours = Vec::new();
        encode_point_cloud(&mut ours, &header, &points);
        // The same message with `data` filled, encoded by prost in field order.
        let mut data = Vec::new();
        for p in &points {
            for c in p.position_m.iter().chain([p.intensity].iter()) {
                data.extend_from_slice(&c.to_le_bytes());
            }
        }
        let mut full = header.clone();
        full.data = foxglove::bytes::Bytes::from(data);
        let mut theirs = Vec::new();
        full.encode(&mut theirs).expect("encodes");
        assert_eq!(ours, theirs);
    }

    #[test]
    fn scans_are_binned_to_the_nearest_even_beam_and_the_nearer_return_wins() {
        let mut scan = LidarScan::boxed();
        scan.stamp_ns = 7;
        let step = core::f64::consts::TAU / 8.0;
        scan.push(0, (step * 1.1) as f32, 2.0, 10); // bin 1
        scan.push(0, (step * 0.9) as f32, 1.5, 20); // bin 1, nearer: kept
        scan.push(0, (-step) as f32, 3.0, 30); // bin 7
        scan.push(0, (step * 7.6) as f32, 4.0, 40); // wraps to bin 0
        scan.push(0, 0.0, 0.0, 50); // no return
        scan.push(0, f32::NAN, 1.0, 60); // bad angle
        let mut out = LaserScan::default();
        let stats = bin_scan(&mut out, &scan, 8);
        assert_eq!(stats, BinStats { returns: 4, merged: 1 });
        assert_eq!(out.ranges.len(), 8);
        assert_eq!((out.ranges[1], out.intensities[1]), (1.5, 20.0));
        assert_eq!(out.ranges[7], 3.0);
        assert_eq!(out.ranges[0], 4.0);
        assert!(out.ranges[2..7].iter().all(|r| r.is_nan()));
        assert!((out.end_angle - 7.0 * step).abs() < 1e-12);
    }

    #[test]
    fn motion_events_read_as_sentences() {
        let mut e = MotionEvent {
            stamp_ns: 3_000_000_000,
            seq: 0,
            event_time_ns: 2_000_000_000,
            phase_start_ns: 500_000_000,
            velocity_removed_m_s: [0.03, 0.04, 0.0],
            kind: MotionEventKind::StandstillBegan as u32,
            source: StandstillSource::Lidar as u32,
            correction_epoch: 3,
            phase_samples: 1500,
            reserved: 0,
        };
        let log = motion_log(&e);
        assert!(log.message.contains("standstill began (lidar)") && log.message.contains("1.50 s"), "{}", log.message);
        assert!(log.message.contains("0.0500 m/s"), "{}", log.message);
        e.kind = 99;
        assert!(motion_log(&e).message.contains("unknown kind 99"));
    }

    #[test]
    fn imu_and_range_json_say_null_where_the_sample_holds_no_value() {
        let mut s = ImuSample::new(5, 7, [0.1, -0.2, 0.3], [0.0, 0.0, 9.81]);
        s.flags &= !ImuFlags::GYRO_VALID;
        s.flags |= ImuFlags::ACCEL_SATURATED;
        let v = serde_json::to_value(imu_json(&s)).expect("JSON");
        assert_eq!(
            v,
            serde_json::json!({"stamp_ns": 5, "seq": 7, "gyro_rad_s": null, "accel_m_s2": [0.0, 0.0, 9.81],
                "temperature_c": null, "gyro_saturated": false, "accel_saturated": true})
        );
        let mut r = RangeSample::new(9, 1, 0.05, 0.1, f32::INFINITY);
        let v = serde_json::to_value(range_json(&r)).expect("JSON");
        assert_eq!(
            (v["distance_m"].is_null(), &v["valid"], v["max_range_m"].is_null()),
            (true, &serde_json::json!(false), true)
        );
        r.distance_m = 1.25;
        let v = serde_json::to_value(range_json(&r)).expect("JSON");
        assert_eq!((v["distance_m"].as_f64(), &v["valid"]), (Some(1.25), &serde_json::json!(true)));
    }
}
