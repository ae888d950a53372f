//! A `sensor_msgs/PointCloud2` read as a 2D scan: what `kestrel export --rosbag2` writes for
//! a LiDAR whose angles are not evenly spaced (the YDLIDAR X2, the LD06), and what some 2D
//! LiDAR drivers publish instead of a `LaserScan`.
//!
//! - kestrel's own layout (fields `range` and `angle`, see `kestrel_recording::ros2`) is
//!   read as written: every point is a beam, a point without a return (`range` 0, `x` NaN)
//!   included, so the scan comes back as it was recorded.
//! - Any other cloud with `x` and `y`: range `hypot(x, y)`, angle `atan2(y, x)`; a point
//!   whose `x` or `y` is not finite is a beam without a return at the previous beam's angle.
//! - Beam times from `t` (ns after the stamp, the convention of kestrel, Ouster and the
//!   LiDAR-inertial tools) or `time` (s after the stamp, negative allowed, Velodyne's): the
//!   stamp moves to the earliest beam when one is before it. Without either, every beam gets
//!   the stamp (counted by the import's checks).
//!
//! Not a scan, and an error naming why: a cloud in a fixed frame (`world`, `map`, `odom`,
//! `earth`: a map or a world-frame point set, as kestrel exports `points` and `map`), a point
//! off the frame's z = 0 plane by more than [`PLANE_TOLERANCE_M`] (a 3D cloud), a cloud
//! without `x` and `y`, or a layout that does not fit its bytes.

use crate::msg::{DecodeError, Header, ScanMsg};

/// How far from its frame's z = 0 plane a point of a 2D scan may be, m.
pub const PLANE_TOLERANCE_M: f64 = 1e-3;

/// REP 105's fixed frames (and kestrel's `world`): a cloud there is not a sensor's scan.
const FIXED_FRAMES: [&str; 4] = ["world", "map", "odom", "earth"];

/// One `sensor_msgs/PointField`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Field {
    /// `name`.
    pub name: String,
    /// `offset` in the point, bytes.
    pub offset: u32,
    /// `datatype`: 1–8, `INT8` … `FLOAT64`.
    pub datatype: u8,
    /// `count`.
    pub count: u32,
}

/// A `sensor_msgs/PointCloud2` as either wire format holds it.
#[derive(Debug, Clone, PartialEq)]
pub struct Cloud<'a> {
    /// The header.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Points per row.
    pub width: u32,
    /// The point's fields.
    pub fields: Vec<Field>,
    /// The values' byte order.
    pub is_bigendian: bool,
    /// Bytes per point.
    pub point_step: u32,
    /// Bytes per row.
    pub row_step: u32,
    /// The points.
    pub data: &'a [u8],
}

/// A field found in the layout: where, and how to read it.
#[derive(Debug, Clone, Copy)]
struct Reader {
    offset: usize,
    datatype: u8,
    big_endian: bool,
}

fn size_of(datatype: u8) -> Option<usize> {
    match datatype {
        1 | 2 => Some(1),
        3 | 4 => Some(2),
        5..=7 => Some(4),
        8 => Some(8),
        _ => None,
    }
}

impl Reader {
    fn read(self, point: &[u8]) -> f64 {
        let b = &point[self.offset..self.offset + size_of(self.datatype).unwrap_or(0)];
        let e = self.big_endian;
        macro_rules! num {
            ($t:ty) => {{
                let a = b.try_into().expect("sized by size_of");
                f64::from(if e { <$t>::from_be_bytes(a) } else { <$t>::from_le_bytes(a) })
            }};
        }
        match self.datatype {
            1 => f64::from(b[0] as i8),
            2 => f64::from(b[0]),
            3 => num!(i16),
            4 => num!(u16),
            5 => num!(i32),
            6 => num!(u32),
            7 => num!(f32),
            _ => num!(f64),
        }
    }
}

