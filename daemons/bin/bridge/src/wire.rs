//! What a sample looks like on the Zenoh wire: a small header that names the payload's
//! versioned type and sizes, then the payload's own `#[repr(C)]` bytes (chunks: header,
//! padding to 8 bytes, elements), LZ4-compressed for chunk topics and large samples.
//!
//! | offset | field | |
//! | --- | --- | --- |
//! | 0 | magic | `KBR` and the wire version (1) |
//! | 4 | flags | bit 0: body LZ4-compressed (block format) |
//! | 5 | name length | of the payload (element) type name |
//! | 6 | header name length | of the chunk header type name, 0 for samples |
//! | 7 | reserved | 0 |
//! | 8 | element size | `u32` LE, bytes of the payload (element) |
//! | 12 | header size | `u32` LE, bytes of the chunk header, 0 for samples |
//! | 16 | count | `u32` LE, elements (1 for samples) |
//! | 20 | body length | `u32` LE, bytes of the body before compression |
//! | 24 | names | the type name, then the header type name |
//!
//! A receiver takes a message only when every name and size is the one its own topic
//! table says: a vehicle running another version of a type is refused with the names, never
//! read as the wrong layout. All byte orders are little-endian, as every target kestrel
//! runs on; the payload bytes themselves are native (little-endian) too.

use kestrel_types::{
    AlignedBytes, ChunkElement, ChunkHeader, ChunkRef, ChunkTopic, SamplePayload, SampleRef, SampleTopic,
    SampleVisitor, Topic, TopicVisitor, payload_ref, payload_slice,
};

const MAGIC: [u8; 4] = *b"KBR\x01";
const FLAG_LZ4: u8 = 1;
const FIXED_LEN: usize = 24;
/// Bodies above this many bytes are compressed (a pose is not worth it, a scan is).
const COMPRESS_ABOVE: usize = 1024;
/// The most elements a chunk may declare: far above any real chunk, so that a forged count
/// cannot make the receiver allocate without bound.
const MAX_ELEMENTS: u32 = 1 << 22;

/// Why a message was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    /// Too short, or not starting with kestrel's magic: not a kestrel bridge message.
    #[error("not a kestrel-bridge message ({len} bytes, no `KBR` magic)")]
    NotKestrel {
        /// Bytes received.
        len: usize,
    },
    /// A kestrel message of another wire version.
    #[error("kestrel-bridge wire version {0}, this bridge speaks version 1")]
    Version(u8),
    /// Another type, type version or layout than the local topic's.
    #[error(
        "type mismatch on {topic}: the peer sends {theirs}, this machine's {topic} is {ours}; refused (update one side)"
    )]
    TypeMismatch {
        /// The topic.
        topic: Topic,
        /// What the peer sent: names and sizes.
        theirs: String,
        /// What the local table says.
        ours: String,
    },
    /// Names and sizes right, body wrong: truncated, or not decompressible, or a count that
    /// does not match.
    #[error("malformed {topic} message: {what}")]
    Malformed {
        /// The topic.
        topic: Topic,
        /// What is wrong.
        what: &'static str,
    },
}

/// The identity of a topic's payload on the wire: names and sizes, as the header carries them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Signature<'a> {
    name: &'a str,
    header_name: &'a str,
    elem_size: u32,
    header_size: u32,
}

impl std::fmt::Display for Signature<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.header_name.is_empty() {
            write!(f, "`{}` ({} bytes)", self.name, self.elem_size)
        } else {
            write!(
                f,
                "`{}` ({} bytes) + [`{}` ({} bytes)]",
                self.header_name, self.header_size, self.name, self.elem_size
            )
        }
    }
}

/// The signature the local table gives `topic`.
fn local_signature(topic: Topic) -> Signature<'static> {
    struct Sizes;
    impl TopicVisitor for Sizes {
        type Output = (u32, u32);
        fn sample<T: SamplePayload>(self, _: SampleTopic<T>) -> Self::Output {
            (size_of::<T>() as u32, 0)
        }
        fn chunk<H: ChunkHeader, E: ChunkElement>(self, _: ChunkTopic<H, E>) -> Self::Output {
            (size_of::<E>() as u32, size_of::<H>() as u32)
        }
    }
    let (elem_size, header_size) = topic.visit(Sizes);
    Signature {
        name: topic.payload_type_name(),
        header_name: topic.header_type_name().unwrap_or(""),
        elem_size,
        header_size,
    }
}

