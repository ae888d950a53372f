//! The lossless kestrel channels: every payload as its own `#[repr(C)]` bytes, with a schema
//! that writes out the layout, so a replay publishes exactly what was recorded.
//!
//! - message encoding [`MESSAGE_ENCODING`] (`kestrel-repr-c`): the payload's bytes as they
//!   lie in shared memory, little-endian, no framing. Chunk topics: the user header's bytes,
//!   then the slice's elements back to back. `lidar/scan` is the one packed type: the 40-byte
//!   header, then the first `point_count` entries of `time_offset_ns`, `angle_rad`,
//!   `range_m` and `intensity`, in that order (the struct's unused tail up to its capacity of
//!   4096 is not meaningful, and often holds stale bytes of an earlier scan).
//! - schema encoding [`SCHEMA_ENCODING`] (`kestrel-layout-json`): a JSON document naming the
//!   type, its size and alignment and every field's offset, C type and count, generated
//!   from the Rust types with `offset_of!`, so it cannot drift from them.

use core::mem::{offset_of, size_of};

use kestrel_types::{
    Health, ImuSample, LIDAR_SCAN_CAPACITY, LidarScan, MotionEvent, PointChunkHeader, Pose, PoseChunkHeader, Topic,
    TopicKind, WorldPoint,
};
use serde_json::{Value, json};

use crate::sample::{Sample, SampleRef};

#[cfg(not(target_endian = "little"))]
compile_error!("the kestrel-repr-c encoding is little-endian; a big-endian host would need byte swapping");

/// MCAP message encoding of the lossless channels.
pub const MESSAGE_ENCODING: &str = "kestrel-repr-c";
/// MCAP schema encoding of the lossless channels.
pub const SCHEMA_ENCODING: &str = "kestrel-layout-json";
/// Bytes of a `LidarScan` before its point arrays.
pub const SCAN_HEADER_LEN: usize = offset_of!(LidarScan, time_offset_ns);
/// Bytes one scan point takes in the packed form.
pub const SCAN_POINT_LEN: usize = 4 + 4 + 4 + 2;

/// A lossless message that does not decode.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The message has the wrong number of bytes for its type.
    #[error("{type_name}: {len} bytes, expected {expected}")]
    Length { type_name: &'static str, len: usize, expected: String },
    /// A count in the header does not fit the type.
    #[error("{type_name}: {field} = {value} exceeds {max}")]
    Count { type_name: &'static str, field: &'static str, value: u64, max: usize },
}

/// Types whose every bit pattern is a valid value and which have no padding bytes, so their
/// memory can be viewed as bytes and any bytes of the right length are a value.
///
/// # Safety
/// Implement only for `#[repr(C)]` types made of integers and floats whose size equals
/// the sum of their fields' sizes (checked below for every implementation).
unsafe trait Plain: Sized {}

macro_rules! plain {
    ($t:ty, $fields_len:expr) => {
        // SAFETY: repr(C), integer and float fields only; the assert proves no padding.
        unsafe impl Plain for $t {}
        const _: () = assert!(size_of::<$t>() == $fields_len, "padding in a Plain type");
    };
}
plain!(ImuSample, 8 * 3 + 8 * 3 * 3 + 8 + 4 + 4);
plain!(LidarScan, 8 * 4 + 4 * 2 + LIDAR_SCAN_CAPACITY * (4 + 4 + 4 + 2));
plain!(Pose, 8 * 3 + 8 * 4 + 8 * 3 * 2 + 8 + 4 + 4);
plain!(PoseChunkHeader, 8 * 3 + 4 * 4);
plain!(MotionEvent, 8 * 4 + 8 * 3 + 4 * 4 + 8);
plain!(Health, 8 * 7 + 4 * 2 + 64);
plain!(PointChunkHeader, 8 * 4 + 4 * 4);
plain!(WorldPoint, 4 * 4);

fn bytes_of<T: Plain>(value: &T) -> &[u8] {
    // SAFETY: Plain types have no padding, so every byte is initialised.
    unsafe { core::slice::from_raw_parts((value as *const T).cast::<u8>(), size_of::<T>()) }
}

