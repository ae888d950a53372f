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

use core::borrow::BorrowMut;
use core::mem::size_of;

use kestrel_types::payload::{read_payload, slice_bytes};
use kestrel_types::{
    ChunkElement, ChunkHeader, ChunkRef, ChunkTopic, Packing, Payload, Sample, SamplePayload, SampleRef, SampleTopic,
    SampleVisitor, Topic, TopicVisitor,
};
use serde_json::{Value, json};

#[cfg(not(target_endian = "little"))]
compile_error!("the kestrel-repr-c encoding is little-endian; a big-endian host would need byte swapping");

/// MCAP message encoding of the lossless channels.
pub const MESSAGE_ENCODING: &str = "kestrel-repr-c";
/// MCAP schema encoding of the lossless channels.
pub const SCHEMA_ENCODING: &str = "kestrel-layout-json";

/// A lossless message that does not decode.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The message has the wrong number of bytes for its type.
    #[error("{type_name}: {len} bytes, expected {expected}")]
    Length {
        /// The payload type.
        type_name: &'static str,
        /// Bytes the message has.
        len: usize,
        /// Bytes it should have.
        expected: String,
    },
    /// A count in the header does not fit the type.
    #[error("{type_name}: {field} = {value} exceeds {max}")]
    Count {
        /// The payload type.
        type_name: &'static str,
        /// The count's field.
        field: &'static str,
        /// Its value.
        value: u64,
        /// The most the type holds.
        max: usize,
    },
}

fn read_u32(bytes: &[u8], at: usize) -> u32 {
    let mut b = [0u8; 4];
    b.copy_from_slice(&bytes[at..at + 4]);
    u32::from_le_bytes(b)
}

/// Appends a payload's lossless bytes: its memory, or for packed types the header and the
/// first `count` entries of each array.
fn encode_payload<T: Payload>(value: &T, out: &mut Vec<u8>) {
    let bytes = value.as_bytes();
    let Some(p) = T::PACKING else {
        out.extend_from_slice(bytes);
        return;
    };
    // The count is clamped to the capacity and written clamped, so the message always decodes.
    let n = (read_u32(bytes, p.count_offset) as usize).min(p.capacity);
    let start = out.len();
    out.reserve(packed_len(&p, n));
    out.extend_from_slice(&bytes[..p.header_len]);
    out[start + p.count_offset..start + p.count_offset + 4].copy_from_slice(&(n as u32).to_le_bytes());
    for a in p.arrays {
        out.extend_from_slice(&bytes[a.offset..a.offset + n * a.elem_size]);
    }
}

fn packed_len(p: &Packing, n: usize) -> usize {
    p.header_len + n * p.arrays.iter().map(|a| a.elem_size).sum::<usize>()
}

/// Appends the lossless encoding of `sample` to `out` (cleared first). Allocates only when
/// `out` has to grow.
pub fn encode(sample: SampleRef<'_>, out: &mut Vec<u8>) {
    struct Encode<'o>(&'o mut Vec<u8>);
    impl<'a> SampleVisitor<'a> for Encode<'_> {
        type Output = ();
        fn sample<T: SamplePayload>(self, _: SampleTopic<T>, value: &'a T) {
            encode_payload(value, self.0);
        }
        fn chunk<H: ChunkHeader, E: ChunkElement>(self, _: ChunkTopic<H, E>, chunk: ChunkRef<'a, H, E>) {
            self.0.extend_from_slice(chunk.header.as_bytes());
            self.0.extend_from_slice(slice_bytes(chunk.elements));
        }
    }
    out.clear();
    sample.visit(Encode(out));
}

/// Decodes the lossless bytes of one `T` into `value` (a packed type's unused tail is
/// zeroed), without allocating: what a replay into shared memory or a reused buffer uses.
pub fn decode_into<T: SamplePayload>(bytes: &[u8], value: &mut T) -> Result<(), DecodeError> {
    let type_name = T::versioned_name();
    let Some(p) = T::PACKING else {
        if bytes.len() != size_of::<T>() {
            return Err(DecodeError::Length { type_name, len: bytes.len(), expected: size_of::<T>().to_string() });
        }
        value.as_bytes_mut().copy_from_slice(bytes);
        return Ok(());
    };
    if bytes.len() < p.header_len {
        return Err(DecodeError::Length { type_name, len: bytes.len(), expected: format!(">= {}", p.header_len) });
    }
    let n = read_u32(bytes, p.count_offset) as usize;
    if n > p.capacity {
        let field = T::FIELDS.iter().find(|f| f.offset == p.count_offset).map_or("count", |f| f.name);
        return Err(DecodeError::Count { type_name, field, value: n as u64, max: p.capacity });
    }
    let expected = packed_len(&p, n);
    if bytes.len() != expected {
        return Err(DecodeError::Length { type_name, len: bytes.len(), expected: expected.to_string() });
    }
    let memory = value.as_bytes_mut();
    memory[..p.header_len].copy_from_slice(&bytes[..p.header_len]);
    let mut at = p.header_len;
    for a in p.arrays {
        let (used, all) = (n * a.elem_size, a.count * a.elem_size);
        memory[a.offset..a.offset + used].copy_from_slice(&bytes[at..at + used]);
        memory[a.offset + used..a.offset + all].fill(0);
        at += used;
    }
    Ok(())
}

