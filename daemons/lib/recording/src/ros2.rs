//! The ROS 2 channels: kestrel samples as standard ROS 2 messages in CDR, with `ros2msg`
//! schemas, so Foxglove, the Python `mcap-ros2-support` reader and ROS 2 tools open a
//! recording without knowing kestrel.
//!
//! | kestrel topic | ROS 2 type | frame_id |
//! | --- | --- | --- |
//! | `imu/raw` | `sensor_msgs/msg/Imu` (no orientation: `orientation_covariance[0] = -1`) | `body` |
//! | `lidar/scan` | `sensor_msgs/msg/PointCloud2`, one point per measurement | `lidar` |
//! | `pose/live` | `geometry_msgs/msg/PoseStamped` | `world` |
//! | `pose/corrected` | `geometry_msgs/msg/PoseStamped`, one message per pose of a chunk | `world` |
//! | `points`, `map` | `sensor_msgs/msg/PointCloud2` (`x y z intensity`, float32) | `world` |
//! | `range/down` | `sensor_msgs/msg/Range` (`INFRARED`; REP 117: −inf below the minimum, +inf for no return) | `range` |
//!
//! Scans are `PointCloud2`, not `LaserScan`: `LaserScan` needs evenly spaced angles, and
//! triangulation LiDARs such as the YDLIDAR X2 are not evenly spaced. A scan whose angles
//! are evenly spaced ([`even_angles`]) can also be written as `sensor_msgs/msg/LaserScan`
//! ([`RosEncoder::laser_scan`]); `kestrel export --rosbag2` does so, the mirror does not, so
//! that a topic's type never depends on the data. Each scan point has
//! the fields `x y z intensity range angle` (float32) and `t` (uint32, ns after the header
//! stamp, the convention LiDAR-inertial tools read); a point without a return has
//! `x = y = z = NaN` and `range = 0`, so indices still match the kestrel scan.
//!
//! Header stamps are the samples' `CLOCK_MONOTONIC` stamps (time since boot, not UTC).

use core::any::{Any, TypeId};

use kestrel_types::{
    ChunkElement, ChunkHeader, ChunkRef, ChunkTopic, ImuFlags, ImuSample, LidarScan, PointChunkHeader, Pose,
    RangeSample, SamplePayload, SampleRef, SampleTopic, SampleVisitor, Stamped, Topic, TopicVisitor, WorldPoint,
};
use serde::Serialize;

/// MCAP message encoding of the ROS 2 channels.
pub const MESSAGE_ENCODING: &str = "cdr";
/// MCAP schema encoding of the ROS 2 channels.
pub const SCHEMA_ENCODING: &str = "ros2msg";
/// `frame_id` of IMU messages: the IMU's (accelerometer's) axes, which kestrel takes as body.
pub const BODY_FRAME: &str = "body";
/// `frame_id` of scans.
pub const LIDAR_FRAME: &str = "lidar";
/// `frame_id` of rangefinder distances.
pub const RANGE_FRAME: &str = "range";
/// `frame_id` of poses and world-frame points.
pub const WORLD_FRAME: &str = "world";

/// CDR encapsulation header: plain CDR, little-endian.
const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

const SEPARATOR: &str = "================================================================================\n";
const TIME: &str = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";
const HEADER: &str = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n";
const VECTOR3: &str = "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n";
const QUATERNION: &str = "MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n";
const POINT: &str = "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n";
const POSE: &str = "MSG: geometry_msgs/Pose\nPoint position\nQuaternion orientation\n";
const POINT_FIELD: &str = "MSG: sensor_msgs/PointField\nuint8 INT8=1\nuint8 UINT8=2\nuint8 INT16=3\nuint8 UINT16=4\n\
uint8 INT32=5\nuint8 UINT32=6\nuint8 FLOAT32=7\nuint8 FLOAT64=8\nstring name\nuint32 offset\nuint8 datatype\nuint32 count\n";

