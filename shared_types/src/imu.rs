use crate::payload::ZeroCopySend;

use crate::assert_layout;

/// One IMU measurement, as the sensor gave it: factory scaling to SI units only, no
/// calibration, so a recording can be reprocessed with a new calibration.
///
/// Axes are the sensor's own (the accelerometer frame, which the calibration takes as the
/// body frame). Type name `kestrel.ImuSample.v1`, 112 bytes, alignment 8:
///
/// | offset | field | C type |
/// | --- | --- | --- |
/// | 0 | `stamp_ns` | `uint64_t` |
/// | 8 | `device_stamp_ns` | `uint64_t` |
/// | 16 | `seq` | `uint64_t` |
/// | 24 | `gyro_rad_s` | `double[3]` |
/// | 48 | `accel_m_s2` | `double[3]` |
/// | 72 | `mag_ut` | `double[3]` |
/// | 96 | `temperature_c` | `double` |
/// | 104 | `flags` | `uint32_t` ([`ImuFlags`]) |
/// | 108 | `reserved` | `uint32_t`, 0 |
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("kestrel.ImuSample.v1")]
#[repr(C)]
pub struct ImuSample {
    /// Host `CLOCK_MONOTONIC` time of the measurement in ns, back-dated by the driver for
    /// transport delay where it can be estimated.
    pub stamp_ns: u64,
    /// The sensor's own clock in ns, 0 when the sensor has none.
    pub device_stamp_ns: u64,
    /// Counts up by one per sample from this publisher.
    pub seq: u64,
    /// Angular rate about the sensor's x, y, z axes, rad/s.
    pub gyro_rad_s: [f64; 3],
    /// Specific force along the sensor's x, y, z axes, m/s² (reads `+g` upwards at rest).
    pub accel_m_s2: [f64; 3],
    /// Magnetic field along the sensor's axes, µT; valid only with [`ImuFlags::MAG_VALID`].
    pub mag_ut: [f64; 3],
    /// Sensor temperature, °C; valid only with [`ImuFlags::TEMPERATURE_VALID`].
    pub temperature_c: f64,
    /// Which fields are valid and which saturated: a bit set of [`ImuFlags`].
    pub flags: u32,
    /// Always 0; keeps the layout explicit.
    pub reserved: u32,
}
assert_layout!(ImuSample, size = 112, align = 8);
crate::layout!(ImuSample {
    stamp_ns,
    device_stamp_ns,
    seq,
    gyro_rad_s,
    accel_m_s2,
    mag_ut,
    temperature_c,
    flags,
    reserved
});
crate::payload::copy_sample!(ImuSample);

/// The bits of [`ImuSample::flags`].
pub struct ImuFlags;

impl ImuFlags {
    /// `gyro_rad_s` holds a measurement.
    pub const GYRO_VALID: u32 = 1 << 0;
    /// `accel_m_s2` holds a measurement.
    pub const ACCEL_VALID: u32 = 1 << 1;
    /// `mag_ut` holds a measurement.
    pub const MAG_VALID: u32 = 1 << 2;
    /// `temperature_c` holds a measurement.
    pub const TEMPERATURE_VALID: u32 = 1 << 3;
    /// `device_stamp_ns` comes from the sensor's clock.
    pub const DEVICE_STAMP_VALID: u32 = 1 << 4;
    /// At least one gyro axis is at the end of its range.
    pub const GYRO_SATURATED: u32 = 1 << 8;
    /// At least one accelerometer axis is at the end of its range.
    pub const ACCEL_SATURATED: u32 = 1 << 9;
    /// At least one magnetometer axis is at the end of its range.
    pub const MAG_SATURATED: u32 = 1 << 10;
}

impl ImuSample {
    /// A sample with gyro and accelerometer valid and nothing else.
    pub fn new(stamp_ns: u64, seq: u64, gyro_rad_s: [f64; 3], accel_m_s2: [f64; 3]) -> Self {
        Self {
            stamp_ns,
            device_stamp_ns: 0,
            seq,
            gyro_rad_s,
            accel_m_s2,
            mag_ut: [0.0; 3],
            temperature_c: 0.0,
            flags: ImuFlags::GYRO_VALID | ImuFlags::ACCEL_VALID,
            reserved: 0,
        }
    }

    /// True when every bit of `flag` is set.
    pub fn has(&self, flag: u32) -> bool {
        self.flags & flag == flag
    }

    /// True when gyro or accelerometer saturated: the sample cannot be trusted for
    /// integration.
    pub fn is_saturated(&self) -> bool {
        self.flags & (ImuFlags::GYRO_SATURATED | ImuFlags::ACCEL_SATURATED) != 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::offset_of;

    #[test]
    fn layout_matches_the_documented_table() {
        assert_eq!(offset_of!(ImuSample, stamp_ns), 0);
        assert_eq!(offset_of!(ImuSample, device_stamp_ns), 8);
        assert_eq!(offset_of!(ImuSample, seq), 16);
        assert_eq!(offset_of!(ImuSample, gyro_rad_s), 24);
        assert_eq!(offset_of!(ImuSample, accel_m_s2), 48);
        assert_eq!(offset_of!(ImuSample, mag_ut), 72);
        assert_eq!(offset_of!(ImuSample, temperature_c), 96);
        assert_eq!(offset_of!(ImuSample, flags), 104);
        assert_eq!(offset_of!(ImuSample, reserved), 108);
    }

    #[test]
    fn type_name_is_versioned() {
        use crate::payload::ZeroCopySend;
        // SAFETY: type_name only returns a static string.
        assert_eq!(unsafe { ImuSample::type_name() }, "kestrel.ImuSample.v1");
    }

    #[test]
    fn flags_report_validity_and_saturation() {
        let mut s = ImuSample::new(1, 2, [0.0; 3], [0.0, 0.0, 9.8]);
        assert!(s.has(ImuFlags::GYRO_VALID | ImuFlags::ACCEL_VALID));
        assert!(!s.has(ImuFlags::MAG_VALID));
        assert!(!s.is_saturated());
        s.flags |= ImuFlags::ACCEL_SATURATED;
        assert!(s.is_saturated());
    }
}