impl Cloud<'_> {
    fn field(&self, name: &str) -> Result<Option<Reader>, DecodeError> {
        let Some(f) = self.fields.iter().find(|f| f.name == name) else { return Ok(None) };
        let size = size_of(f.datatype).ok_or_else(|| format!("field {name} has datatype {}, not 1–8", f.datatype))?;
        if f.offset as usize + size > self.point_step as usize {
            return Err(format!(
                "field {name} ({size} bytes at offset {}) does not fit in a point of {} bytes",
                f.offset, self.point_step
            ));
        }
        Ok(Some(Reader { offset: f.offset as usize, datatype: f.datatype, big_endian: self.is_bigendian }))
    }

    /// The points, row by row.
    fn points(&self) -> Result<impl Iterator<Item = &[u8]>, DecodeError> {
        let (w, h, step, row) =
            (self.width as usize, self.height as usize, self.point_step as usize, self.row_step as usize);
        if step == 0 || w.checked_mul(step).is_none_or(|r| r > row) {
            return Err(format!("{w} points of {step} bytes do not fit in a row of {row} bytes"));
        }
        if row.checked_mul(h).is_none_or(|n| n > self.data.len()) {
            return Err(format!("{h} rows of {row} bytes do not fit in {} bytes of data", self.data.len()));
        }
        Ok(self.data.chunks(row).take(h).flat_map(move |r| r.chunks_exact(step).take(w)))
    }

    /// The cloud as a scan, or why it is not one (see the module doc).
    pub fn scan(&self) -> Result<ScanMsg, DecodeError> {
        let frame = self.header.frame_id.trim_start_matches('/');
        if FIXED_FRAMES.contains(&frame) {
            return Err(format!("a cloud in the fixed frame {frame} is a map or world points, not a 2D scan"));
        }
        let (Some(x), Some(y)) = (self.field("x")?, self.field("y")?) else {
            return Err("a cloud without x and y fields is not a 2D scan".into());
        };
        let z = self.field("z")?;
        let kestrel = match (self.field("range")?, self.field("angle")?) {
            (Some(r), Some(a)) => Some((r, a)),
            _ => None,
        };
        let intensity = self.field("intensity")?;
        // `t` in ns, `time` in s: a beam's time after the stamp, in s.
        let time = match (self.field("t")?, self.field("time")?) {
            (Some(t), _) => Some((t, 1e-9)),
            (None, Some(t)) => Some((t, 1.0)),
            (None, None) => None,
        };
        // Checked against the data before anything is sized by the header's counts.
        let points = self.points()?;
        let n = (self.width as usize) * (self.height as usize);
        let (mut ranges, mut angles, mut intensities) = (Vec::with_capacity(n), Vec::with_capacity(n), Vec::new());
        let mut times_s = Vec::with_capacity(if time.is_some() { n } else { 0 });
        let mut last_angle = 0.0f32;
        for (i, p) in points.enumerate() {
            let (px, py) = (x.read(p), y.read(p));
            let returned = px.is_finite() && py.is_finite();
            if let Some(z) = z.map(|z| z.read(p)).filter(|z| returned && z.abs() > PLANE_TOLERANCE_M) {
                return Err(format!("point {i} is {z:.3} m off the frame's z = 0 plane: a 3D cloud, not a 2D scan"));
            }
            let (range, angle) = match kestrel {
                Some((r, a)) => (r.read(p) as f32, a.read(p) as f32),
                None if returned => (px.hypot(py) as f32, py.atan2(px) as f32),
                None => (f32::NAN, last_angle),
            };
            if !angle.is_finite() {
                return Err(format!("point {i} has an angle of {angle}"));
            }
            last_angle = angle;
            ranges.push(if returned { range } else { f32::NAN });
            angles.push(angle);
            if let Some(v) = intensity {
                intensities.push(v.read(p) as f32);
            }
            if let Some((t, scale)) = time {
                times_s.push(t.read(p) * scale);
            }
        }
        let (stamp_ns, offsets_ns) = beam_times(self.header.stamp_ns, &times_s)?;
        let header = Header { stamp_ns, frame_id: self.header.frame_id.clone() };
        Ok(ScanMsg::per_beam(header, ranges, intensities, angles, offsets_ns))
    }
}

