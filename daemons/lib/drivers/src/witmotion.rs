//! WitMotion WT901 family (WT901, WT901C, WT61, HWT901B, JY901): 11-byte `0x55` frames.
//!
//! Each frame is `55 TT d0 … d7 SUM`: a type byte, four little-endian int16 and the 8-bit
//! sum of the ten bytes before it. 0x51 carries acceleration (`raw / 32768 · range` g) and
//! the temperature (`raw / 100` °C), 0x52 angular rate (`raw / 32768 · range` °/s); the
//! sensor sends them one after the other every cycle, and the decoder pairs them into one
//! [`ImuSample`] stamped at the acceleration frame. A frame whose partner is missing (or
//! separated from it by a fault) is still handed out, with only its own fields flagged valid. Other types (time 0x50, angle
//! 0x53, magnetometer 0x54, …) are counted as other frames.

use kestrel_types::{ImuFlags, ImuSample};
use serde::Deserialize;

use crate::arrival::ArrivalClock;
use crate::deframe::{Deframer, Examine, Verdict};
use crate::stats::ParseStats;

/// Bytes of a frame.
pub const FRAME_LEN: usize = 11;
/// Type byte of the acceleration frame.
pub const ACCEL: u8 = 0x51;
/// Type byte of the angular-rate frame.
pub const GYRO: u8 = 0x52;
/// Standard gravity, m/s² per g.
pub const G0: f64 = 9.80665;

/// The full-scale ranges the sensor is set to (factory defaults ±16 g, ±2000 °/s).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WitmotionConfig {
    /// Accelerometer full scale, g.
    pub accel_range_g: f64,
    /// Gyro full scale, °/s.
    pub gyro_range_dps: f64,
}

impl Default for WitmotionConfig {
    fn default() -> Self {
        Self { accel_range_g: 16.0, gyro_range_dps: 2000.0 }
    }
}

/// The 8-bit sum of `bytes`.
pub fn sum(bytes: &[u8]) -> u8 {
    bytes.iter().fold(0u8, |a, &b| a.wrapping_add(b))
}

/// Recognises a frame at the start of `buf` (types 0x50–0x5F).
pub fn examine(buf: &[u8]) -> Examine {
    if buf[0] != 0x55 {
        return Examine::NotAFrame;
    }
    if buf.len() < 2 {
        return Examine::NeedMore;
    }
    if buf[1] & 0xF0 != 0x50 {
        return Examine::NotAFrame;
    }
    if buf.len() < FRAME_LEN {
        return Examine::NeedMore;
    }
    if sum(&buf[..FRAME_LEN - 1]) == buf[FRAME_LEN - 1] { Examine::Frame(FRAME_LEN) } else { Examine::BadChecksum }
}

fn words(frame: &[u8]) -> [i16; 4] {
    core::array::from_fn(|i| i16::from_le_bytes([frame[2 + 2 * i], frame[3 + 2 * i]]))
}

fn saturated(w: &[i16]) -> bool {
    w.iter().any(|&v| v == i16::MAX || v == i16::MIN)
}

/// Streaming WitMotion decoder: bytes in, samples out.
#[derive(Debug)]
pub struct WitmotionDecoder {
    deframer: Deframer,
    config: WitmotionConfig,
    /// An acceleration frame waiting for its angular rate.
    pending: Option<ImuSample>,
}

impl WitmotionDecoder {
    /// A decoder stamping with `clock`.
    pub fn new(config: WitmotionConfig, clock: ArrivalClock) -> Self {
        Self { deframer: Deframer::new(32 * FRAME_LEN, clock), config, pending: None }
    }

    /// Frame counters.
    pub fn stats(&self) -> ParseStats {
        *self.deframer.stats()
    }

    /// Feeds bytes read at host time `t_ns`; samples go to `out`.
    pub fn push(&mut self, bytes: &[u8], t_ns: u64, out: &mut dyn FnMut(&ImuSample)) {
        let Self { deframer, config, pending } = self;
        let accel_scale = config.accel_range_g * G0 / 32768.0;
        let gyro_scale = config.gyro_range_dps.to_radians() / 32768.0;
        deframer.push(bytes, t_ns, examine, |frame, info| {
            let w = words(frame);
            match frame[1] {
                ACCEL => {
                    if let Some(alone) = pending.take() {
                        out(&alone);
                    }
                    let mut s =
                        ImuSample::new(info.t_ns, 0, [0.0; 3], core::array::from_fn(|i| f64::from(w[i]) * accel_scale));
                    s.temperature_c = f64::from(w[3]) / 100.0;
                    s.flags = ImuFlags::ACCEL_VALID | ImuFlags::TEMPERATURE_VALID;
                    if saturated(&w[..3]) {
                        s.flags |= ImuFlags::ACCEL_SATURATED;
                    }
                    *pending = Some(s);
                    Verdict::Used
                }
                GYRO => {
                    // A lost frame between the two: they may be from different cycles.
                    if info.after_fault
                        && let Some(alone) = pending.take()
                    {
                        out(&alone);
                    }
                    let gyro = core::array::from_fn(|i| f64::from(w[i]) * gyro_scale);
                    let mut s = pending.take().unwrap_or_else(|| {
                        let mut s = ImuSample::new(info.t_ns, 0, [0.0; 3], [0.0; 3]);
                        s.flags = 0;
                        s
                    });
                    s.gyro_rad_s = gyro;
                    s.flags |= ImuFlags::GYRO_VALID;
                    if saturated(&w[..3]) {
                        s.flags |= ImuFlags::GYRO_SATURATED;
                    }
                    out(&s);
                    Verdict::Used
                }
                _ => Verdict::Other,
            }
        });
    }

    /// The end of a capture: hands out an unpaired acceleration and counts leftover bytes.
    pub fn finish(&mut self, out: &mut dyn FnMut(&ImuSample)) {
        self.deframer.finish();
        if let Some(s) = self.pending.take() {
            out(&s);
        }
    }
}
