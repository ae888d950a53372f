//! Phidgets Spatial 1044 (PhidgetSpatial Precision 3/3/3) USB HID reports to samples.
//!
//! The firmware version (from the USB `bcdDevice`, see [`firmware_version`]) selects the
//! report layout:
//!
//! **4xx** — byte 0 sample count (0–2), byte 1 flags, bytes 2–3 a big-endian 16-bit
//! millisecond counter stamping the newest sample, then per sample 18 bytes of nine
//! big-endian int16: accelerometer x y z, gyro x y z, magnetometer x y z. For sample `i`
//! the flag bits `0x02 >> i`, `0x08 >> i`, `0x20 >> i` say the accelerometer is the
//! digital one (raw / 1024 g; else analog, raw / 13107.2 g), the gyro is the digital one
//! (raw · 0.07 °/s; else analog, z raw / 74.51 and x, y raw / 49.65 °/s), and the
//! magnetometer reading is valid (raw · 0.00303 G).
//!
//! **5xx** — one sample per report: byte 0 flags, bytes 1–4 a little-endian 32-bit
//! millisecond counter, then little-endian f32: acceleration x y z (g) at 5, angular rate
//! (°/s) at 17, magnetic field (G) at 29.
//!
//! Factory scaling only, as everywhere in kestrel; axes are the board's.

use kestrel_types::{ImuFlags, ImuSample};

use crate::stats::ParseStats;

/// Phidgets' USB vendor id.
pub const VENDOR_ID: u16 = 0x06C2;
/// The Spatial 1044's product id.
pub const PRODUCT_ID: u16 = 0x0033;
/// The interrupt IN endpoint the reports arrive on.
pub const ENDPOINT_IN: u8 = 0x81;
/// Standard gravity, m/s² per g.
pub const G0: f64 = 9.80665;
/// µT per gauss.
pub const UT_PER_GAUSS: f64 = 100.0;

/// The two report layouts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Firmware {
    /// 4xx: int16 samples, up to two per report.
    V4,
    /// 5xx: float samples, one per report.
    V5,
}

/// Phidgets' firmware version number from `bcdDevice`, as libphidget computes it: below
/// 0x100 the value is the major version (0x04 → 400), else high byte · 100 + low byte
/// (0x0402 → 402, 0x050A → 510).
pub fn firmware_version(bcd_device: u16) -> u32 {
    if bcd_device < 0x100 {
        u32::from(bcd_device) * 100
    } else {
        u32::from(bcd_device >> 8) * 100 + u32::from(bcd_device & 0xFF)
    }
}

impl Firmware {
    /// The layout of firmware `version` (e.g. 402, 510); `None` for one this driver does
    /// not know.
    pub fn from_version(version: u32) -> Option<Self> {
        match version {
            400..=499 => Some(Self::V4),
            500..=599 => Some(Self::V5),
            _ => None,
        }
    }
}

/// A report that cannot be decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ReportError {
    /// Shorter than its layout needs.
    #[error("report of {len} bytes is too short for its layout ({need} needed)")]
    TooShort {
        /// Bytes received.
        len: usize,
        /// Bytes the report needs.
        need: usize,
    },
    /// A 4xx report claiming more samples than fit.
    #[error("report claims {count} samples, at most 2 fit")]
    BadCount {
        /// The sample count the report gave.
        count: u8,
    },
    /// A 5xx report whose acceleration or angular rate is NaN or infinite.
    #[error("report holds a non-finite acceleration or angular rate")]
    NotFinite,
}

fn be16(b: &[u8], i: usize) -> i16 {
    i16::from_be_bytes([b[i], b[i + 1]])
}

fn le_f32(b: &[u8], i: usize) -> f64 {
    f64::from(f32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]))
}

/// Report decoder: keeps the device clock across reports and counts.
#[derive(Debug, Clone)]
pub struct PhidgetsDecoder {
    firmware: Firmware,
    sample_period_ns: u64,
    last_ms: Option<u64>,
    epoch_ms: u64,
    stats: ParseStats,
}

impl PhidgetsDecoder {
    /// A decoder for `firmware` whose raw samples are `sample_period_ns` apart (4 ms).
    pub fn new(firmware: Firmware, sample_period_ns: u64) -> Self {
        Self { firmware, sample_period_ns, last_ms: None, epoch_ms: 0, stats: ParseStats::default() }
    }

    /// The layout this decoder reads.
    pub fn firmware(&self) -> Firmware {
        self.firmware
    }

    /// Report counters (`frames_ok` counts reports with data, `frames_other` empty ones).
    pub fn stats(&self) -> ParseStats {
        self.stats
    }

    fn unwrap_ms(&mut self, raw: u64, modulus: u64) -> u64 {
        if self.last_ms.is_some_and(|last| raw < last) {
            self.epoch_ms += modulus;
        }
        self.last_ms = Some(raw);
        self.epoch_ms + raw
    }

