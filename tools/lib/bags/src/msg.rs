//! The few ROS message types kestrel reads, decoded from either wire format into one set of
//! structs: ROS 2's CDR with the `cdr-encoding` crate (serde, already used for the
//! recordings' ROS 2 mirror), ROS 1's serialization by [`Ros1Reader`] (little-endian
//! fields back to back, `uint32` lengths before strings and arrays, no padding).
//!
//! Why no crate for ROS 1: the one serde crate for it, `serde_rosmsg` 0.2, was last
//! released in 2017 on `error-chain` 0.10 and expects the TCPROS length prefix that bag
//! records do not have; the format of these five types is a few dozen lines.

use serde::Deserialize;

use crate::cloud::{Cloud, Field};

/// The types kestrel reads, by the names ROS 1 (`sensor_msgs/Imu`) and ROS 2
/// (`sensor_msgs/msg/Imu`) give them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MsgType {
    /// `sensor_msgs/Imu`.
    Imu,
    /// `sensor_msgs/LaserScan`.
    LaserScan,
    /// `sensor_msgs/MultiEchoLaserScan` (kestrel takes each beam's first echo).
    MultiEchoLaserScan,
    /// `tf2_msgs/TFMessage` (read on `/tf_static` for the LiDAR's mounting).
    TfMessage,
    /// `sensor_msgs/Range` (a downward rangefinder's distances: a drone's height).
    Range,
    /// `sensor_msgs/PointCloud2`, read as a 2D scan when it is one ([`crate::cloud`]).
    PointCloud2,
}

impl MsgType {
    /// The type of a connection or channel named `name` in either ROS version.
    pub fn from_name(name: &str) -> Option<Self> {
        match name.replace("/msg/", "/").as_str() {
            "sensor_msgs/Imu" => Some(Self::Imu),
            "sensor_msgs/LaserScan" => Some(Self::LaserScan),
            "sensor_msgs/MultiEchoLaserScan" => Some(Self::MultiEchoLaserScan),
            "tf2_msgs/TFMessage" => Some(Self::TfMessage),
            "sensor_msgs/Range" => Some(Self::Range),
            "sensor_msgs/PointCloud2" => Some(Self::PointCloud2),
            _ => None,
        }
    }

    /// True for the types that can hold a scan: the two scan types, and a cloud (which is
    /// one only when every message on its topic decodes as a 2D scan).
    pub fn is_scan(self) -> bool {
        matches!(self, Self::LaserScan | Self::MultiEchoLaserScan | Self::PointCloud2)
    }
}

/// `std_msgs/Header` without ROS 1's `seq` (ROS 2 has none, and bags often carry 0).
#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    /// `stamp`, ns since the epoch of its clock; `None` when negative.
    pub stamp_ns: Option<u64>,
    /// `frame_id`.
    pub frame_id: String,
}

/// `sensor_msgs/Imu`, the fields kestrel uses.
#[derive(Debug, Clone, PartialEq)]
pub struct ImuMsg {
    /// The header.
    pub header: Header,
    /// `angular_velocity`, as in the bag (rad/s by REP 103).
    pub angular_velocity: [f64; 3],
    /// `angular_velocity_covariance[0]`: −1 says the field holds no measurement.
    pub angular_velocity_cov0: f64,
    /// `linear_acceleration`, as in the bag (m/s² by REP 103).
    pub linear_acceleration: [f64; 3],
    /// `linear_acceleration_covariance[0]`: −1 says the field holds no measurement.
    pub linear_acceleration_cov0: f64,
}

/// `sensor_msgs/LaserScan`, or a `MultiEchoLaserScan`'s first echoes.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanMsg {
    /// The header; its stamp is the first beam's time.
    pub header: Header,
    /// Angle of the first beam, rad, counter-clockwise about the frame's z.
    pub angle_min: f32,
    /// Angle between beams, rad.
    pub angle_increment: f32,
    /// Time between beams, s.
    pub time_increment: f32,
    /// Time between scans, s.
    pub scan_time: f32,
    /// Shortest valid range, m.
    pub range_min: f32,
    /// Longest valid range, m.
    pub range_max: f32,
    /// One range per beam, m; a multi-echo beam without echo is NaN.
    pub ranges: Vec<f32>,
    /// One intensity per beam (or none), in the sensor's scale.
    pub intensities: Vec<f32>,
    /// One angle per beam, rad, for a scan whose beams are not evenly spaced (a cloud);
    /// empty for a `LaserScan`, whose beams follow `angle_min` and `angle_increment`.
    pub angles: Vec<f32>,
    /// One time per beam, ns after the stamp (a cloud with beam times); empty otherwise,
    /// when `time_increment` gives them.
    pub offsets_ns: Vec<u32>,
}