/// Decodes a lossless message of `topic`.
pub fn decode(topic: Topic, bytes: &[u8]) -> Result<Sample, DecodeError> {
    struct Decode<'b>(&'b [u8]);
    impl TopicVisitor for Decode<'_> {
        type Output = Result<Sample, DecodeError>;
        fn sample<T: SamplePayload>(self, topic: SampleTopic<T>) -> Self::Output {
            let mut value = T::zeroed();
            decode_into::<T>(self.0, value.borrow_mut())?;
            Ok(topic.own(value))
        }
        fn chunk<H: ChunkHeader, E: ChunkElement>(self, topic: ChunkTopic<H, E>) -> Self::Output {
            let bytes = self.0;
            let type_name = H::versioned_name();
            let header: H = read_payload(bytes).ok_or_else(|| DecodeError::Length {
                type_name,
                len: bytes.len(),
                expected: format!(">= {}", size_of::<H>()),
            })?;
            let body = &bytes[size_of::<H>()..];
            let n = header.element_count() as usize;
            if body.len() != n * size_of::<E>() {
                let expected = size_of::<H>() + n * size_of::<E>();
                return Err(DecodeError::Length { type_name, len: bytes.len(), expected: expected.to_string() });
            }
            let elements = body.chunks_exact(size_of::<E>()).filter_map(read_payload::<E>).collect();
            Ok(topic.own(header, elements))
        }
    }
    topic.visit(Decode(bytes))
}