fn with_dependencies(main: &str, deps: &[&str]) -> String {
    let mut text = main.to_string();
    for dep in deps {
        text.push_str(SEPARATOR);
        text.push_str(dep);
    }
    text
}

/// A ROS 2 message type kestrel writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RosType {
    /// `sensor_msgs/msg/Imu`.
    Imu,
    /// `sensor_msgs/msg/PointCloud2`.
    PointCloud2,
    /// `geometry_msgs/msg/PoseStamped`.
    PoseStamped,
    /// `sensor_msgs/msg/LaserScan` (never a mirror's type: see [`even_angles`]).
    LaserScan,
    /// `sensor_msgs/msg/Range`.
    Range,
}

impl RosType {
    /// The schema name, e.g. `sensor_msgs/msg/Imu`.
    pub fn name(self) -> &'static str {
        match self {
            RosType::Imu => "sensor_msgs/msg/Imu",
            RosType::PointCloud2 => "sensor_msgs/msg/PointCloud2",
            RosType::PoseStamped => "geometry_msgs/msg/PoseStamped",
            RosType::LaserScan => "sensor_msgs/msg/LaserScan",
            RosType::Range => "sensor_msgs/msg/Range",
        }
    }

    /// The `ros2msg` schema text with every dependency, as rosbag2 writes it.
    pub fn schema(self) -> String {
        match self {
            RosType::Imu => with_dependencies(
                "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\n\
geometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\n\
geometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance\n",
                &[HEADER, TIME, QUATERNION, VECTOR3],
            ),
            RosType::PointCloud2 => with_dependencies(
                "std_msgs/Header header\nuint32 height\nuint32 width\nPointField[] fields\nbool is_bigendian\n\
uint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense\n",
                &[HEADER, TIME, POINT_FIELD],
            ),
            RosType::PoseStamped => with_dependencies(
                "std_msgs/Header header\ngeometry_msgs/Pose pose\n",
                &[HEADER, TIME, POSE, POINT, QUATERNION],
            ),
            RosType::LaserScan => with_dependencies(
                "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\n\
float32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\nfloat32[] ranges\n\
float32[] intensities\n",
                &[HEADER, TIME],
            ),
            RosType::Range => with_dependencies(
                "std_msgs/Header header\nuint8 ULTRASOUND=0\nuint8 INFRARED=1\nuint8 radiation_type\n\
float32 field_of_view\nfloat32 min_range\nfloat32 max_range\nfloat32 range\n",
                &[HEADER, TIME],
            ),
        }
    }
}

/// A ROS 2 message that cannot be serialised (only a failing writer can cause it; writing
/// to a `Vec` does not fail).
#[derive(Debug, thiserror::Error)]
#[error("CDR serialisation failed: {0}")]
pub struct EncodeError(String);

#[derive(Serialize)]
struct Time {
    sec: i32,
    nanosec: u32,
}

impl Time {
    fn from_ns(ns: u64) -> Self {
        // CLOCK_MONOTONIC seconds fit i32 for 68 years of uptime.
        Self { sec: (ns / 1_000_000_000).min(i32::MAX as u64) as i32, nanosec: (ns % 1_000_000_000) as u32 }
    }
}

#[derive(Serialize)]
struct Header<'a> {
    stamp: Time,
    frame_id: &'a str,
}

#[derive(Serialize)]
struct Vector3 {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Serialize)]
struct Quaternion {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(Serialize)]
struct Imu<'a> {
    header: Header<'a>,
    orientation: Quaternion,
    orientation_covariance: [f64; 9],
    angular_velocity: Vector3,
    angular_velocity_covariance: [f64; 9],
    linear_acceleration: Vector3,
    linear_acceleration_covariance: [f64; 9],
}

#[derive(Serialize)]
struct Range<'a> {
    header: Header<'a>,
    radiation_type: u8,
    field_of_view: f32,
    min_range: f32,
    max_range: f32,
    range: f32,
}

#[derive(Serialize)]
struct RosPose {
    position: Vector3,
    orientation: Quaternion,
}