impl ScanMsg {
    /// A scan of beams at `angles` (not evenly spaced) at `offsets_ns` after the stamp (empty:
    /// all at the stamp), as a cloud gives it: no range limits, no scan period.
    pub fn per_beam(
        header: Header,
        ranges: Vec<f32>,
        intensities: Vec<f32>,
        angles: Vec<f32>,
        offsets_ns: Vec<u32>,
    ) -> Self {
        Self {
            header,
            angle_min: 0.0,
            angle_increment: 0.0,
            time_increment: 0.0,
            scan_time: 0.0,
            range_min: 0.0,
            range_max: f32::INFINITY,
            ranges,
            intensities,
            angles,
            offsets_ns,
        }
    }
}

/// One `geometry_msgs/TransformStamped`: `parent_from_child`.
#[derive(Debug, Clone, PartialEq)]
pub struct TransformMsg {
    /// `header.frame_id`: the parent.
    pub parent: String,
    /// `child_frame_id`.
    pub child: String,
    /// `transform.translation`, m.
    pub translation: [f64; 3],
    /// `transform.rotation`, Hamilton `[w, x, y, z]`.
    pub rotation_wxyz: [f64; 4],
}

/// `sensor_msgs/Range`.
#[derive(Debug, Clone, PartialEq)]
pub struct RangeMsg {
    /// The header; its stamp is the measurement's time.
    pub header: Header,
    /// `radiation_type`: 0 ultrasound, 1 infrared (light).
    pub radiation_type: u8,
    /// The beam's full cone angle, rad.
    pub field_of_view: f32,
    /// Shortest distance measured, m.
    pub min_range: f32,
    /// Longest distance measured, m.
    pub max_range: f32,
    /// The distance, m; REP 117: −inf for an object nearer than `min_range`, +inf for none
    /// within `max_range`.
    pub range: f32,
}

/// A decoded message.
#[derive(Debug, Clone, PartialEq)]
pub enum Msg {
    /// An IMU sample.
    Imu(ImuMsg),
    /// A scan.
    Scan(ScanMsg),
    /// Transforms.
    Tf(Vec<TransformMsg>),
    /// A rangefinder distance.
    Range(RangeMsg),
}

/// A ROS 1 field reader over one message's bytes.
pub struct Ros1Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

/// Why bytes do not decode.
pub type DecodeError = String;

impl<'a> Ros1Reader<'a> {
    /// A reader at the start of `buf`.
    pub fn new(buf: &'a [u8]) -> Self {
        Self { buf, pos: 0 }
    }

    /// Where the next field starts, bytes from the start.
    pub(crate) fn position(&self) -> usize {
        self.pos
    }

