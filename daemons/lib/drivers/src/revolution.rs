//! Points into revolutions: the assembler both LiDAR parsers fill.
//!
//! Points arrive in the sensor's own angle convention (degrees, in its direction of
//! rotation); the assembler turns them into the [`LidarScan`] convention (radians,
//! counter-clockwise about +z from +x) and times them relative to the revolution's first
//! point. The scan lives in one heap allocation made at start-up and is reused.

use core::f64::consts::PI;

use kestrel_types::{LIDAR_SCAN_CAPACITY, LidarScan};
use serde::Deserialize;

/// Which way the sensor's angles grow, seen from above (from the LiDAR frame's +z).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Rotation {
    /// Angles grow clockwise (YDLIDAR X2/X4, LDROBOT LD06/LD19): `angle_rad = −angle`.
    #[default]
    Clockwise,
    /// Angles grow counter-clockwise, as in `LidarScan`.
    CounterClockwise,
}

impl Rotation {
    /// The `LidarScan` angle (rad, CCW, in `[0, 2π)`) of a sensor angle in degrees.
    pub fn to_scan_rad(self, device_deg: f64) -> f32 {
        let ccw_deg = match self {
            Rotation::Clockwise => -device_deg,
            Rotation::CounterClockwise => device_deg,
        };
        let r = (ccw_deg.rem_euclid(360.0) * PI / 180.0) as f32;
        // Rounding (in rem_euclid or to f32) can land exactly on 2π, which is 0.
        if r >= core::f32::consts::TAU { 0.0 } else { r }
    }
}

/// The longest a revolution may last before it is cut (a stalled motor, a lost start
/// mark): `time_offset_ns` is 32-bit.
const MAX_REVOLUTION_NS: u64 = 2_000_000_000;

/// Collects points into one revolution at a time.
#[derive(Debug)]
pub struct RevolutionAssembler {
    scan: Box<LidarScan>,
    rotation: Rotation,
    /// Host time of the first point, ns.
    first_ns: Option<u64>,
    last_ns: u64,
    /// Sensor angle of the last point, degrees, for wrap detection.
    last_device_deg: Option<f64>,
    /// Whether points are expected before the first start mark (true until one came).
    before_first_start: bool,
    revolutions: u64,
    incomplete: u64,
}

impl RevolutionAssembler {
    /// An empty assembler; `intensity` says whether the sensor reports return strength.
    pub fn new(rotation: Rotation, intensity: bool) -> Self {
        let mut scan = LidarScan::boxed();
        if intensity {
            scan.flags |= LidarScan::FLAG_INTENSITY_VALID;
        }
        Self {
            scan,
            rotation,
            first_ns: None,
            last_ns: 0,
            last_device_deg: None,
            before_first_start: true,
            revolutions: 0,
            incomplete: 0,
        }
    }

    /// Revolutions handed out so far.
    pub fn revolutions(&self) -> u64 {
        self.revolutions
    }

    /// Revolutions handed out with [`LidarScan::FLAG_INCOMPLETE`].
    pub fn incomplete(&self) -> u64 {
        self.incomplete
    }

    /// The sensor angle of the previous point, degrees.
    pub fn last_device_deg(&self) -> Option<f64> {
        self.last_device_deg
    }

    /// Marks the revolution being collected as missing data (a dropped packet).
    pub fn mark_incomplete(&mut self) {
        self.scan.flags |= LidarScan::FLAG_INCOMPLETE;
    }

    /// Sets the sensor's clock for the revolution, if it has none yet.
    pub fn set_device_stamp(&mut self, device_ns: u64) {
        if self.scan.device_stamp_ns == 0 {
            self.scan.device_stamp_ns = device_ns;
        }
    }

    /// A start-of-revolution mark: hands the revolution collected so far to `out`.
    pub fn start_revolution(&mut self, out: &mut dyn FnMut(&LidarScan)) {
        if self.before_first_start {
            // Points before the first mark are a partial revolution.
            self.scan.flags |= LidarScan::FLAG_INCOMPLETE;
            self.before_first_start = false;
        }
        self.emit(out);
    }

    /// Adds one point measured at host time `t_ns`, at sensor angle `device_deg`.
    pub fn push(&mut self, t_ns: u64, device_deg: f64, range_m: f32, intensity: u16, out: &mut dyn FnMut(&LidarScan)) {
        let first = *self.first_ns.get_or_insert(t_ns);
        let mut offset = t_ns.saturating_sub(first);
        if offset > MAX_REVOLUTION_NS || self.scan.len() >= LIDAR_SCAN_CAPACITY {
            self.scan.flags |= LidarScan::FLAG_INCOMPLETE;
            self.emit(out);
            self.first_ns = Some(t_ns);
            offset = 0;
        }
        let angle = self.rotation.to_scan_rad(device_deg);
        self.scan.push(offset as u32, angle, range_m, intensity);
        self.last_ns = self.last_ns.max(t_ns);
        self.last_device_deg = Some(device_deg);
    }

    /// Hands out what was collected (the end of a stream), marked incomplete.
    pub fn flush(&mut self, out: &mut dyn FnMut(&LidarScan)) {
        if !self.scan.is_empty() {
            self.scan.flags |= LidarScan::FLAG_INCOMPLETE;
        }
        self.emit(out);
    }

    fn emit(&mut self, out: &mut dyn FnMut(&LidarScan)) {
        if !self.scan.is_empty() {
            let first = self.first_ns.unwrap_or(0);
            self.scan.stamp_ns = first;
            self.scan.duration_ns = self.last_ns.saturating_sub(first);
            if self.scan.flags & LidarScan::FLAG_INCOMPLETE != 0 {
                self.incomplete += 1;
            }
            self.revolutions += 1;
            out(&self.scan);
        }
        let keep = self.scan.flags & LidarScan::FLAG_INTENSITY_VALID;
        self.scan.clear();
        self.scan.flags = keep;
        self.first_ns = None;
        self.last_ns = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clockwise_angles_are_mirrored_into_ccw() {
        let cw = Rotation::Clockwise;
        assert_eq!(cw.to_scan_rad(0.0), 0.0);
        assert!((cw.to_scan_rad(90.0) - (1.5 * PI) as f32).abs() < 1e-6);
        assert!((cw.to_scan_rad(270.0) - (0.5 * PI) as f32).abs() < 1e-6);
        assert!((Rotation::CounterClockwise.to_scan_rad(450.0) - (0.5 * PI) as f32).abs() < 1e-6);
        assert!(cw.to_scan_rad(1e-18) < (2.0 * PI) as f32);
    }

    #[test]
    fn revolutions_are_cut_at_start_marks_and_the_first_is_incomplete() {
        let mut a = RevolutionAssembler::new(Rotation::Clockwise, false);
        let mut got: Vec<(usize, u32, u64, u64)> = Vec::new();
        let mut out = |s: &LidarScan| got.push((s.len(), s.flags, s.stamp_ns, s.duration_ns));
        a.push(100, 350.0, 1.0, 0, &mut out);
        a.start_revolution(&mut out);
        a.push(200, 1.0, 1.0, 0, &mut out);
        a.push(300, 2.0, 0.0, 0, &mut out);
        a.start_revolution(&mut out);
        assert_eq!(got, vec![(1, LidarScan::FLAG_INCOMPLETE, 100, 0), (2, 0, 200, 100)]);
        assert_eq!(a.revolutions(), 2);
        assert_eq!(a.incomplete(), 1);
    }
}