#[derive(Serialize)]
struct PoseStamped<'a> {
    header: Header<'a>,
    pose: RosPose,
}

#[derive(Serialize)]
struct PointField {
    name: &'static str,
    offset: u32,
    datatype: u8,
    count: u32,
}

const FLOAT32: u8 = 7;
const UINT32: u8 = 6;

#[derive(Serialize)]
struct PointCloud2<'a> {
    header: Header<'a>,
    height: u32,
    width: u32,
    fields: &'a [PointField],
    is_bigendian: bool,
    point_step: u32,
    row_step: u32,
    #[serde(with = "serde_bytes")]
    data: &'a [u8],
    is_dense: bool,
}

#[derive(Serialize)]
struct LaserScanMsg<'a> {
    header: Header<'a>,
    angle_min: f32,
    angle_max: f32,
    angle_increment: f32,
    time_increment: f32,
    scan_time: f32,
    range_min: f32,
    range_max: f32,
    ranges: &'a [f32],
    intensities: &'a [f32],
}

/// The angles of a scan whose points are evenly spaced: point `i` is at
/// `angle_min_rad + i · angle_increment_rad`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvenAngles {
    /// Angle of the first point, rad.
    pub angle_min_rad: f32,
    /// Angle from one point to the next, rad (0 for a scan of fewer than two points).
    pub angle_increment_rad: f32,
    /// Largest distance of a point's angle from its place on the even grid, rad.
    pub max_deviation_rad: f32,
}

/// How far a point's angle may be from the even grid for [`even_angles`] to accept the
/// scan: 10 µrad, a hundred times the rounding of an `f32` angle near ±π, and far below the
/// spacing of any 2D LiDAR (a 0.25° scanner: 4.4 mrad).
pub const EVEN_ANGLE_TOLERANCE_RAD: f32 = 1e-5;

/// The scan's angles as `angle_min + i · increment` when every point is within `tolerance_rad`
/// of that grid (the increment from the first and last point); `None` when one is not, or
/// when the angles do not change. A scan of fewer than two points is even.
pub fn even_angles(scan: &LidarScan, tolerance_rad: f32) -> Option<EvenAngles> {
    let angles = &scan.angle_rad[..scan.len()];
    let (Some(&first), Some(&last)) = (angles.first(), angles.last()) else {
        return Some(EvenAngles { angle_min_rad: 0.0, angle_increment_rad: 0.0, max_deviation_rad: 0.0 });
    };
    if angles.len() == 1 {
        return Some(EvenAngles { angle_min_rad: first, angle_increment_rad: 0.0, max_deviation_rad: 0.0 });
    }
    let increment = (f64::from(last) - f64::from(first)) / (angles.len() - 1) as f64;
    if increment == 0.0 || !increment.is_finite() {
        return None;
    }
    let mut max_deviation = 0.0f64;
    for (i, &a) in angles.iter().enumerate() {
        max_deviation = max_deviation.max((f64::from(a) - (f64::from(first) + i as f64 * increment)).abs());
    }
    (max_deviation <= f64::from(tolerance_rad)).then_some(EvenAngles {
        angle_min_rad: first,
        angle_increment_rad: increment as f32,
        max_deviation_rad: max_deviation as f32,
    })
}

/// What a `LaserScan` needs that a kestrel scan does not carry: the scanner's period and
/// range limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaserScanLimits {
    /// Time between scans, s.
    pub scan_time_s: f32,
    /// Shortest range the scanner reports, m.
    pub range_min_m: f32,
    /// Longest range the scanner reports, m.
    pub range_max_m: f32,
}

const SCAN_FIELDS: [PointField; 7] = [
    PointField { name: "x", offset: 0, datatype: FLOAT32, count: 1 },
    PointField { name: "y", offset: 4, datatype: FLOAT32, count: 1 },
    PointField { name: "z", offset: 8, datatype: FLOAT32, count: 1 },
    PointField { name: "intensity", offset: 12, datatype: FLOAT32, count: 1 },
    PointField { name: "range", offset: 16, datatype: FLOAT32, count: 1 },
    PointField { name: "angle", offset: 20, datatype: FLOAT32, count: 1 },
    PointField { name: "t", offset: 24, datatype: UINT32, count: 1 },
];
const SCAN_POINT_STEP: u32 = 28;