/// The `seq` of a lossless message without decoding all of it (every kestrel payload and
/// chunk header has it at a fixed offset); `None` when the message is too short.
pub fn peek_seq(topic: Topic, bytes: &[u8]) -> Option<u64> {
    struct SeqOffset;
    impl TopicVisitor for SeqOffset {
        type Output = Option<usize>;
        fn sample<T: SamplePayload>(self, _: SampleTopic<T>) -> Self::Output {
            T::field("seq").map(|f| f.offset)
        }
        fn chunk<H: ChunkHeader, E: ChunkElement>(self, _: ChunkTopic<H, E>) -> Self::Output {
            H::field("seq").map(|f| f.offset)
        }
    }
    let at = topic.visit(SeqOffset)?;
    let b = bytes.get(at..at + 8)?;
    Some(u64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
}

/// A payload's layout as the schema writes it: type name, size, alignment, and every field's
/// offset, C type and count.
fn struct_layout<T: Payload>() -> Value {
    let fields: Vec<Value> = T::FIELDS
        .iter()
        .map(|f| {
            if f.count == 1 {
                json!({ "name": f.name, "offset": f.offset, "type": f.c_type })
            } else {
                json!({ "name": f.name, "offset": f.offset, "type": f.c_type, "count": f.count })
            }
        })
        .collect();
    json!({ "type": T::versioned_name(), "size": size_of::<T>(), "align": align_of::<T>(), "fields": fields })
}

/// The schema name of `topic`'s lossless channel: the payload's type name, or for chunk
/// topics `Header+[Element]`.
pub fn schema_name(topic: Topic) -> String {
    match topic.header_type_name() {
        Some(h) => format!("{h}+[{}]", topic.payload_type_name()),
        None => topic.payload_type_name().to_string(),
    }
}

/// How a packed payload's message is laid out, in words.
fn packed_message<T: Payload>(p: &Packing) -> String {
    let name_at = |offset: usize| T::FIELDS.iter().find(|f| f.offset == offset).map_or("?", |f| f.name);
    let header: Vec<&str> = T::FIELDS.iter().filter(|f| f.offset < p.header_len).map(|f| f.name).collect();
    let arrays: Vec<&str> = p.arrays.iter().map(|a| a.name).collect();
    let count = name_at(p.count_offset);
    format!(
        "packed: bytes 0..{} of the struct ({}..{}), then {count} entries of {}, each array whole before the next; \
         entries at and after {count} are not stored and read back as 0",
        p.header_len,
        header.first().unwrap_or(&"?"),
        header.last().unwrap_or(&"?"),
        arrays.join(", "),
    )
}

/// The schema document of `topic`'s lossless channel (JSON, see the module doc).
pub fn schema(topic: Topic) -> Vec<u8> {
    struct Schema;
    impl TopicVisitor for Schema {
        type Output = Value;
        fn sample<T: SamplePayload>(self, _: SampleTopic<T>) -> Value {
            let message = match T::PACKING {
                Some(p) => packed_message::<T>(&p),
                None => format!("the {} bytes of one {}", size_of::<T>(), T::versioned_name()),
            };
            json!({ "kestrel_layout": 1, "byte_order": "little", "message": message, "struct": struct_layout::<T>() })
        }
        fn chunk<H: ChunkHeader, E: ChunkElement>(self, _: ChunkTopic<H, E>) -> Value {
            json!({
                "kestrel_layout": 1,
                "byte_order": "little",
                "message": format!(
                    "the {} bytes, then the header's count of {} elements back to back",
                    H::versioned_name(),
                    E::versioned_name()
                ),
                "header": struct_layout::<H>(),
                "element": struct_layout::<E>(),
            })
        }
    }
    // Serialising a json! value cannot fail.
    serde_json::to_vec_pretty(&topic.visit(Schema)).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;
    use kestrel_types::*;

    /// Bytes of a `LidarScan` before its point arrays, and of one point packed.
    const SCAN_HEADER_LEN: usize = core::mem::offset_of!(LidarScan, time_offset_ns);
    const SCAN_POINT_LEN: usize = 4 + 4 + 4 + 2;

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
        encode(LIDAR_SCAN.wrap(&scan), &mut bytes);
        assert_eq!(bytes.len(), SCAN_HEADER_LEN + 500 * SCAN_POINT_LEN);
        let Sample::LidarScan(back) = decode(Topic::LidarScan, &bytes).expect("decodes") else { panic!("not a scan") };
        assert!(*scan == *back);
        assert_eq!(back.range_m[600], 0.0);
        let mut again = Vec::new();
        encode(LIDAR_SCAN.wrap(&back), &mut again);
        assert_eq!(bytes, again);
        // Decoding into a used scan clears what was behind the count.
        let mut reused = scan_with(900);
        decode_into(&bytes, &mut *reused).expect("decodes");
        assert!(*reused == *scan && reused.range_m[700] == 0.0);
    }

    #[test]
    fn fixed_types_are_their_own_bytes() {
        let imu = ImuSample::new(5, 6, [1.0, 2.0, 3.0], [4.0, 5.0, 6.0]);
        let mut bytes = Vec::new();
        encode(IMU_RAW.wrap(&imu), &mut bytes);
        assert_eq!(bytes.len(), 112);
        assert_eq!(&bytes[16..24], &6u64.to_le_bytes());
        assert_eq!(decode(Topic::ImuRaw, &bytes), Ok(Sample::ImuRaw(imu)));
        assert_eq!(peek_seq(Topic::ImuRaw, &bytes), Some(6));
    }

    #[test]
    fn chunks_round_trip() {
        let header = PointChunkHeader { seq: 3, point_count: 2, frame: 1, ..Default::default() };
        let points = [WorldPoint { position_m: [1.0, 2.0, 3.0], intensity: 4.0 }; 2];
        let mut bytes = Vec::new();
        encode(POINTS.wrap(&header, &points), &mut bytes);
        assert_eq!(bytes.len(), 48 + 32);
        assert_eq!(decode(Topic::Points, &bytes), Ok(POINTS.own(header, points.to_vec())));
        assert_eq!(peek_seq(Topic::Points, &bytes), Some(3));
    }

    #[test]
    fn wrong_lengths_and_counts_are_errors() {
        assert!(matches!(decode(Topic::ImuRaw, &[0u8; 111]), Err(DecodeError::Length { .. })));
        let mut bytes = Vec::new();
        encode(LIDAR_SCAN.wrap(&scan_with(3)), &mut bytes);
        bytes.pop();
        assert!(matches!(decode(Topic::LidarScan, &bytes), Err(DecodeError::Length { .. })));
        let mut huge = vec![0u8; SCAN_HEADER_LEN];
        huge[32..36].copy_from_slice(&5000u32.to_le_bytes());
        assert_eq!(
            decode(Topic::LidarScan, &huge),
            Err(DecodeError::Count { type_name: "kestrel.LidarScan.v1", field: "point_count", value: 5000, max: 4096 })
        );
        let header = PoseChunkHeader { pose_count: 10, ..Default::default() };
        let mut bytes = Vec::new();
        encode(POSE_CORRECTED.wrap(&header, &[]), &mut bytes);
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
        let doc: Value = serde_json::from_slice(&schema(Topic::LidarScan)).expect("json");
        assert_eq!(
            doc["message"],
            "packed: bytes 0..40 of the struct (stamp_ns..flags), then point_count entries of time_offset_ns, \
             angle_rad, range_m, intensity, each array whole before the next; entries at and after point_count \
             are not stored and read back as 0"
        );
        let doc: Value = serde_json::from_slice(&schema(Topic::ImuHealth)).expect("json");
        assert_eq!(doc["struct"]["fields"][9], json!({"name": "source", "offset": 64, "type": "char", "count": 64}));
    }
}