/// Where a chunk's elements start in the body: after the header, at a multiple of 8.
fn elements_offset(header_size: usize) -> usize {
    header_size.next_multiple_of(8)
}

/// Turns samples into messages, reusing its buffers: after the first few samples of the
/// largest size, encoding allocates nothing.
#[derive(Debug, Default)]
pub struct Encoder {
    message: Vec<u8>,
    body: Vec<u8>,
}

impl Encoder {
    /// The message for `sample`, valid until the next call.
    pub fn encode(&mut self, sample: SampleRef<'_>) -> &[u8] {
        let topic = sample.topic();
        let sig = local_signature(topic);
        self.body.clear();
        let count = sample.visit(Body(&mut self.body));
        let compress = self.body.len() > COMPRESS_ABOVE;
        let m = &mut self.message;
        m.clear();
        m.extend_from_slice(&MAGIC);
        m.extend_from_slice(&[
            if compress { FLAG_LZ4 } else { 0 },
            sig.name.len() as u8,
            sig.header_name.len() as u8,
            0,
        ]);
        for v in [sig.elem_size, sig.header_size, count, self.body.len() as u32] {
            m.extend_from_slice(&v.to_le_bytes());
        }
        m.extend_from_slice(sig.name.as_bytes());
        m.extend_from_slice(sig.header_name.as_bytes());
        if compress {
            let start = m.len();
            m.resize(start + lz4_flex::block::get_maximum_output_size(self.body.len()), 0);
            // The output was sized for the worst case, so compression cannot fail.
            let written = lz4_flex::block::compress_into(&self.body, &mut m[start..]).unwrap_or(0);
            m.truncate(start + written);
        } else {
            m.extend_from_slice(&self.body);
        }
        &self.message
    }
}

/// Writes a sample's body and gives its element count.
struct Body<'b>(&'b mut Vec<u8>);

impl<'a> SampleVisitor<'a> for Body<'_> {
    type Output = u32;
    fn sample<T: SamplePayload>(self, _: SampleTopic<T>, value: &'a T) -> u32 {
        self.0.extend_from_slice(value.as_bytes());
        1
    }
    fn chunk<H: ChunkHeader, E: ChunkElement>(self, _: ChunkTopic<H, E>, chunk: ChunkRef<'a, H, E>) -> u32 {
        self.0.extend_from_slice(chunk.header.as_bytes());
        self.0.resize(elements_offset(size_of::<H>()), 0);
        self.0.extend_from_slice(kestrel_types::payload::slice_bytes(chunk.elements));
        chunk.elements.len() as u32
    }
}

/// Turns messages of one topic back into samples, reusing its buffer.
#[derive(Debug)]
pub struct Decoder {
    topic: Topic,
    ours: Signature<'static>,
    body: AlignedBytes,
}

fn u32_at(bytes: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]])
}

impl Decoder {
    /// A decoder for messages of `topic`.
    pub fn new(topic: Topic) -> Self {
        Self { topic, ours: local_signature(topic), body: AlignedBytes::default() }
    }