// WorldPoint is exactly `x y z intensity` as float32, so its bytes are the cloud's data.
const WORLD_FIELDS: [PointField; 4] = [
    PointField { name: "x", offset: 0, datatype: FLOAT32, count: 1 },
    PointField { name: "y", offset: 4, datatype: FLOAT32, count: 1 },
    PointField { name: "z", offset: 8, datatype: FLOAT32, count: 1 },
    PointField { name: "intensity", offset: 12, datatype: FLOAT32, count: 1 },
];
const _: () = assert!(core::mem::size_of::<WorldPoint>() == 16);

/// The ROS 2 type a topic is mirrored as, decided by its payload type (the table in the
/// module doc): a new topic of one of these payloads is mirrored too, a new payload type is
/// not until it is added here.
pub fn mirror_type(topic: Topic) -> Option<RosType> {
    struct Mirror;
    impl TopicVisitor for Mirror {
        type Output = Option<RosType>;
        fn sample<T: SamplePayload>(self, _: SampleTopic<T>) -> Self::Output {
            let t = TypeId::of::<T>();
            [
                (TypeId::of::<ImuSample>(), RosType::Imu),
                (TypeId::of::<LidarScan>(), RosType::PointCloud2),
                (TypeId::of::<Pose>(), RosType::PoseStamped),
                (TypeId::of::<RangeSample>(), RosType::Range),
            ]
            .into_iter()
            .find_map(|(id, ros)| (id == t).then_some(ros))
        }
        fn chunk<H: ChunkHeader, E: ChunkElement>(self, _: ChunkTopic<H, E>) -> Self::Output {
            if TypeId::of::<E>() == TypeId::of::<Pose>() {
                Some(RosType::PoseStamped)
            } else if TypeId::of::<(H, E)>() == TypeId::of::<(PointChunkHeader, WorldPoint)>() {
                Some(RosType::PointCloud2)
            } else {
                None
            }
        }
    }
    topic.visit(Mirror)
}

/// `elements` as a slice of `T`, when `E` is `T`.
fn slice_as<E: 'static, T: 'static>(elements: &[E]) -> Option<&[T]> {
    // SAFETY: E and T are the same type when their TypeIds are equal.
    (TypeId::of::<E>() == TypeId::of::<T>())
        .then(|| unsafe { core::slice::from_raw_parts(elements.as_ptr().cast::<T>(), elements.len()) })
}

/// Serialises kestrel samples as ROS 2 CDR messages into reused buffers: after the first
/// few samples nothing is allocated.
#[derive(Debug, Default)]
pub struct RosEncoder {
    cloud: Vec<u8>,
    ranges: Vec<f32>,
    intensities: Vec<f32>,
}

fn serialize<T: Serialize>(value: &T, out: &mut Vec<u8>) -> Result<(), EncodeError> {
    out.clear();
    out.extend_from_slice(&CDR_LE);
    // Alignment in CDR counts from after the encapsulation header; the serializer counts
    // from its own start, which is exactly there.
    cdr_encoding::to_writer::<T, byteorder::LittleEndian, _>(&mut *out, value).map_err(|e| EncodeError(e.to_string()))
}

fn quaternion(world_from_body: [f64; 4]) -> Quaternion {
    let [w, x, y, z] = world_from_body;
    Quaternion { x, y, z, w }
}

impl RosEncoder {
    /// An encoder with empty buffers.
    pub fn new() -> Self {
        Self::default()
    }

