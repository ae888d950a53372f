use core::mem::MaybeUninit;

use crate::payload::ZeroCopySend;

use crate::assert_layout;

/// Points one [`LidarScan`] can hold. The YDLIDAR X2 gives about 500 per revolution, an
/// LD06 about 450, a Hokuyo URG-04LX 682; 4096 leaves room for denser sensors.
pub const LIDAR_SCAN_CAPACITY: usize = 4096;

/// One revolution of a 2D LiDAR, as the sensor measured it (factory corrections only).
///
/// Points are in the LiDAR frame: x forward, y left, z up (right-handed, REP 103); a point
/// of angle `a` and range `r` lies at `(r cos a, r sin a, 0)`, angle counter-clockwise
/// about +z from +x. Drivers of clockwise sensors convert. Angles are per point because
/// triangulation sensors such as the X2 are not evenly spaced. Point `i` was measured at
/// `stamp_ns + time_offset_ns[i]`. Only the first `point_count` entries are meaningful.
///
/// Type name `kestrel.LidarScan.v1`, 57 384 bytes, alignment 8:
///
/// | offset | field | C type |
/// | --- | --- | --- |
/// | 0 | `stamp_ns` | `uint64_t` |
/// | 8 | `device_stamp_ns` | `uint64_t` |
/// | 16 | `seq` | `uint64_t` |
/// | 24 | `duration_ns` | `uint64_t` |
/// | 32 | `point_count` | `uint32_t` |
/// | 36 | `flags` | `uint32_t` |
/// | 40 | `time_offset_ns` | `uint32_t[4096]` |
/// | 16424 | `angle_rad` | `float[4096]` |
/// | 32808 | `range_m` | `float[4096]` |
/// | 49192 | `intensity` | `uint16_t[4096]` |
#[derive(Debug, Clone, ZeroCopySend)]
#[type_name("kestrel.LidarScan.v1")]
#[repr(C)]
pub struct LidarScan {
    /// Host `CLOCK_MONOTONIC` time of the first point, ns.
    pub stamp_ns: u64,
    /// The sensor's own clock at the first point, ns; 0 when the sensor has none.
    pub device_stamp_ns: u64,
    /// Counts up by one per revolution from this publisher.
    pub seq: u64,
    /// Time from the first point to the last, ns.
    pub duration_ns: u64,
    /// Number of valid entries in the arrays below.
    pub point_count: u32,
    /// A bit set of the `FLAG_*` constants.
    pub flags: u32,
    /// Time of each point after `stamp_ns`, ns.
    pub time_offset_ns: [u32; LIDAR_SCAN_CAPACITY],
    /// Direction of each point in the LiDAR frame, rad, counter-clockwise from +x.
    pub angle_rad: [f32; LIDAR_SCAN_CAPACITY],
    /// Range of each point, m; 0 means no return (out of range, glass, dark surface).
    pub range_m: [f32; LIDAR_SCAN_CAPACITY],
    /// Raw return strength of each point in the sensor's own scale, 0 when it gives none.
    pub intensity: [u16; LIDAR_SCAN_CAPACITY],
}
assert_layout!(LidarScan, size = 57_384, align = 8);
crate::layout!(LidarScan { stamp_ns, device_stamp_ns, seq, duration_ns, point_count, flags, time_offset_ns, angle_rad, range_m, intensity }
packing: crate::Packing {
    header_len: core::mem::offset_of!(LidarScan, time_offset_ns),
    count_offset: core::mem::offset_of!(LidarScan, point_count),
    capacity: LIDAR_SCAN_CAPACITY,
    // time_offset_ns, angle_rad, range_m, intensity.
    arrays: <LidarScan as crate::Payload>::FIELDS.split_at(6).1,
});

impl crate::SamplePayload for LidarScan {
    type Owned = Box<LidarScan>;

    fn to_owned_sample(&self) -> Box<LidarScan> {
        let mut scan = LidarScan::boxed();
        scan.copy_from(self);
        scan
    }

    fn zeroed() -> Box<LidarScan> {
        LidarScan::boxed()
    }

    fn write_into<'a>(&self, slot: &'a mut MaybeUninit<Self>) -> &'a mut Self {
        let scan = LidarScan::init_in(slot);
        scan.copy_from(self);
        scan
    }
}

/// Header and the first `point_count` points equal (floats bit for bit); the unused tail
/// is not part of a scan.
impl PartialEq for LidarScan {
    fn eq(&self, other: &Self) -> bool {
        let n = self.len();
        self.stamp_ns == other.stamp_ns
            && self.device_stamp_ns == other.device_stamp_ns
            && self.seq == other.seq
            && self.duration_ns == other.duration_ns
            && self.point_count == other.point_count
            && self.flags == other.flags
            && self.time_offset_ns[..n] == other.time_offset_ns[..n]
            && self.angle_rad[..n].iter().map(|x| x.to_bits()).eq(other.angle_rad[..n].iter().map(|x| x.to_bits()))
            && self.range_m[..n].iter().map(|x| x.to_bits()).eq(other.range_m[..n].iter().map(|x| x.to_bits()))
            && self.intensity[..n] == other.intensity[..n]
    }
}

