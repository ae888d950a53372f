//! LDROBOT LD06 / LD19 (230400 baud): 47-byte frames to revolutions.
//!
//! | bytes | field |
//! | --- | --- |
//! | 0 | `54` header |
//! | 1 | `2C` version 1, 12 points |
//! | 2–3 | rotation speed, °/s, LE |
//! | 4–5 | start angle, 0.01°, LE |
//! | 6–41 | 12 × (distance mm LE u16, intensity u8) |
//! | 42–43 | end angle, 0.01°, LE |
//! | 44–45 | timestamp, ms, LE, wraps at 30 000 |
//! | 46 | CRC-8 (poly 0x4D, init 0, MSB first) over bytes 0–45 |
//!
//! The sensor turns clockwise with its angles growing clockwise (converted, see
//! [`Rotation`]); it has no start-of-revolution mark, so a revolution ends where the angle
//! wraps through 0°.

use kestrel_types::LidarScan;
use serde::Deserialize;

use crate::arrival::ArrivalClock;
use crate::deframe::{Deframer, Examine, Verdict};
use crate::revolution::{RevolutionAssembler, Rotation};
use crate::stats::ParseStats;

/// Bytes of a frame.
pub const FRAME_LEN: usize = 47;
/// Points per frame.
pub const POINTS: usize = 12;
/// The device's millisecond counter wraps here.
pub const TIMESTAMP_WRAP_MS: u64 = 30_000;

/// CRC-8 with polynomial 0x4D, initial value 0, no reflection, no final XOR.
pub fn crc8(bytes: &[u8]) -> u8 {
    const TABLE: [u8; 256] = {
        let mut t = [0u8; 256];
        let mut i = 0;
        while i < 256 {
            let mut c = i as u8;
            let mut k = 0;
            while k < 8 {
                c = if c & 0x80 != 0 { (c << 1) ^ 0x4D } else { c << 1 };
                k += 1;
            }
            t[i] = c;
            i += 1;
        }
        t
    };
    bytes.iter().fold(0u8, |crc, &b| TABLE[usize::from(crc ^ b)])
}

/// Recognises a frame at the start of `buf`.
pub fn examine(buf: &[u8]) -> Examine {
    if buf[0] != 0x54 {
        return Examine::NotAFrame;
    }
    if buf.len() < 2 {
        return Examine::NeedMore;
    }
    if buf[1] != 0x2C {
        return Examine::NotAFrame;
    }
    if buf.len() < FRAME_LEN {
        return Examine::NeedMore;
    }
    if crc8(&buf[..FRAME_LEN - 1]) == buf[FRAME_LEN - 1] { Examine::Frame(FRAME_LEN) } else { Examine::BadChecksum }
}

/// How to read an LD06/LD19.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ld06Config {
    /// Points per second (LD06 and LD19: 4500): spaces a frame's points in time.
    pub sample_rate_hz: f64,
    /// Direction the angles grow.
    pub rotation: Rotation,
}

impl Default for Ld06Config {
    fn default() -> Self {
        Self { sample_rate_hz: 4500.0, rotation: Rotation::Clockwise }
    }
}

fn le16(b: &[u8], i: usize) -> u16 {
    u16::from_le_bytes([b[i], b[i + 1]])
}

/// Streaming LD06/LD19 decoder: bytes in, revolutions out.
#[derive(Debug)]
pub struct Ld06Decoder {
    deframer: Deframer,
    revolution: RevolutionAssembler,
    sample_period_ns: f64,
    device_clock: WrappingMs,
    /// Rotation speed of the last frame, °/s.
    speed_deg_s: u16,
}

impl Ld06Decoder {
    /// A decoder stamping with `clock`.
    pub fn new(config: Ld06Config, clock: ArrivalClock) -> Self {
        let sample_period_ns = if config.sample_rate_hz > 0.0 { 1e9 / config.sample_rate_hz } else { 0.0 };
        Self {
            deframer: Deframer::new(16 * FRAME_LEN, clock),
            revolution: RevolutionAssembler::new(config.rotation, true),
            sample_period_ns,
            device_clock: WrappingMs::new(TIMESTAMP_WRAP_MS),
            speed_deg_s: 0,
        }
    }