    pub(crate) fn take(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.buf.len()).ok_or_else(|| {
            format!("the message ends at byte {} where {n} more bytes were expected at {}", self.buf.len(), self.pos)
        })?;
        let bytes = &self.buf[self.pos..end];
        self.pos = end;
        Ok(bytes)
    }

    fn u8(&mut self) -> Result<u8, DecodeError> {
        Ok(self.take(1)?[0])
    }

    pub(crate) fn u32(&mut self) -> Result<u32, DecodeError> {
        let b = self.take(4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    fn f32(&mut self) -> Result<f32, DecodeError> {
        Ok(f32::from_bits(self.u32()?))
    }

    fn f64(&mut self) -> Result<f64, DecodeError> {
        let b = self.take(8)?;
        Ok(f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
    }

    fn f64s<const N: usize>(&mut self) -> Result<[f64; N], DecodeError> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64()?;
        }
        Ok(out)
    }

    fn len(&mut self) -> Result<usize, DecodeError> {
        let n = self.u32()? as usize;
        // A damaged length must not allocate without bound: each element takes a byte.
        if n > self.buf.len() - self.pos {
            return Err(format!("a length of {n} at byte {} runs past the message's end", self.pos - 4));
        }
        Ok(n)
    }

    fn string(&mut self) -> Result<String, DecodeError> {
        let n = self.len()?;
        let bytes = self.take(n)?;
        String::from_utf8(bytes.to_vec()).map_err(|e| format!("a string is not UTF-8: {e}"))
    }

    /// A `u32` length and that many bytes (a `uint8[]`, or a record header's field).
    pub(crate) fn bytes(&mut self) -> Result<&'a [u8], DecodeError> {
        let n = self.len()?;
        self.take(n)
    }

    fn f32s(&mut self) -> Result<Vec<f32>, DecodeError> {
        let n = self.len()?;
        (0..n).map(|_| self.f32()).collect()
    }

    fn header(&mut self) -> Result<Header, DecodeError> {
        let _seq = self.u32()?;
        let (secs, nsecs) = (self.u32()?, self.u32()?);
        Ok(Header { stamp_ns: Some(u64::from(secs) * 1_000_000_000 + u64::from(nsecs)), frame_id: self.string()? })
    }

    fn quaternion_wxyz(&mut self) -> Result<[f64; 4], DecodeError> {
        let [x, y, z, w] = self.f64s::<4>()?;
        Ok([w, x, y, z])
    }

    fn done<T>(&self, value: T) -> Result<T, DecodeError> {
        if self.pos != self.buf.len() {
            return Err(format!("{} bytes left over after the message", self.buf.len() - self.pos));
        }
        Ok(value)
    }
}

/// Decodes a ROS 1 message of type `ty`.
pub fn decode_ros1(ty: MsgType, data: &[u8]) -> Result<Msg, DecodeError> {
    let mut r = Ros1Reader::new(data);
    match ty {
        MsgType::Imu => {
            let header = r.header()?;
            let _orientation = r.f64s::<4>()?;
            let _orientation_cov = r.f64s::<9>()?;
            let angular_velocity = r.f64s::<3>()?;
            let av_cov = r.f64s::<9>()?;
            let linear_acceleration = r.f64s::<3>()?;
            let la_cov = r.f64s::<9>()?;
            r.done(Msg::Imu(ImuMsg {
                header,
                angular_velocity,
                angular_velocity_cov0: av_cov[0],
                linear_acceleration,
                linear_acceleration_cov0: la_cov[0],
            }))
        }
        MsgType::LaserScan | MsgType::MultiEchoLaserScan => {
            let header = r.header()?;
            let angle_min = r.f32()?;
            let _angle_max = r.f32()?;
            let angle_increment = r.f32()?;
            let time_increment = r.f32()?;
            let scan_time = r.f32()?;
            let range_min = r.f32()?;
            let range_max = r.f32()?;
            let (ranges, intensities) = if ty == MsgType::LaserScan {
                (r.f32s()?, r.f32s()?)
            } else {
                let mut first_echoes = || -> Result<Vec<f32>, DecodeError> {
                    let n = r.len()?;
                    (0..n).map(|_| Ok(r.f32s()?.first().copied().unwrap_or(f32::NAN))).collect()
                };
                (first_echoes()?, first_echoes()?)
            };
            r.done(Msg::Scan(ScanMsg {
                header,
                angle_min,
                angle_increment,
                time_increment,
                scan_time,
                range_min,
                range_max,
                ranges,
                intensities,
                angles: Vec::new(),
                offsets_ns: Vec::new(),
            }))
        }
        MsgType::PointCloud2 => {
            let header = r.header()?;
            let (height, width) = (r.u32()?, r.u32()?);
            let n = r.len()?;
            let mut fields = Vec::with_capacity(n);
            for _ in 0..n {
                let name = r.string()?;
                let (offset, datatype, count) = (r.u32()?, r.u8()?, r.u32()?);
                fields.push(Field { name, offset, datatype, count });
            }
            let is_bigendian = r.u8()? != 0;
            let (point_step, row_step) = (r.u32()?, r.u32()?);
            let data = r.bytes()?;
            let _is_dense = r.u8()?;
            r.done(())?;
            Ok(Msg::Scan(Cloud { header, height, width, fields, is_bigendian, point_step, row_step, data }.scan()?))
        }
        MsgType::TfMessage => {
            let n = r.len()?;
            let mut transforms = Vec::with_capacity(n);
            for _ in 0..n {
                let header = r.header()?;
                let child = r.string()?;
                let translation = r.f64s::<3>()?;
                let rotation_wxyz = r.quaternion_wxyz()?;
                transforms.push(TransformMsg { parent: header.frame_id, child, translation, rotation_wxyz });
            }
            r.done(Msg::Tf(transforms))
        }
        MsgType::Range => {
            let header = r.header()?;
            let radiation_type = r.u8()?;
            let (field_of_view, min_range, max_range, range) = (r.f32()?, r.f32()?, r.f32()?, r.f32()?);
            r.done(Msg::Range(RangeMsg { header, radiation_type, field_of_view, min_range, max_range, range }))
        }
    }
}