fn slice_bytes<T: Plain>(values: &[T]) -> &[u8] {
    // SAFETY: as above, for a contiguous slice.
    unsafe { core::slice::from_raw_parts(values.as_ptr().cast::<u8>(), core::mem::size_of_val(values)) }
}

fn read_plain<T: Plain + Copy>(bytes: &[u8]) -> T {
    debug_assert!(bytes.len() >= size_of::<T>());
    // SAFETY: the caller checked the length; any bytes are a valid Plain value; the read is
    // unaligned because MCAP gives no alignment.
    unsafe { bytes.as_ptr().cast::<T>().read_unaligned() }
}

fn read_vec<T: Plain + Copy>(bytes: &[u8]) -> Vec<T> {
    bytes.chunks_exact(size_of::<T>()).map(read_plain::<T>).collect()
}

fn exact<T: Plain + Copy>(type_name: &'static str, bytes: &[u8]) -> Result<T, DecodeError> {
    if bytes.len() != size_of::<T>() {
        return Err(DecodeError::Length { type_name, len: bytes.len(), expected: size_of::<T>().to_string() });
    }
    Ok(read_plain(bytes))
}

/// Appends the lossless encoding of `sample` to `out` (cleared first). Allocates only when
/// `out` has to grow.
pub fn encode(sample: SampleRef<'_>, out: &mut Vec<u8>) {
    out.clear();
    match sample {
        SampleRef::Imu(s) => out.extend_from_slice(bytes_of(s)),
        SampleRef::Scan(s) => encode_scan(s, out),
        SampleRef::Pose(s) => out.extend_from_slice(bytes_of(s)),
        SampleRef::Motion(s) => out.extend_from_slice(bytes_of(s)),
        SampleRef::Health(s) => out.extend_from_slice(bytes_of(s)),
        SampleRef::Poses(h, p) => {
            out.extend_from_slice(bytes_of(h));
            out.extend_from_slice(slice_bytes(p));
        }
        SampleRef::Points(h, p) => {
            out.extend_from_slice(bytes_of(h));
            out.extend_from_slice(slice_bytes(p));
        }
    }
}

