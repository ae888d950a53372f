use crate::payload::ZeroCopySend;

use crate::assert_layout;

/// One distance measurement of a single-beam rangefinder (a downward time-of-flight or
/// laser sensor such as the Benewake TFmini or ST VL53L1X: a drone's height above the
/// floor), as the sensor gave it, in its own beam direction. Where the sensor sits and
/// points is configuration (`[estimator.range]`), as for the LiDAR.
///
/// Type name `kestrel.RangeSample.v1`, 40 bytes, alignment 8 (the fields of ROS's
/// `sensor_msgs/Range`):
///
/// | offset | field | C type |
/// | --- | --- | --- |
/// | 0 | `stamp_ns` | `uint64_t` |
/// | 8 | `seq` | `uint64_t` |
/// | 16 | `distance_m` | `float` |
/// | 20 | `strength` | `float` |
/// | 24 | `min_range_m` | `float` |
/// | 28 | `max_range_m` | `float` |
/// | 32 | `field_of_view_rad` | `float` |
/// | 36 | `flags` | `uint32_t` ([`RangeFlags`]) |
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("kestrel.RangeSample.v1")]
#[repr(C)]
pub struct RangeSample {
    /// Host `CLOCK_MONOTONIC` time of the measurement in ns.
    pub stamp_ns: u64,
    /// Counts up by one per sample from this publisher.
    pub seq: u64,
    /// Distance along the beam, m; meaningful only with [`RangeFlags::VALID`].
    pub distance_m: f32,
    /// The sensor's signal strength in its own units, 0 when it reports none.
    pub strength: f32,
    /// The shortest distance the sensor measures, m.
    pub min_range_m: f32,
    /// The longest distance the sensor measures, m.
    pub max_range_m: f32,
    /// The beam's full cone angle, rad.
    pub field_of_view_rad: f32,
    /// A bit set of [`RangeFlags`].
    pub flags: u32,
}
assert_layout!(RangeSample, size = 40, align = 8);
crate::layout!(RangeSample { stamp_ns, seq, distance_m, strength, min_range_m, max_range_m, field_of_view_rad, flags });
crate::payload::copy_sample!(RangeSample);

/// The bits of [`RangeSample::flags`].
pub struct RangeFlags;

impl RangeFlags {
    /// `distance_m` holds a measurement within the sensor's range.
    pub const VALID: u32 = 1 << 0;
}

impl RangeSample {
    /// A valid measurement of `distance_m` by a sensor of range `min_m..=max_m`.
    pub fn new(stamp_ns: u64, seq: u64, distance_m: f32, min_m: f32, max_m: f32) -> Self {
        Self {
            stamp_ns,
            seq,
            distance_m,
            strength: 0.0,
            min_range_m: min_m,
            max_range_m: max_m,
            field_of_view_rad: 0.0,
            flags: RangeFlags::VALID,
        }
    }

    /// True when the sample holds a distance within the sensor's range.
    pub fn is_valid(&self) -> bool {
        self.flags & RangeFlags::VALID != 0
            && self.distance_m.is_finite()
            && self.distance_m >= self.min_range_m
            && self.distance_m <= self.max_range_m
    }
}