/// The serde mirrors of the ROS 2 types, for `cdr-encoding`.
mod cdr {
    use serde::Deserialize;

    #[derive(Deserialize)]
    pub struct Time {
        pub sec: i32,
        pub nanosec: u32,
    }

    #[derive(Deserialize)]
    pub struct Header {
        pub stamp: Time,
        pub frame_id: String,
    }

    #[derive(Deserialize)]
    pub struct Vector3 {
        pub x: f64,
        pub y: f64,
        pub z: f64,
    }

    #[derive(Deserialize)]
    pub struct Quaternion {
        pub x: f64,
        pub y: f64,
        pub z: f64,
        pub w: f64,
    }

    #[derive(Deserialize)]
    pub struct Imu {
        pub header: Header,
        pub _orientation: Quaternion,
        pub _orientation_covariance: [f64; 9],
        pub angular_velocity: Vector3,
        pub angular_velocity_covariance: [f64; 9],
        pub linear_acceleration: Vector3,
        pub linear_acceleration_covariance: [f64; 9],
    }

    #[derive(Deserialize)]
    pub struct LaserScan<R> {
        pub header: Header,
        pub angle_min: f32,
        pub _angle_max: f32,
        pub angle_increment: f32,
        pub time_increment: f32,
        pub scan_time: f32,
        pub range_min: f32,
        pub range_max: f32,
        pub ranges: Vec<R>,
        pub intensities: Vec<R>,
    }

    #[derive(Deserialize)]
    pub struct PointField {
        pub name: String,
        pub offset: u32,
        pub datatype: u8,
        pub count: u32,
    }

    #[derive(Deserialize)]
    pub struct PointCloud2<'a> {
        pub header: Header,
        pub height: u32,
        pub width: u32,
        pub fields: Vec<PointField>,
        pub is_bigendian: bool,
        pub point_step: u32,
        pub row_step: u32,
        #[serde(borrow, with = "serde_bytes")]
        pub data: &'a [u8],
        pub _is_dense: bool,
    }

    #[derive(Deserialize)]
    pub struct LaserEcho {
        pub echoes: Vec<f32>,
    }

    #[derive(Deserialize)]
    pub struct Transform {
        pub translation: Vector3,
        pub rotation: Quaternion,
    }

    #[derive(Deserialize)]
    pub struct TransformStamped {
        pub header: Header,
        pub child_frame_id: String,
        pub transform: Transform,
    }

    #[derive(Deserialize)]
    pub struct TfMessage {
        pub transforms: Vec<TransformStamped>,
    }

    /// `sensor_msgs/msg/Range` up to ROS 2 Jazzy.
    #[derive(Deserialize)]
    pub struct Range {
        pub header: Header,
        pub radiation_type: u8,
        pub field_of_view: f32,
        pub min_range: f32,
        pub max_range: f32,
        pub range: f32,
    }

    /// `sensor_msgs/msg/Range` of ROS 2 Rolling, with the `variance` field it added after
    /// the others (CDR has no struct framing: the nesting is the flat layout).
    #[derive(Deserialize)]
    pub struct RangeWithVariance {
        pub range: Range,
        pub _variance: f32,
    }
}

impl From<cdr::Header> for Header {
    fn from(h: cdr::Header) -> Self {
        let stamp_ns = u64::try_from(h.stamp.sec).ok().map(|s| s * 1_000_000_000 + u64::from(h.stamp.nanosec));
        Header { stamp_ns, frame_id: h.frame_id }
    }
}