impl LidarScan {
    /// `intensity` holds the sensor's return strength.
    pub const FLAG_INTENSITY_VALID: u32 = 1 << 0;
    /// The revolution was cut short (a resynchronisation or more points than the capacity).
    pub const FLAG_INCOMPLETE: u32 = 1 << 1;

    /// Initialises a scan in place (shared-memory samples are too large to build on the
    /// stack and copy): every field zero, no points.
    pub fn init_in(slot: &mut MaybeUninit<Self>) -> &mut Self {
        // SAFETY: every field is an integer or float, for which all-zero bytes are a valid
        // value, so the zeroed memory is a valid `LidarScan`.
        unsafe {
            slot.as_mut_ptr().write_bytes(0, 1);
            slot.assume_init_mut()
        }
    }

    /// An empty scan on the heap.
    pub fn boxed() -> Box<Self> {
        let mut slot = Box::<Self>::new_uninit();
        Self::init_in(&mut slot);
        // SAFETY: init_in initialised every byte.
        unsafe { slot.assume_init() }
    }

    /// Removes all points and resets the header, keeping the allocation.
    pub fn clear(&mut self) {
        self.stamp_ns = 0;
        self.device_stamp_ns = 0;
        self.seq = 0;
        self.duration_ns = 0;
        self.point_count = 0;
        self.flags = 0;
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        (self.point_count as usize).min(LIDAR_SCAN_CAPACITY)
    }

    /// True when the scan holds no points.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Appends a point; returns false (and marks the scan incomplete) when it is full.
    pub fn push(&mut self, time_offset_ns: u32, angle_rad: f32, range_m: f32, intensity: u16) -> bool {
        let i = self.len();
        if i >= LIDAR_SCAN_CAPACITY {
            self.flags |= Self::FLAG_INCOMPLETE;
            return false;
        }
        self.time_offset_ns[i] = time_offset_ns;
        self.angle_rad[i] = angle_rad;
        self.range_m[i] = range_m;
        self.intensity[i] = intensity;
        self.point_count = i as u32 + 1;
        true
    }

    /// Copies header and points from `other` without touching the unused tail.
    pub fn copy_from(&mut self, other: &LidarScan) {
        let n = other.len();
        self.stamp_ns = other.stamp_ns;
        self.device_stamp_ns = other.device_stamp_ns;
        self.seq = other.seq;
        self.duration_ns = other.duration_ns;
        self.point_count = n as u32;
        self.flags = other.flags;
        self.time_offset_ns[..n].copy_from_slice(&other.time_offset_ns[..n]);
        self.angle_rad[..n].copy_from_slice(&other.angle_rad[..n]);
        self.range_m[..n].copy_from_slice(&other.range_m[..n]);
        self.intensity[..n].copy_from_slice(&other.intensity[..n]);
    }

    /// The points with a return: `(time_offset_ns, angle_rad, range_m, intensity)`.
    pub fn returns(&self) -> impl Iterator<Item = (u32, f32, f32, u16)> + '_ {
        let n = self.len();
        (0..n)
            .filter(|&i| self.range_m[i] > 0.0)
            .map(|i| (self.time_offset_ns[i], self.angle_rad[i], self.range_m[i], self.intensity[i]))
    }

    /// Host time of point `i`, ns.
    pub fn point_stamp_ns(&self, i: usize) -> u64 {
        self.stamp_ns + u64::from(self.time_offset_ns[i])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::offset_of;

    #[test]
    fn layout_matches_the_documented_table() {
        assert_eq!(offset_of!(LidarScan, duration_ns), 24);
        assert_eq!(offset_of!(LidarScan, point_count), 32);
        assert_eq!(offset_of!(LidarScan, flags), 36);
        assert_eq!(offset_of!(LidarScan, time_offset_ns), 40);
        assert_eq!(offset_of!(LidarScan, angle_rad), 16_424);
        assert_eq!(offset_of!(LidarScan, range_m), 32_808);
        assert_eq!(offset_of!(LidarScan, intensity), 49_192);
    }

    #[test]
    fn push_stops_at_capacity_and_marks_incomplete() {
        let mut scan = LidarScan::boxed();
        for i in 0..LIDAR_SCAN_CAPACITY {
            assert!(scan.push(i as u32, 0.0, 1.0, 0));
        }
        assert!(!scan.push(0, 0.0, 1.0, 0));
        assert_eq!(scan.len(), LIDAR_SCAN_CAPACITY);
        assert!(scan.flags & LidarScan::FLAG_INCOMPLETE != 0);
    }

    #[test]
    fn returns_skips_points_without_range() {
        let mut scan = LidarScan::boxed();
        scan.push(0, 0.0, 0.0, 0);
        scan.push(10, 0.1, 2.5, 7);
        let r: Vec<_> = scan.returns().collect();
        assert_eq!(r, vec![(10, 0.1, 2.5, 7)]);
    }

    #[test]
    fn copy_from_takes_header_and_points() {
        let mut a = LidarScan::boxed();
        a.seq = 9;
        a.stamp_ns = 100;
        a.push(5, 1.0, 2.0, 3);
        let mut b = LidarScan::boxed();
        b.copy_from(&a);
        assert_eq!(b.seq, 9);
        assert_eq!(b.point_stamp_ns(0), 105);
        assert_eq!(b.len(), 1);
    }
}