    /// Frame counters.
    pub fn stats(&self) -> ParseStats {
        *self.deframer.stats()
    }

    /// Revolutions handed out, and how many of them incomplete.
    pub fn revolutions(&self) -> (u64, u64) {
        (self.revolution.revolutions(), self.revolution.incomplete())
    }

    /// The rotation speed the sensor reported last, °/s.
    pub fn speed_deg_s(&self) -> u16 {
        self.speed_deg_s
    }

    /// Feeds bytes read at host time `t_ns`; completed revolutions go to `out`.
    pub fn push(&mut self, bytes: &[u8], t_ns: u64, out: &mut dyn FnMut(&LidarScan)) {
        let Self { deframer, revolution, sample_period_ns, device_clock, speed_deg_s } = self;
        deframer.push(bytes, t_ns, examine, |frame, info| {
            if info.after_fault {
                revolution.mark_incomplete();
            }
            *speed_deg_s = le16(frame, 2);
            let device_ns = device_clock.unwrap(u64::from(le16(frame, 44))) * 1_000_000;
            let start = f64::from(le16(frame, 4)) / 100.0;
            let end = f64::from(le16(frame, 42)) / 100.0;
            let mut span = end - start;
            if span < 0.0 {
                span += 360.0;
            }
            let step = span / (POINTS - 1) as f64;
            for i in 0..POINTS {
                let at = 6 + 3 * i;
                let angle = (start + step * i as f64).rem_euclid(360.0);
                if revolution.last_device_deg().is_some_and(|last| angle < last - 180.0) {
                    revolution.start_revolution(out);
                }
                // Timestamp and the frame's sending follow its last point.
                let age = ((POINTS - 1 - i) as f64 * *sample_period_ns) as u64;
                let point_device_ns = device_ns.saturating_sub(age);
                revolution.set_device_stamp(point_device_ns.max(1));
                let range_m = f32::from(le16(frame, at)) / 1000.0;
                revolution.push(info.t_ns.saturating_sub(age), angle, range_m, u16::from(frame[at + 2]), out);
            }
            Verdict::Used
        });
    }

    /// The link dropped: the partial packet is counted as skipped and the revolution in
    /// progress is handed out now, marked incomplete.
    pub fn link_lost(&mut self, out: &mut dyn FnMut(&LidarScan)) {
        self.deframer.finish();
        self.revolution.flush(out);
    }

    /// The end of a capture: hands out the partial revolution and counts leftover bytes.
    pub fn finish(&mut self, out: &mut dyn FnMut(&LidarScan)) {
        self.deframer.finish();
        self.revolution.flush(out);
    }
}

/// A wrapping millisecond counter unwrapped into a monotonic count.
#[derive(Debug, Clone, Copy)]
pub struct WrappingMs {
    modulus: u64,
    last: Option<u64>,
    epoch: u64,
}

impl WrappingMs {
    /// A counter that wraps at `modulus`.
    pub fn new(modulus: u64) -> Self {
        Self { modulus, last: None, epoch: 0 }
    }

    /// The unwrapped value of the raw reading `raw`: a reading below the previous one
    /// starts a new cycle.
    pub fn unwrap(&mut self, raw: u64) -> u64 {
        let raw = raw % self.modulus;
        if self.last.is_some_and(|last| raw < last) {
            self.epoch += self.modulus;
        }
        self.last = Some(raw);
        self.epoch + raw
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrapping_counter_keeps_counting() {
        let mut c = WrappingMs::new(30_000);
        assert_eq!(c.unwrap(29_990), 29_990);
        assert_eq!(c.unwrap(5), 30_005);
        assert_eq!(c.unwrap(10), 30_010);
    }
}