    /// The sample `message` carries, read in place from the decoder's buffer, or why it
    /// was refused.
    pub fn decode(&mut self, message: &[u8]) -> Result<SampleRef<'_>, WireError> {
        let topic = self.topic;
        if message.len() < FIXED_LEN || message[..3] != MAGIC[..3] {
            return Err(WireError::NotKestrel { len: message.len() });
        }
        if message[3] != MAGIC[3] {
            return Err(WireError::Version(message[3]));
        }
        let malformed = |what| WireError::Malformed { topic, what };
        let (flags, name_len, header_name_len) = (message[4], message[5] as usize, message[6] as usize);
        let names_end = FIXED_LEN + name_len + header_name_len;
        let names = message.get(FIXED_LEN..names_end).ok_or(malformed("truncated type names"))?;
        let theirs = Signature {
            name: std::str::from_utf8(&names[..name_len]).unwrap_or("(not UTF-8)"),
            header_name: std::str::from_utf8(&names[name_len..]).unwrap_or("(not UTF-8)"),
            elem_size: u32_at(message, 8),
            header_size: u32_at(message, 12),
        };
        if theirs != self.ours {
            return Err(WireError::TypeMismatch { topic, theirs: theirs.to_string(), ours: self.ours.to_string() });
        }
        let (count, body_len) = (u32_at(message, 16), u32_at(message, 20) as usize);
        let chunk = topic.header_type_name().is_some();
        let expected = if chunk {
            if count > MAX_ELEMENTS {
                return Err(malformed("more elements than any chunk has"));
            }
            elements_offset(self.ours.header_size as usize) + count as usize * self.ours.elem_size as usize
        } else {
            if count != 1 {
                return Err(malformed("a sample topic's message must hold one sample"));
            }
            self.ours.elem_size as usize
        };
        if body_len != expected {
            return Err(malformed("body length does not match the count"));
        }
        let payload = &message[names_end..];
        let body = self.body.resize(body_len);
        if flags & FLAG_LZ4 != 0 {
            let n = lz4_flex::block::decompress_into(payload, body)
                .map_err(|_| malformed("LZ4 body does not decompress"))?;
            if n != body_len {
                return Err(malformed("LZ4 body decompresses to another length"));
            }
        } else if payload.len() == body_len {
            body.copy_from_slice(payload);
        } else {
            return Err(malformed("body length does not match the count"));
        }
        topic
            .visit(InPlace { bytes: self.body.bytes(), count })
            .ok_or(malformed("element count of the chunk header differs"))
    }
}

/// Reads the visited topic's sample in place from a checked body.
struct InPlace<'a> {
    bytes: &'a [u8],
    count: u32,
}

impl<'a> TopicVisitor for InPlace<'a> {
    type Output = Option<SampleRef<'a>>;
    fn sample<T: SamplePayload>(self, topic: SampleTopic<T>) -> Self::Output {
        payload_ref::<T>(self.bytes).map(|v| topic.wrap(v))
    }
    fn chunk<H: ChunkHeader, E: ChunkElement>(self, topic: ChunkTopic<H, E>) -> Self::Output {
        let header = payload_ref::<H>(&self.bytes[..size_of::<H>()])?;
        let elements = payload_slice::<E>(&self.bytes[elements_offset(size_of::<H>())..])?;
        (header.element_count() == self.count).then(|| topic.wrap(header, elements))
    }
}

#[cfg(test)]
mod tests {
    use kestrel_types::{
        Health, ImuSample, LidarScan, POINTS, POSE_LIVE, PointChunkHeader, Pose, PoseChunkHeader, WorldPoint,
    };

    use super::*;

    #[test]
    fn samples_and_chunks_cross_unchanged() {
        let mut enc = Encoder::default();
        let pose = Pose { seq: 7, stamp_ns: 11, position_m: [1.0, 2.0, 3.0], ..Pose::INITIAL };
        let msg = enc.encode(POSE_LIVE.wrap(&pose)).to_vec();
        // A pose is not compressed: the header and the type name are all that is added.
        assert_eq!(msg.len(), FIXED_LEN + "kestrel.Pose.v1".len() + size_of::<Pose>());
        let mut dec = Decoder::new(Topic::PoseLive);
        assert_eq!(dec.decode(&msg), Ok(POSE_LIVE.wrap(&pose)));

        let points: Vec<WorldPoint> =
            (0..5000).map(|i| WorldPoint { position_m: [i as f32, 0.5, 1.0], intensity: 100.0 }).collect();
        let header = PointChunkHeader { seq: 3, point_count: points.len() as u32, ..Default::default() };
        let msg = enc.encode(POINTS.wrap(&header, &points)).to_vec();
        assert!(msg.len() < points.len() * size_of::<WorldPoint>(), "compressed: {}", msg.len());
        let mut dec = Decoder::new(Topic::Points);
        assert_eq!(dec.decode(&msg), Ok(POINTS.wrap(&header, &points)));

        let poses = [pose, pose];
        let header = PoseChunkHeader { seq: 1, pose_count: 2, chunk_count: 1, ..Default::default() };
        let msg = enc.encode(kestrel_types::POSE_CORRECTED.wrap(&header, &poses)).to_vec();
        let mut dec = Decoder::new(Topic::PoseCorrected);
        assert_eq!(dec.decode(&msg), Ok(kestrel_types::POSE_CORRECTED.wrap(&header, &poses)));

        let scan = <LidarScan as SamplePayload>::zeroed();
        let msg = enc.encode(kestrel_types::LIDAR_SCAN.wrap(&scan)).to_vec();
        assert!(msg.len() < 2000, "an empty scan compresses: {}", msg.len());
        assert!(Decoder::new(Topic::LidarScan).decode(&msg).is_ok());
    }