fn encode_scan(scan: &LidarScan, out: &mut Vec<u8>) {
    let n = scan.len();
    out.reserve(SCAN_HEADER_LEN + n * SCAN_POINT_LEN);
    out.extend_from_slice(&bytes_of(scan)[..SCAN_HEADER_LEN]);
    // point_count is clamped to the capacity by len(); write the clamped value so the
    // message always decodes.
    let count_at = offset_of!(LidarScan, point_count);
    out[count_at..count_at + 4].copy_from_slice(&(n as u32).to_le_bytes());
    for v in &scan.time_offset_ns[..n] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    for v in &scan.angle_rad[..n] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    for v in &scan.range_m[..n] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    for v in &scan.intensity[..n] {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

/// Decodes a packed scan into `scan` (whose unused tail is zeroed).
pub fn decode_scan_into(bytes: &[u8], scan: &mut LidarScan) -> Result<(), DecodeError> {
    const NAME: &str = "kestrel.LidarScan.v1";
    if bytes.len() < SCAN_HEADER_LEN {
        return Err(DecodeError::Length {
            type_name: NAME,
            len: bytes.len(),
            expected: format!(">= {SCAN_HEADER_LEN}"),
        });
    }
    let count_at = offset_of!(LidarScan, point_count);
    let mut count = [0u8; 4];
    count.copy_from_slice(&bytes[count_at..count_at + 4]);
    let n = u32::from_le_bytes(count) as usize;
    if n > LIDAR_SCAN_CAPACITY {
        return Err(DecodeError::Count {
            type_name: NAME,
            field: "point_count",
            value: n as u64,
            max: LIDAR_SCAN_CAPACITY,
        });
    }
    let expected = SCAN_HEADER_LEN + n * SCAN_POINT_LEN;
    if bytes.len() != expected {
        return Err(DecodeError::Length { type_name: NAME, len: bytes.len(), expected: expected.to_string() });
    }
    // SAFETY: LidarScan is Plain: writing any bytes over its header leaves a valid value.
    let header = unsafe { core::slice::from_raw_parts_mut((scan as *mut LidarScan).cast::<u8>(), SCAN_HEADER_LEN) };
    header.copy_from_slice(&bytes[..SCAN_HEADER_LEN]);
    let mut at = SCAN_HEADER_LEN;
    let mut take = |len: usize| {
        let part = &bytes[at..at + len * n];
        at += len * n;
        part
    };
    for (dst, src) in scan.time_offset_ns.iter_mut().zip(take(4).chunks_exact(4)) {
        *dst = u32::from_le_bytes([src[0], src[1], src[2], src[3]]);
    }
    for (dst, src) in scan.angle_rad.iter_mut().zip(take(4).chunks_exact(4)) {
        *dst = f32::from_le_bytes([src[0], src[1], src[2], src[3]]);
    }
    for (dst, src) in scan.range_m.iter_mut().zip(take(4).chunks_exact(4)) {
        *dst = f32::from_le_bytes([src[0], src[1], src[2], src[3]]);
    }
    for (dst, src) in scan.intensity.iter_mut().zip(take(2).chunks_exact(2)) {
        *dst = u16::from_le_bytes([src[0], src[1]]);
    }
    scan.time_offset_ns[n..].fill(0);
    scan.angle_rad[n..].fill(0.0);
    scan.range_m[n..].fill(0.0);
    scan.intensity[n..].fill(0);
    Ok(())
}

fn chunk<H: Plain + Copy, T: Plain + Copy>(
    type_name: &'static str,
    bytes: &[u8],
    count: impl Fn(&H) -> u32,
) -> Result<(H, Vec<T>), DecodeError> {
    if bytes.len() < size_of::<H>() {
        return Err(DecodeError::Length { type_name, len: bytes.len(), expected: format!(">= {}", size_of::<H>()) });
    }
    let header: H = read_plain(bytes);
    let body = &bytes[size_of::<H>()..];
    let n = count(&header) as usize;
    if body.len() != n * size_of::<T>() {
        let expected = size_of::<H>() + n * size_of::<T>();
        return Err(DecodeError::Length { type_name, len: bytes.len(), expected: expected.to_string() });
    }
    Ok((header, read_vec(body)))
}

/// Decodes a lossless message of `topic`.
pub fn decode(topic: Topic, bytes: &[u8]) -> Result<Sample, DecodeError> {
    Ok(match topic {
        Topic::ImuRaw => Sample::Imu(exact("kestrel.ImuSample.v1", bytes)?),
        Topic::LidarScan => {
            let mut scan = LidarScan::boxed();
            decode_scan_into(bytes, &mut scan)?;
            Sample::Scan(scan)
        }
        Topic::PoseLive => Sample::Pose(exact("kestrel.Pose.v1", bytes)?),
        Topic::Motion => Sample::Motion(exact("kestrel.MotionEvent.v1", bytes)?),
        Topic::ImuHealth | Topic::LidarHealth => Sample::Health(exact("kestrel.Health.v1", bytes)?),
        Topic::PoseCorrected => {
            let (h, p) = chunk::<PoseChunkHeader, Pose>("kestrel.PoseChunkHeader.v1", bytes, |h| h.pose_count)?;
            Sample::Poses(h, p)
        }
        Topic::Points | Topic::Map => {
            let (h, p) =
                chunk::<PointChunkHeader, WorldPoint>("kestrel.PointChunkHeader.v1", bytes, |h| h.point_count)?;
            Sample::Points(h, p)
        }
    })
}

/// The `seq` of a lossless message without decoding all of it (every kestrel type has it at
/// a fixed offset); `None` when the message is too short.
pub fn peek_seq(topic: Topic, bytes: &[u8]) -> Option<u64> {
    let at = match topic {
        Topic::ImuRaw => offset_of!(ImuSample, seq),
        Topic::LidarScan => offset_of!(LidarScan, seq),
        Topic::PoseLive => offset_of!(Pose, seq),
        Topic::Motion => offset_of!(MotionEvent, seq),
        Topic::ImuHealth | Topic::LidarHealth => offset_of!(Health, seq),
        Topic::PoseCorrected => offset_of!(PoseChunkHeader, seq),
        Topic::Points | Topic::Map => offset_of!(PointChunkHeader, seq),
    };
    let b = bytes.get(at..at + 8)?;
    Some(u64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
}

fn field(name: &str, offset: usize, c_type: &str, count: usize) -> Value {
    if count == 1 {
        json!({ "name": name, "offset": offset, "type": c_type })
    } else {
        json!({ "name": name, "offset": offset, "type": c_type, "count": count })
    }
}

macro_rules! f {
    ($t:ty, $name:ident, $c:literal) => {
        field(stringify!($name), offset_of!($t, $name), $c, 1)
    };
    ($t:ty, $name:ident, $c:literal, $n:expr) => {
        field(stringify!($name), offset_of!($t, $name), $c, $n)
    };
}

fn struct_layout(topic_type: &str) -> Value {
    let (size, align, fields) = match topic_type {
        "kestrel.ImuSample.v1" => (
            size_of::<ImuSample>(),
            align_of::<ImuSample>(),
            vec![
                f!(ImuSample, stamp_ns, "uint64_t"),
                f!(ImuSample, device_stamp_ns, "uint64_t"),
                f!(ImuSample, seq, "uint64_t"),
                f!(ImuSample, gyro_rad_s, "double", 3),
                f!(ImuSample, accel_m_s2, "double", 3),
                f!(ImuSample, mag_ut, "double", 3),
                f!(ImuSample, temperature_c, "double"),
                f!(ImuSample, flags, "uint32_t"),
                f!(ImuSample, reserved, "uint32_t"),
            ],
        ),
        "kestrel.LidarScan.v1" => (
            size_of::<LidarScan>(),
            align_of::<LidarScan>(),
            vec![
                f!(LidarScan, stamp_ns, "uint64_t"),
                f!(LidarScan, device_stamp_ns, "uint64_t"),
                f!(LidarScan, seq, "uint64_t"),
                f!(LidarScan, duration_ns, "uint64_t"),
                f!(LidarScan, point_count, "uint32_t"),
                f!(LidarScan, flags, "uint32_t"),
                f!(LidarScan, time_offset_ns, "uint32_t", LIDAR_SCAN_CAPACITY),
                f!(LidarScan, angle_rad, "float", LIDAR_SCAN_CAPACITY),
                f!(LidarScan, range_m, "float", LIDAR_SCAN_CAPACITY),
                f!(LidarScan, intensity, "uint16_t", LIDAR_SCAN_CAPACITY),
            ],
        ),
        "kestrel.Pose.v1" => (
            size_of::<Pose>(),
            align_of::<Pose>(),
            vec![
                f!(Pose, stamp_ns, "uint64_t"),
                f!(Pose, seq, "uint64_t"),
                f!(Pose, imu_seq, "uint64_t"),
                f!(Pose, world_from_body, "double", 4),
                f!(Pose, position_m, "double", 3),
                f!(Pose, velocity_m_s, "double", 3),
                f!(Pose, source_stamp_ns, "uint64_t"),
                f!(Pose, motion_state, "uint32_t"),
                f!(Pose, correction_epoch, "uint32_t"),
            ],
        ),
        "kestrel.PoseChunkHeader.v1" => (
            size_of::<PoseChunkHeader>(),
            align_of::<PoseChunkHeader>(),
            vec![
                f!(PoseChunkHeader, seq, "uint64_t"),
                f!(PoseChunkHeader, first_stamp_ns, "uint64_t"),
                f!(PoseChunkHeader, last_stamp_ns, "uint64_t"),
                f!(PoseChunkHeader, pose_count, "uint32_t"),
                f!(PoseChunkHeader, correction_epoch, "uint32_t"),
                f!(PoseChunkHeader, chunk_index, "uint32_t"),
                f!(PoseChunkHeader, chunk_count, "uint32_t"),
            ],
        ),
        "kestrel.MotionEvent.v1" => (
            size_of::<MotionEvent>(),
            align_of::<MotionEvent>(),
            vec![
                f!(MotionEvent, stamp_ns, "uint64_t"),
                f!(MotionEvent, seq, "uint64_t"),
                f!(MotionEvent, event_time_ns, "uint64_t"),
                f!(MotionEvent, phase_start_ns, "uint64_t"),
                f!(MotionEvent, velocity_removed_m_s, "double", 3),
                f!(MotionEvent, kind, "uint32_t"),
                f!(MotionEvent, source, "uint32_t"),
                f!(MotionEvent, correction_epoch, "uint32_t"),
                f!(MotionEvent, phase_samples, "uint32_t"),
                f!(MotionEvent, reserved, "uint64_t"),
            ],
        ),
        "kestrel.Health.v1" => (
            size_of::<Health>(),
            align_of::<Health>(),
            vec![
                f!(Health, stamp_ns, "uint64_t"),
                f!(Health, seq, "uint64_t"),
                f!(Health, frames_ok, "uint64_t"),
                f!(Health, checksum_errors, "uint64_t"),
                f!(Health, resyncs, "uint64_t"),
                f!(Health, reconnects, "uint64_t"),
                f!(Health, dropped, "uint64_t"),
                f!(Health, state, "uint32_t"),
                f!(Health, reserved, "uint32_t"),
                f!(Health, source, "char", kestrel_types::HEALTH_SOURCE_LEN),
            ],
        ),
        "kestrel.PointChunkHeader.v1" => (
            size_of::<PointChunkHeader>(),
            align_of::<PointChunkHeader>(),
            vec![
                f!(PointChunkHeader, seq, "uint64_t"),
                f!(PointChunkHeader, first_stamp_ns, "uint64_t"),
                f!(PointChunkHeader, last_stamp_ns, "uint64_t"),
                f!(PointChunkHeader, scan_seq, "uint64_t"),
                f!(PointChunkHeader, frame, "uint32_t"),
                f!(PointChunkHeader, point_count, "uint32_t"),
                f!(PointChunkHeader, correction_epoch, "uint32_t"),
                f!(PointChunkHeader, reserved, "uint32_t"),
            ],
        ),
        "kestrel.WorldPoint.v1" => (
            size_of::<WorldPoint>(),
            align_of::<WorldPoint>(),
            vec![f!(WorldPoint, position_m, "float", 3), f!(WorldPoint, intensity, "float")],
        ),
        _ => (0, 0, Vec::new()),
    };
    json!({ "type": topic_type, "size": size, "align": align, "fields": fields })
}

/// The schema name of `topic`'s lossless channel: the payload's type name, or for chunk
/// topics `Header+[Element]`.
pub fn schema_name(topic: Topic) -> String {
    match topic.header_type_name() {
        Some(h) => format!("{h}+[{}]", topic.payload_type_name()),
        None => topic.payload_type_name().to_string(),
    }
}

/// The schema document of `topic`'s lossless channel (JSON, see the module doc).
pub fn schema(topic: Topic) -> Vec<u8> {
    let doc = match (topic.kind(), topic.header_type_name()) {
        (TopicKind::Chunk, Some(header)) => json!({
            "kestrel_layout": 1,
            "byte_order": "little",
            "message": format!(
                "the {header} bytes, then the header's count of {} elements back to back",
                topic.payload_type_name()
            ),
            "header": struct_layout(header),
            "element": struct_layout(topic.payload_type_name()),
        }),
        _ if topic == Topic::LidarScan => json!({
            "kestrel_layout": 1,
            "byte_order": "little",
            "message": format!(
                "packed: bytes 0..{SCAN_HEADER_LEN} of the struct (stamp_ns..flags), then point_count entries \
                 of time_offset_ns, angle_rad, range_m, intensity, each array whole before the next; \
                 entries at and after point_count are not stored and read back as 0"
            ),
            "struct": struct_layout(topic.payload_type_name()),
        }),
        _ => json!({
            "kestrel_layout": 1,
            "byte_order": "little",
            "message": format!("the {} bytes of one {}", struct_layout(topic.payload_type_name())["size"], topic.payload_type_name()),
            "struct": struct_layout(topic.payload_type_name()),
        }),
    };
    // Serialising a json! value cannot fail.
    serde_json::to_vec_pretty(&doc).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scan_with(n: usize) -> Box<LidarScan> {
        let mut s = LidarScan::boxed();
        s.seq = 7;
        s.stamp_ns = 1_000;
        s.duration_ns = 99;
        s.flags = LidarScan::FLAG_INTENSITY_VALID;
        for i in 0..n {
            s.push(i as u32 * 10, i as f32 * 0.01, 1.0 + i as f32, i as u16);
        }
        s
    }

    #[test]
    fn scan_round_trips_and_drops_the_stale_tail() {
        let mut scan = scan_with(500);
        // Stale bytes behind point_count, as a reused shared-memory slot has them.
        scan.range_m[600] = 42.0;
        let mut bytes = Vec::new();
        encode(SampleRef::Scan(&scan), &mut bytes);
        assert_eq!(bytes.len(), SCAN_HEADER_LEN + 500 * SCAN_POINT_LEN);
        let Sample::Scan(back) = decode(Topic::LidarScan, &bytes).expect("decodes") else { panic!("not a scan") };
        assert!(SampleRef::Scan(&scan) == SampleRef::Scan(&back));
        assert_eq!(back.range_m[600], 0.0);
        let mut again = Vec::new();
        encode(SampleRef::Scan(&back), &mut again);
        assert_eq!(bytes, again);
    }

    #[test]
    fn fixed_types_are_their_own_bytes() {
        let imu = ImuSample::new(5, 6, [1.0, 2.0, 3.0], [4.0, 5.0, 6.0]);
        let mut bytes = Vec::new();
        encode(SampleRef::Imu(&imu), &mut bytes);
        assert_eq!(bytes.len(), 112);
        assert_eq!(&bytes[16..24], &6u64.to_le_bytes());
        assert_eq!(decode(Topic::ImuRaw, &bytes), Ok(Sample::Imu(imu)));
        assert_eq!(peek_seq(Topic::ImuRaw, &bytes), Some(6));
    }

    #[test]
    fn chunks_round_trip() {
        let header = PointChunkHeader { seq: 3, point_count: 2, frame: 1, ..Default::default() };
        let points = [WorldPoint { position_m: [1.0, 2.0, 3.0], intensity: 4.0 }; 2];
        let mut bytes = Vec::new();
        encode(SampleRef::Points(&header, &points), &mut bytes);
        assert_eq!(bytes.len(), 48 + 32);
        assert_eq!(decode(Topic::Points, &bytes), Ok(Sample::Points(header, points.to_vec())));
    }

    #[test]
    fn wrong_lengths_and_counts_are_errors() {
        assert!(matches!(decode(Topic::ImuRaw, &[0u8; 111]), Err(DecodeError::Length { .. })));
        let mut bytes = Vec::new();
        encode(SampleRef::Scan(&scan_with(3)), &mut bytes);
        bytes.pop();
        assert!(matches!(decode(Topic::LidarScan, &bytes), Err(DecodeError::Length { .. })));
        let mut huge = vec![0u8; SCAN_HEADER_LEN];
        huge[32..36].copy_from_slice(&5000u32.to_le_bytes());
        assert!(matches!(decode(Topic::LidarScan, &huge), Err(DecodeError::Count { .. })));
        let header = PoseChunkHeader { pose_count: 10, ..Default::default() };
        let mut bytes = Vec::new();
        encode(SampleRef::Poses(&header, &[]), &mut bytes);
        assert!(matches!(decode(Topic::PoseCorrected, &bytes), Err(DecodeError::Length { .. })));
        assert!(decode(Topic::Motion, &[]).is_err());
    }

    #[test]
    fn schemas_name_every_field_with_its_offset() {
        for topic in Topic::ALL {
            let doc: Value = serde_json::from_slice(&schema(topic)).expect("json");
            let layout = if topic.kind() == TopicKind::Chunk { &doc["header"] } else { &doc["struct"] };
            assert!(layout["fields"].as_array().is_some_and(|f| !f.is_empty()), "{topic:?}");
        }
        let doc: Value = serde_json::from_slice(&schema(Topic::ImuRaw)).expect("json");
        assert_eq!(
            doc["struct"]["fields"][3],
            json!({"name": "gyro_rad_s", "offset": 24, "type": "double", "count": 3})
        );
        assert_eq!(schema_name(Topic::Points), "kestrel.PointChunkHeader.v1+[kestrel.WorldPoint.v1]");
    }
}