    /// Message `index` of `sample`'s ROS 2 mirror into `out`, with the `seq` and stamp it is
    /// recorded with; `None` past the last one (a chunk of poses gives one message per pose,
    /// everything else one, a payload without mirror none).
    pub fn encode(
        &mut self,
        sample: SampleRef<'_>,
        index: usize,
        out: &mut Vec<u8>,
    ) -> Result<Option<(u64, u64)>, EncodeError> {
        struct Encode<'e> {
            encoder: &'e mut RosEncoder,
            index: usize,
            out: &'e mut Vec<u8>,
        }
        impl<'a> SampleVisitor<'a> for Encode<'_> {
            type Output = Result<Option<(u64, u64)>, EncodeError>;
            fn sample<T: SamplePayload>(self, _: SampleTopic<T>, value: &'a T) -> Self::Output {
                let any = value as &dyn Any;
                if self.index > 0 {
                    return Ok(None);
                } else if let Some(s) = any.downcast_ref::<ImuSample>() {
                    self.encoder.imu(s, self.out)?;
                } else if let Some(s) = any.downcast_ref::<LidarScan>() {
                    self.encoder.scan(s, self.out)?;
                } else if let Some(p) = any.downcast_ref::<Pose>() {
                    self.encoder.pose(p, self.out)?;
                } else if let Some(r) = any.downcast_ref::<RangeSample>() {
                    self.encoder.range(r, self.out)?;
                } else {
                    return Ok(None);
                }
                Ok(Some((value.seq(), value.stamp_ns())))
            }
            fn chunk<H: ChunkHeader, E: ChunkElement>(
                self,
                _: ChunkTopic<H, E>,
                chunk: ChunkRef<'a, H, E>,
            ) -> Self::Output {
                if let Some(poses) = slice_as::<E, Pose>(chunk.elements) {
                    let Some(p) = poses.get(self.index) else { return Ok(None) };
                    self.encoder.pose(p, self.out)?;
                    return Ok(Some((p.seq, p.stamp_ns)));
                }
                let header = (chunk.header as &dyn Any).downcast_ref::<PointChunkHeader>();
                match (header, slice_as::<E, WorldPoint>(chunk.elements)) {
                    (Some(h), Some(points)) if self.index == 0 => {
                        self.encoder.points(h, points, self.out)?;
                        Ok(Some((h.seq, h.stamp_ns())))
                    }
                    _ => Ok(None),
                }
            }
        }
        sample.visit(Encode { encoder: self, index, out })
    }

    /// `sensor_msgs/msg/Imu` of a raw sample: no orientation (`covariance[0]` = -1), an
    /// invalid gyro or accelerometer marked the same way, other covariances unknown (0).
    pub fn imu(&mut self, s: &ImuSample, out: &mut Vec<u8>) -> Result<(), EncodeError> {
        let unknown = [0.0; 9];
        let mut absent = [0.0; 9];
        absent[0] = -1.0;
        let msg = Imu {
            header: Header { stamp: Time::from_ns(s.stamp_ns), frame_id: BODY_FRAME },
            orientation: Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 0.0 },
            orientation_covariance: absent,
            angular_velocity: Vector3 { x: s.gyro_rad_s[0], y: s.gyro_rad_s[1], z: s.gyro_rad_s[2] },
            angular_velocity_covariance: if s.has(ImuFlags::GYRO_VALID) { unknown } else { absent },
            linear_acceleration: Vector3 { x: s.accel_m_s2[0], y: s.accel_m_s2[1], z: s.accel_m_s2[2] },
            linear_acceleration_covariance: if s.has(ImuFlags::ACCEL_VALID) { unknown } else { absent },
        };
        serialize(&msg, out)
    }

    /// `sensor_msgs/msg/PointCloud2` of a scan in the LiDAR frame (see the module doc).
    pub fn scan(&mut self, scan: &LidarScan, out: &mut Vec<u8>) -> Result<(), EncodeError> {
        let n = scan.len();
        self.cloud.clear();
        self.cloud.reserve(n * SCAN_POINT_STEP as usize);
        let mut dense = true;
        for i in 0..n {
            let (angle, range) = (scan.angle_rad[i], scan.range_m[i]);
            let (x, y) = if range > 0.0 {
                let (s, c) = angle.sin_cos();
                (range * c, range * s)
            } else {
                dense = false;
                (f32::NAN, f32::NAN)
            };
            let z = if range > 0.0 { 0.0f32 } else { f32::NAN };
            for v in [x, y, z, f32::from(scan.intensity[i]), range, angle] {
                self.cloud.extend_from_slice(&v.to_le_bytes());
            }
            self.cloud.extend_from_slice(&scan.time_offset_ns[i].to_le_bytes());
        }
        let msg = PointCloud2 {
            header: Header { stamp: Time::from_ns(scan.stamp_ns), frame_id: LIDAR_FRAME },
            height: 1,
            width: n as u32,
            fields: &SCAN_FIELDS,
            is_bigendian: false,
            point_step: SCAN_POINT_STEP,
            row_step: SCAN_POINT_STEP * n as u32,
            data: &self.cloud,
            is_dense: dense,
        };
        serialize(&msg, out)
    }

    /// `sensor_msgs/msg/LaserScan` of a scan whose angles are `angles` (from
    /// [`even_angles`]) in the LiDAR frame, stamped at its first point. A point without a
    /// return (range 0) is `+inf`, REP 117's "no return within range"; `time_increment` is
    /// the mean time from one point to the next; intensities are the raw values as float32,
    /// empty when the scan has none (all 0).
    pub fn laser_scan(
        &mut self,
        scan: &LidarScan,
        angles: EvenAngles,
        limits: LaserScanLimits,
        out: &mut Vec<u8>,
    ) -> Result<(), EncodeError> {
        let n = scan.len();
        self.ranges.clear();
        self.ranges.extend(scan.range_m[..n].iter().map(|&r| if r > 0.0 { r } else { f32::INFINITY }));
        self.intensities.clear();
        if scan.intensity[..n].iter().any(|&i| i != 0) {
            self.intensities.extend(scan.intensity[..n].iter().map(|&i| f32::from(i)));
        }
        let time_increment_s = match (scan.time_offset_ns[..n].first(), scan.time_offset_ns[..n].last()) {
            (Some(&t0), Some(&t1)) if n > 1 => (f64::from(t1) - f64::from(t0)) / (n - 1) as f64 * 1e-9,
            _ => 0.0,
        };
        let msg = LaserScanMsg {
            header: Header { stamp: Time::from_ns(scan.stamp_ns), frame_id: LIDAR_FRAME },
            angle_min: angles.angle_min_rad,
            angle_max: angles.angle_min_rad + n.saturating_sub(1) as f32 * angles.angle_increment_rad,
            angle_increment: angles.angle_increment_rad,
            time_increment: time_increment_s as f32,
            scan_time: limits.scan_time_s,
            range_min: limits.range_min_m,
            range_max: limits.range_max_m,
            ranges: &self.ranges,
            intensities: &self.intensities,
        };
        serialize(&msg, out)
    }

    /// `sensor_msgs/msg/Range` of a rangefinder distance (kestrel's rangefinders are light:
    /// `INFRARED`); an invalid distance is −inf when below the minimum, else +inf (REP 117).
    pub fn range(&mut self, r: &RangeSample, out: &mut Vec<u8>) -> Result<(), EncodeError> {
        const INFRARED: u8 = 1;
        let range = if r.is_valid() {
            r.distance_m
        } else if r.distance_m > 0.0 && r.distance_m < r.min_range_m {
            f32::NEG_INFINITY
        } else {
            f32::INFINITY
        };
        let msg = Range {
            header: Header { stamp: Time::from_ns(r.stamp_ns), frame_id: RANGE_FRAME },
            radiation_type: INFRARED,
            field_of_view: r.field_of_view_rad,
            min_range: r.min_range_m,
            max_range: r.max_range_m,
            range,
        };
        serialize(&msg, out)
    }

    /// `geometry_msgs/msg/PoseStamped` of a pose in the world frame.
    pub fn pose(&mut self, p: &Pose, out: &mut Vec<u8>) -> Result<(), EncodeError> {
        let msg = PoseStamped {
            header: Header { stamp: Time::from_ns(p.stamp_ns), frame_id: WORLD_FRAME },
            pose: RosPose {
                position: Vector3 { x: p.position_m[0], y: p.position_m[1], z: p.position_m[2] },
                orientation: quaternion(p.world_from_body),
            },
        };
        serialize(&msg, out)
    }

    /// `sensor_msgs/msg/PointCloud2` of a chunk of world points, stamped with the chunk's
    /// last stamp.
    pub fn points(
        &mut self,
        header: &PointChunkHeader,
        points: &[WorldPoint],
        out: &mut Vec<u8>,
    ) -> Result<(), EncodeError> {
        self.cloud.clear();
        let mut dense = true;
        for p in points {
            dense &= p.position_m.iter().all(|v| v.is_finite());
            for v in [p.position_m[0], p.position_m[1], p.position_m[2], p.intensity] {
                self.cloud.extend_from_slice(&v.to_le_bytes());
            }
        }
        let n = points.len() as u32;
        let msg = PointCloud2 {
            header: Header { stamp: Time::from_ns(header.last_stamp_ns), frame_id: WORLD_FRAME },
            height: 1,
            width: n,
            fields: &WORLD_FIELDS,
            is_bigendian: false,
            point_step: 16,
            row_step: 16 * n,
            data: &self.cloud,
            is_dense: dense,
        };
        serialize(&msg, out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn imu_is_cdr_with_the_ros_layout() {
        let mut enc = RosEncoder::new();
        let mut out = Vec::new();
        let s = ImuSample::new(3_500_000_001, 1, [0.1, 0.2, 0.3], [0.0, 0.0, 9.81]);
        enc.imu(&s, &mut out).expect("encodes");
        assert_eq!(&out[..4], &CDR_LE);
        // stamp: sec 3, nanosec 500000001
        assert_eq!(&out[4..8], &3i32.to_le_bytes());
        assert_eq!(&out[8..12], &500_000_001u32.to_le_bytes());
        // frame_id "body": length 5 with the NUL.
        assert_eq!(&out[12..16], &5u32.to_le_bytes());
        assert_eq!(&out[16..21], b"body\0");
        // Header 4+4+4+5 = 17 bytes of body; the quaternion aligns to 8: body offset 24.
        let q_at = 4 + 24;
        assert_eq!(&out[q_at..q_at + 8], &0f64.to_le_bytes());
        // 4 quaternion + 9 cov + 3 gyro + 9 cov + 3 accel + 9 cov doubles follow.
        assert_eq!(out.len(), q_at + 37 * 8);
        let cov_at = q_at + 32;
        assert_eq!(&out[cov_at..cov_at + 8], &(-1f64).to_le_bytes());
        let gyro_at = cov_at + 72;
        assert_eq!(&out[gyro_at..gyro_at + 8], &0.1f64.to_le_bytes());
    }

    #[test]
    fn range_is_cdr_with_the_ros_layout_and_rep_117_for_no_return() {
        let mut enc = RosEncoder::new();
        let mut out = Vec::new();
        let mut r = RangeSample::new(2_000_000_007, 4, 1.25, 0.1, 12.0);
        r.field_of_view_rad = 0.0625;
        enc.range(&r, &mut out).expect("encodes");
        assert_eq!(&out[..4], &CDR_LE);
        assert_eq!(&out[4..8], &2i32.to_le_bytes());
        assert_eq!(&out[8..12], &7u32.to_le_bytes());
        // frame_id "range": length 6 with the NUL; radiation_type at body offset 18, the four
        // floats aligned to 4 from 20.
        assert_eq!(&out[12..16], &6u32.to_le_bytes());
        assert_eq!(&out[16..22], b"range\0");
        assert_eq!(out[4 + 18], 1, "INFRARED");
        let f = |at: usize| f32::from_le_bytes(out[4 + at..8 + at].try_into().expect("4 bytes"));
        assert_eq!((f(20), f(24), f(28), f(32)), (0.0625, 0.1, 12.0, 1.25));
        assert_eq!(out.len(), 4 + 36);
        let mut near = r;
        near.distance_m = 0.05;
        near.flags = 0;
        out.clear();
        enc.range(&near, &mut out).expect("encodes");
        assert_eq!(f32::from_le_bytes(out[36..40].try_into().expect("4")), f32::NEG_INFINITY);
        near.distance_m = 0.0;
        out.clear();
        enc.range(&near, &mut out).expect("encodes");
        assert_eq!(f32::from_le_bytes(out[36..40].try_into().expect("4")), f32::INFINITY);
    }

    #[test]
    fn scan_cloud_has_a_point_per_measurement() {
        let mut scan = LidarScan::boxed();
        scan.push(0, 0.0, 2.0, 5);
        scan.push(10, core::f32::consts::FRAC_PI_2, 0.0, 0);
        let mut enc = RosEncoder::new();
        let mut out = Vec::new();
        enc.scan(&scan, &mut out).expect("encodes");
        assert_eq!(enc.cloud.len(), 2 * SCAN_POINT_STEP as usize);
        assert_eq!(&enc.cloud[0..4], &2.0f32.to_le_bytes());
        assert!(f32::from_le_bytes([enc.cloud[28], enc.cloud[29], enc.cloud[30], enc.cloud[31]]).is_nan());
        assert_eq!(&enc.cloud[52..56], &10u32.to_le_bytes());
        // The data block is the message's tail, before the final is_dense byte.
        let tail = &out[out.len() - 1 - enc.cloud.len()..out.len() - 1];
        assert_eq!(tail, &enc.cloud[..]);
        assert_eq!(out[out.len() - 1], 0, "not dense: a point has no return");
    }

    #[test]
    fn an_even_scan_is_a_laser_scan_with_inf_for_no_return() {
        let mut scan = LidarScan::boxed();
        for i in 0..5u32 {
            let range = if i == 2 { 0.0 } else { 1.0 + i as f32 };
            scan.push(i * 1000, -1.0 + 0.25 * i as f32, range, 0);
        }
        let angles = even_angles(&scan, EVEN_ANGLE_TOLERANCE_RAD).expect("even");
        assert_eq!(angles.angle_min_rad, -1.0);
        assert_eq!(angles.angle_increment_rad, 0.25);
        let limits = LaserScanLimits { scan_time_s: 0.1, range_min_m: 0.1, range_max_m: 8.0 };
        let mut enc = RosEncoder::new();
        let mut out = Vec::new();
        enc.laser_scan(&scan, angles, limits, &mut out).expect("encodes");
        assert_eq!(enc.ranges, [1.0, 2.0, f32::INFINITY, 4.0, 5.0]);
        // Header: 4 encapsulation + 8 stamp + 4 length + "lidar\0" = 22, floats align to 4.
        let f = |at: usize| f32::from_le_bytes([out[at], out[at + 1], out[at + 2], out[at + 3]]);
        assert_eq!([f(24), f(28), f(32)], [-1.0, 0.0, 0.25], "angle_min, angle_max, angle_increment");
        assert_eq!(f(36), 1e-6, "time_increment: 1000 ns per point");
        assert_eq!(&out[52..56], &5u32.to_le_bytes(), "5 ranges");
        assert_eq!(&out[out.len() - 4..], &0u32.to_le_bytes(), "no intensities");

        scan.angle_rad[3] += 1e-3;
        assert_eq!(even_angles(&scan, EVEN_ANGLE_TOLERANCE_RAD), None, "one point off the grid");
    }

    #[test]
    fn schemas_carry_their_dependencies() {
        let s = RosType::PoseStamped.schema();
        assert!(s.starts_with("std_msgs/Header header\n"));
        assert!(s.contains("MSG: geometry_msgs/Quaternion\n"));
        assert!(RosType::PointCloud2.schema().contains("MSG: sensor_msgs/PointField\n"));
    }
}