/// The stamp and the beams' offsets from it, ns: the stamp moves back to the earliest beam
/// when one is before it (offsets are never negative in a kestrel scan).
fn beam_times(stamp_ns: Option<u64>, times_s: &[f64]) -> Result<(Option<u64>, Vec<u32>), DecodeError> {
    if let Some(i) = times_s.iter().position(|t| !t.is_finite()) {
        return Err(format!("point {i}'s time is {}", times_s[i]));
    }
    let earliest = times_s.iter().copied().fold(0.0f64, f64::min);
    let shift_ns = (earliest * 1e9).round() as i64;
    let stamp_ns = stamp_ns.and_then(|s| s.checked_add_signed(shift_ns));
    let mut offsets = Vec::with_capacity(times_s.len());
    for (i, &t) in times_s.iter().enumerate() {
        let ns = ((t - earliest) * 1e9).round();
        if ns > f64::from(u32::MAX) {
            return Err(format!("point {i} is {t} s after the stamp: longer than a scan"));
        }
        offsets.push(ns as u32);
    }
    Ok((stamp_ns, offsets))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A cloud of `points` (x, y, z, time) in `frame`, fields x y z (f32) and `time` (f32 s).
    fn cloud(frame: &str, points: &[[f32; 4]]) -> (Vec<Field>, Vec<u8>, Header) {
        let fields = ["x", "y", "z", "time"]
            .iter()
            .zip(0u32..)
            .map(|(n, i)| Field { name: (*n).into(), offset: 4 * i, datatype: 7, count: 1 })
            .collect();
        let data = points.iter().flatten().flat_map(|v| v.to_le_bytes()).collect();
        (fields, data, Header { stamp_ns: Some(10_000_000_000), frame_id: frame.into() })
    }

    fn as_cloud<'a>(fields: Vec<Field>, data: &'a [u8], header: Header, width: u32) -> Cloud<'a> {
        Cloud { header, height: 1, width, fields, is_bigendian: false, point_step: 16, row_step: 16 * width, data }
    }

    #[test]
    fn a_planar_cloud_is_a_scan_with_its_angles_and_velodyne_times_before_the_stamp() {
        let pts = [[1.0, 0.0, 0.0, -0.01], [0.0, 2.0, 0.0, -0.005], [f32::NAN, f32::NAN, f32::NAN, 0.0]];
        let (fields, data, header) = cloud("laser", &pts);
        let s = as_cloud(fields, &data, header, 3).scan().expect("a scan");
        assert_eq!(s.header.stamp_ns, Some(9_990_000_000), "moved back to the earliest beam");
        assert_eq!(s.offsets_ns, [0, 5_000_000, 10_000_000]);
        assert_eq!(s.angles, [0.0, core::f32::consts::FRAC_PI_2, core::f32::consts::FRAC_PI_2]);
        assert_eq!(&s.ranges[..2], &[1.0, 2.0]);
        assert!(s.ranges[2].is_nan(), "no return");
        assert!(s.intensities.is_empty());
    }

    #[test]
    fn a_3d_cloud_a_world_cloud_and_a_cut_one_are_not_scans_and_say_why() {
        let (fields, data, header) = cloud("velodyne", &[[1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.5, 0.0]]);
        let e = as_cloud(fields, &data, header, 2).scan().expect_err("3D");
        assert!(e.contains("point 1 is 0.500 m off the frame's z = 0 plane"), "{e}");
        let (fields, data, header) = cloud("/map", &[[1.0, 0.0, 0.0, 0.0]]);
        let e = as_cloud(fields, &data, header, 1).scan().expect_err("a map");
        assert!(e.contains("fixed frame map"), "{e}");
        let (fields, data, header) = cloud("laser", &[[1.0, 0.0, 0.0, 0.0]]);
        let e = as_cloud(fields, &data[..15], header, 1).scan().expect_err("cut");
        assert!(e.contains("do not fit in 15 bytes"), "{e}");
        let (mut fields, data, header) = cloud("laser", &[[1.0, 0.0, 0.0, 0.0]]);
        fields[3].offset = 14;
        let e = as_cloud(fields, &data, header, 1).scan().expect_err("a field past the point");
        assert!(e.contains("field time (4 bytes at offset 14) does not fit"), "{e}");
    }
}