fn scan<R>(s: cdr::LaserScan<R>, value: impl Fn(&R) -> f32) -> ScanMsg {
    ScanMsg {
        header: s.header.into(),
        angle_min: s.angle_min,
        angle_increment: s.angle_increment,
        time_increment: s.time_increment,
        scan_time: s.scan_time,
        range_min: s.range_min,
        range_max: s.range_max,
        ranges: s.ranges.iter().map(&value).collect(),
        intensities: s.intensities.iter().map(&value).collect(),
        angles: Vec::new(),
        offsets_ns: Vec::new(),
    }
}

fn from_cdr<'de, T: Deserialize<'de>>(data: &'de [u8]) -> Result<T, DecodeError> {
    // The 4-byte encapsulation header: representation (CDR_BE 0x0000, CDR_LE 0x0001), options.
    let (head, body) = data.split_at_checked(4).ok_or("shorter than the CDR encapsulation header")?;
    let (value, used) = match head[..2] {
        [0, 1] => cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(body),
        [0, 0] => cdr_encoding::from_bytes::<T, byteorder::BigEndian>(body),
        _ => return Err(format!("encapsulation {:02x}{:02x} is not plain CDR", head[0], head[1])),
    }
    .map_err(|e| e.to_string())?;
    // Up to 3 bytes of padding may end a CDR message.
    if body.len() - used > 3 {
        return Err(format!("{} bytes left over after the message", body.len() - used));
    }
    Ok(value)
}