    #[test]
    fn another_type_or_version_is_refused_with_both_names() {
        let mut enc = Encoder::default();
        let imu = ImuSample::new(1, 2, [0.0; 3], [0.0; 3]);
        let msg = enc.encode(kestrel_types::IMU_RAW.wrap(&imu)).to_vec();
        let e = Decoder::new(Topic::PoseLive).decode(&msg).expect_err("imu as pose").to_string();
        assert!(e.contains("kestrel.ImuSample.v1") && e.contains("kestrel.Pose.v1"), "{e}");
        // Same topic, a newer version of the type: refused, never reinterpreted.
        let pose = Pose::INITIAL;
        let mut msg = enc.encode(POSE_LIVE.wrap(&pose)).to_vec();
        let at = msg.windows(2).position(|w| w == b"v1").expect("version in the name");
        msg[at + 1] = b'2';
        let e = Decoder::new(Topic::PoseLive).decode(&msg).expect_err("v2").to_string();
        assert!(e.contains("kestrel.Pose.v2") && e.contains("kestrel.Pose.v1"), "{e}");
        // Same topic and name, another size.
        let mut msg = enc.encode(POSE_LIVE.wrap(&pose)).to_vec();
        msg[8] = msg[8].wrapping_add(8);
        assert!(matches!(Decoder::new(Topic::PoseLive).decode(&msg), Err(WireError::TypeMismatch { .. })));
        // Health on two topics: the same type, so either decodes the other's.
        let h = Health::new("x");
        let msg = enc.encode(kestrel_types::IMU_HEALTH.wrap(&h)).to_vec();
        assert!(Decoder::new(Topic::BridgeHealth).decode(&msg).is_ok());
    }

    #[test]
    fn garbage_is_refused_never_panics() {
        let mut dec = Decoder::new(Topic::Points);
        assert!(matches!(dec.decode(b"hello"), Err(WireError::NotKestrel { .. })));
        assert!(matches!(dec.decode(b"KBR\x09xxxxxxxxxxxxxxxxxxxxxxxxxxx"), Err(WireError::Version(9))));
        let mut enc = Encoder::default();
        let points = vec![WorldPoint::default(); 3000];
        let header = PointChunkHeader { seq: 3, point_count: points.len() as u32, ..Default::default() };
        let good = enc.encode(POINTS.wrap(&header, &points)).to_vec();
        // Every truncation, and every single corrupted byte, is an error or a valid chunk.
        for n in 0..good.len().min(400) {
            assert!(dec.decode(&good[..n]).is_err());
        }
        let mut rng = 0x1234_5678_u64;
        for i in 0..good.len() {
            let mut bad = good.clone();
            rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            bad[i] ^= (rng >> 56) as u8 | 1;
            let _ = dec.decode(&bad);
        }
        // A header whose point count disagrees with the wire count.
        let lying = PointChunkHeader { point_count: 2, ..header };
        let msg = enc.encode(POINTS.wrap(&lying, &points)).to_vec();
        assert!(matches!(dec.decode(&msg), Err(WireError::Malformed { .. })));
    }
}