    /// Decodes one report read at host time `t_ns`; samples go to `out`, oldest first.
    pub fn decode(&mut self, report: &[u8], t_ns: u64, out: &mut dyn FnMut(&ImuSample)) -> Result<usize, ReportError> {
        let result = match self.firmware {
            Firmware::V4 => self.decode_v4(report, t_ns, out),
            Firmware::V5 => self.decode_v5(report, t_ns, out),
        };
        match result {
            Ok(0) => self.stats.frames_other += 1,
            Ok(_) => self.stats.frames_ok += 1,
            Err(_) => self.stats.malformed += 1,
        }
        result
    }

    fn decode_v4(&mut self, r: &[u8], t_ns: u64, out: &mut dyn FnMut(&ImuSample)) -> Result<usize, ReportError> {
        if r.len() < 4 {
            return Err(ReportError::TooShort { len: r.len(), need: 4 });
        }
        let count = r[0];
        if count > 2 {
            return Err(ReportError::BadCount { count });
        }
        let need = 4 + 18 * usize::from(count);
        if r.len() < need {
            return Err(ReportError::TooShort { len: r.len(), need });
        }
        if count == 0 {
            return Ok(0);
        }
        let flags = r[1];
        let newest_ms = self.unwrap_ms(u64::from(be16(r, 2) as u16), 1 << 16);
        for i in 0..usize::from(count) {
            let at = 4 + 18 * i;
            let raw: [i16; 9] = core::array::from_fn(|k| be16(r, at + 2 * k));
            let accel_lsb_per_g = if flags & (0x02 >> i) != 0 { 1024.0 } else { 13107.2 };
            let digital_gyro = flags & (0x08 >> i) != 0;
            let mag_valid = flags & (0x20 >> i) != 0;
            let accel = core::array::from_fn(|k| f64::from(raw[k]) / accel_lsb_per_g * G0);
            let gyro = core::array::from_fn(|k| {
                let dps = if digital_gyro {
                    f64::from(raw[3 + k]) * 0.07
                } else if k == 2 {
                    f64::from(raw[3 + k]) / 74.51
                } else {
                    f64::from(raw[3 + k]) / 49.65
                };
                dps.to_radians()
            });
            let age_ns = (usize::from(count) - 1 - i) as u64 * self.sample_period_ns;
            let mut s = ImuSample::new(t_ns.saturating_sub(age_ns), 0, gyro, accel);
            s.device_stamp_ns = (newest_ms * 1_000_000).saturating_sub(age_ns);
            s.flags |= ImuFlags::DEVICE_STAMP_VALID;
            let sat = |w: &[i16]| w.iter().any(|&v| v == i16::MAX || v == i16::MIN);
            if sat(&raw[0..3]) {
                s.flags |= ImuFlags::ACCEL_SATURATED;
            }
            if sat(&raw[3..6]) {
                s.flags |= ImuFlags::GYRO_SATURATED;
            }
            if mag_valid {
                s.mag_ut = core::array::from_fn(|k| f64::from(raw[6 + k]) * 0.00303 * UT_PER_GAUSS);
                s.flags |= ImuFlags::MAG_VALID;
                if sat(&raw[6..9]) {
                    s.flags |= ImuFlags::MAG_SATURATED;
                }
            }
            out(&s);
        }
        Ok(usize::from(count))
    }

    fn decode_v5(&mut self, r: &[u8], t_ns: u64, out: &mut dyn FnMut(&ImuSample)) -> Result<usize, ReportError> {
        if r.len() < 41 {
            return Err(ReportError::TooShort { len: r.len(), need: 41 });
        }
        let raw_ms = u64::from(u32::from_le_bytes([r[1], r[2], r[3], r[4]]));
        let ms = self.unwrap_ms(raw_ms, 1 << 32);
        let accel = core::array::from_fn(|k| le_f32(r, 5 + 4 * k) * G0);
        let gyro = core::array::from_fn(|k| le_f32(r, 17 + 4 * k).to_radians());
        let mag: [f64; 3] = core::array::from_fn(|k| le_f32(r, 29 + 4 * k) * UT_PER_GAUSS);
        let mut s = ImuSample::new(t_ns, 0, gyro, accel);
        s.device_stamp_ns = ms * 1_000_000;
        s.flags |= ImuFlags::DEVICE_STAMP_VALID;
        if mag.iter().all(|m| m.is_finite()) {
            s.mag_ut = mag;
            s.flags |= ImuFlags::MAG_VALID;
        }
        if !(s.accel_m_s2.iter().chain(s.gyro_rad_s.iter()).all(|v| v.is_finite())) {
            return Err(ReportError::NotFinite);
        }
        out(&s);
        Ok(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn firmware_version_follows_libphidget() {
        assert_eq!(firmware_version(0x04), 400);
        assert_eq!(firmware_version(0x0402), 402);
        assert_eq!(firmware_version(0x050A), 510);
        assert_eq!(Firmware::from_version(402), Some(Firmware::V4));
        assert_eq!(Firmware::from_version(510), Some(Firmware::V5));
        assert_eq!(Firmware::from_version(300), None);
    }
}