/// Decodes a ROS 2 (CDR) message of type `ty`.
pub fn decode_cdr(ty: MsgType, data: &[u8]) -> Result<Msg, DecodeError> {
    let v = |v: cdr::Vector3| [v.x, v.y, v.z];
    Ok(match ty {
        MsgType::Imu => {
            let m: cdr::Imu = from_cdr(data)?;
            Msg::Imu(ImuMsg {
                header: m.header.into(),
                angular_velocity: v(m.angular_velocity),
                angular_velocity_cov0: m.angular_velocity_covariance[0],
                linear_acceleration: v(m.linear_acceleration),
                linear_acceleration_cov0: m.linear_acceleration_covariance[0],
            })
        }
        MsgType::LaserScan => Msg::Scan(scan(from_cdr::<cdr::LaserScan<f32>>(data)?, |r| *r)),
        MsgType::MultiEchoLaserScan => Msg::Scan(scan(from_cdr::<cdr::LaserScan<cdr::LaserEcho>>(data)?, |e| {
            e.echoes.first().copied().unwrap_or(f32::NAN)
        })),
        MsgType::Range => {
            // The message with the variance is four bytes longer: the one that decodes to its
            // end is the bag's (ROS 2 Rolling added the field).
            let m = match from_cdr::<cdr::RangeWithVariance>(data) {
                Ok(v) => v.range,
                Err(_) => from_cdr::<cdr::Range>(data)?,
            };
            Msg::Range(RangeMsg {
                header: m.header.into(),
                radiation_type: m.radiation_type,
                field_of_view: m.field_of_view,
                min_range: m.min_range,
                max_range: m.max_range,
                range: m.range,
            })
        }
        MsgType::PointCloud2 => {
            let m: cdr::PointCloud2 = from_cdr(data)?;
            let fields = m
                .fields
                .into_iter()
                .map(|f| Field { name: f.name, offset: f.offset, datatype: f.datatype, count: f.count })
                .collect();
            let cloud = Cloud {
                header: m.header.into(),
                height: m.height,
                width: m.width,
                fields,
                is_bigendian: m.is_bigendian,
                point_step: m.point_step,
                row_step: m.row_step,
                data: m.data,
            };
            Msg::Scan(cloud.scan()?)
        }
        MsgType::TfMessage => {
            let m: cdr::TfMessage = from_cdr(data)?;
            Msg::Tf(
                m.transforms
                    .into_iter()
                    .map(|t| TransformMsg {
                        parent: t.header.frame_id,
                        child: t.child_frame_id,
                        translation: v(t.transform.translation),
                        rotation_wxyz: [
                            t.transform.rotation.w,
                            t.transform.rotation.x,
                            t.transform.rotation.y,
                            t.transform.rotation.z,
                        ],
                    })
                    .collect(),
            )
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ros1_header(out: &mut Vec<u8>, secs: u32, nsecs: u32, frame: &str) {
        out.extend(7u32.to_le_bytes());
        out.extend(secs.to_le_bytes());
        out.extend(nsecs.to_le_bytes());
        out.extend((frame.len() as u32).to_le_bytes());
        out.extend(frame.as_bytes());
    }

    #[test]
    fn a_ros1_multi_echo_scan_keeps_the_first_echo_and_marks_a_beam_without_one() {
        let mut b = Vec::new();
        ros1_header(&mut b, 3, 500, "laser");
        for v in [-1.0f32, 1.0, 0.5, 0.001, 0.025, 0.1, 30.0] {
            b.extend(v.to_le_bytes());
        }
        // ranges: [2.0, 9.0], [], [4.0]; intensities: [7], [], [8].
        for beams in [[&[2.0f32, 9.0][..], &[], &[4.0]], [&[7.0], &[], &[8.0]]] {
            b.extend((beams.len() as u32).to_le_bytes());
            for echoes in beams {
                b.extend((echoes.len() as u32).to_le_bytes());
                echoes.iter().for_each(|e| b.extend(e.to_le_bytes()));
            }
        }
        let Msg::Scan(s) = decode_ros1(MsgType::MultiEchoLaserScan, &b).expect("decodes") else { panic!("a scan") };
        assert_eq!(s.header, Header { stamp_ns: Some(3_000_000_500), frame_id: "laser".into() });
        assert_eq!((s.angle_min, s.angle_increment, s.range_max), (-1.0, 0.5, 30.0));
        assert_eq!(s.ranges[0], 2.0);
        assert!(s.ranges[1].is_nan());
        assert_eq!(s.ranges[2], 4.0);
        assert_eq!(s.intensities[2], 8.0);
    }

    #[test]
    fn a_ros1_point_cloud_in_kestrel_s_layout_is_a_scan_with_every_beam_as_written() {
        let mut b = Vec::new();
        ros1_header(&mut b, 4, 0, "lidar");
        b.extend(1u32.to_le_bytes()); // height
        b.extend(2u32.to_le_bytes()); // width
        let fields = [
            ("x", 0, 7),
            ("y", 4, 7),
            ("z", 8, 7),
            ("intensity", 12, 7),
            ("range", 16, 7),
            ("angle", 20, 7),
            ("t", 24, 6),
        ];
        b.extend((fields.len() as u32).to_le_bytes());
        for (name, offset, datatype) in fields {
            b.extend((name.len() as u32).to_le_bytes());
            b.extend(name.as_bytes());
            b.extend((offset as u32).to_le_bytes());
            b.push(datatype);
            b.extend(1u32.to_le_bytes());
        }
        b.push(0); // little-endian
        b.extend(28u32.to_le_bytes());
        b.extend(56u32.to_le_bytes());
        b.extend(56u32.to_le_bytes());
        // A return at 0.3 rad, 2 m; then a beam without one at 0.4 rad, 100 µs later.
        let (c, s) = (2.0 * 0.3f32.cos(), 2.0 * 0.3f32.sin());
        for v in [c, s, 0.0, 9.0, 2.0, 0.3] {
            b.extend(v.to_le_bytes());
        }
        b.extend(0u32.to_le_bytes());
        for v in [f32::NAN, f32::NAN, f32::NAN, 0.0, 0.0, 0.4] {
            b.extend(v.to_le_bytes());
        }
        b.extend(100_000u32.to_le_bytes());
        b.push(0); // is_dense
        let Msg::Scan(m) = decode_ros1(MsgType::PointCloud2, &b).expect("decodes") else { panic!("a scan") };
        assert_eq!(m.header, Header { stamp_ns: Some(4_000_000_000), frame_id: "lidar".into() });
        assert_eq!((m.angles.as_slice(), m.offsets_ns.as_slice()), (&[0.3, 0.4][..], &[0, 100_000][..]));
        assert_eq!((m.ranges[0], m.intensities.as_slice()), (2.0, &[9.0, 0.0][..]));
        assert!(m.ranges[1].is_nan(), "no return");
        let mut counts = crate::convert::ScanCounts::default();
        let scan = crate::convert::lidar_scan(&m, 0, 0, &mut counts).expect("fits").expect("stamped");
        assert_eq!(
            (&scan.angle_rad[..2], &scan.range_m[..2], scan.duration_ns),
            (&[0.3, 0.4][..], &[2.0, 0.0][..], 100_000)
        );
        assert_eq!((counts.no_return, counts.without_beam_time), (1, 0));
        // Damaged copies (bytes changed, counts made huge, cut short) are errors or scans,
        // never a panic or an allocation the bytes do not back.
        let mut rng = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            rng
        };
        for _ in 0..20_000 {
            let mut d = b.clone();
            for _ in 0..1 + next() % 4 {
                let at = (next() % d.len() as u64) as usize;
                d[at] = if next() % 2 == 0 { next() as u8 } else { 0xff };
            }
            d.truncate(d.len() - (next() % 3 == 0) as usize * (next() % d.len() as u64) as usize);
            let _ = decode_ros1(MsgType::PointCloud2, &d);
        }
        b.truncate(b.len() - 10);
        assert!(decode_ros1(MsgType::PointCloud2, &b).is_err(), "a cut cloud");
    }

    #[test]
    fn a_cut_ros1_message_is_an_error_naming_the_byte() {
        let mut b = Vec::new();
        ros1_header(&mut b, 1, 0, "imu");
        b.extend([0u8; 10]);
        let e = decode_ros1(MsgType::Imu, &b).expect_err("short");
        assert!(e.contains("ends at byte"), "{e}");
        // A length field that claims more than the message holds.
        let mut b = Vec::new();
        b.extend(u32::MAX.to_le_bytes());
        assert!(decode_ros1(MsgType::TfMessage, &b).expect_err("long").contains("runs past"));
    }

    /// A little-endian CDR `sensor_msgs/msg/Range` (`variance`: ROS 2 Rolling's field).
    fn cdr_range(range: f32, variance: Option<f32>) -> Vec<u8> {
        let mut b = vec![0, 1, 0, 0];
        b.extend(12i32.to_le_bytes());
        b.extend(5u32.to_le_bytes());
        b.extend(6u32.to_le_bytes());
        b.extend(b"range\0");
        b.push(1); // INFRARED
        b.push(0); // to the next 4-byte boundary of the body
        for v in [0.0611f32, 0.1, 12.0, range].into_iter().chain(variance) {
            b.extend(v.to_le_bytes());
        }
        b
    }

    #[test]
    fn a_range_decodes_from_ros1_and_from_ros2_with_or_without_the_variance_of_rolling() {
        let want = RangeMsg {
            header: Header { stamp_ns: Some(12_000_000_005), frame_id: "range".into() },
            radiation_type: 1,
            field_of_view: 0.0611,
            min_range: 0.1,
            max_range: 12.0,
            range: 1.27,
        };
        for data in [cdr_range(1.27, None), cdr_range(1.27, Some(0.0009))] {
            assert_eq!(decode_cdr(MsgType::Range, &data), Ok(Msg::Range(want.clone())));
        }
        let mut b = Vec::new();
        ros1_header(&mut b, 12, 5, "range");
        b.push(1);
        for v in [0.0611f32, 0.1, 12.0, 1.27] {
            b.extend(v.to_le_bytes());
        }
        assert_eq!(decode_ros1(MsgType::Range, &b), Ok(Msg::Range(want)));
        // REP 117's "nothing within range" is +inf, and stays so.
        let Ok(Msg::Range(r)) = decode_cdr(MsgType::Range, &cdr_range(f32::INFINITY, None)) else { panic!("decodes") };
        assert_eq!(r.range, f32::INFINITY);
        assert!(decode_cdr(MsgType::Range, &cdr_range(1.0, None)[..30]).is_err(), "a cut message");
    }

    #[test]
    fn types_are_known_by_their_ros1_and_ros2_names() {
        assert_eq!(MsgType::from_name("sensor_msgs/msg/Range"), Some(MsgType::Range));
        assert_eq!(MsgType::from_name("sensor_msgs/msg/Imu"), Some(MsgType::Imu));
        assert_eq!(MsgType::from_name("sensor_msgs/MultiEchoLaserScan"), Some(MsgType::MultiEchoLaserScan));
        assert_eq!(MsgType::from_name("sensor_msgs/msg/PointCloud2"), Some(MsgType::PointCloud2));
        assert_eq!(MsgType::from_name("sensor_msgs/msg/Image"), None);
    }
}
