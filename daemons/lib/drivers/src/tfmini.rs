//! Benewake TFmini, TFmini Plus, TFmini-S and TF-Luna single-beam LiDAR rangefinders (serial,
//! 115200 baud by default): 9-byte frames to distances.
//!
//! | bytes | field |
//! | --- | --- |
//! | 0–1 | `59 59` header |
//! | 2–3 | distance, cm, LE |
//! | 4–5 | signal strength, LE |
//! | 6–7 | chip temperature, LE (TFmini Plus, TFmini-S: °C × 8 + 256 × 8; TFmini: mode) |
//! | 8 | checksum: the low byte of the sum of bytes 0–7 |
//!
//! The data sheets say a distance is unreliable when the strength is below 100 or at
//! 65 535 (overexposure), and the Plus and S then send distance 0 (or 65 535, firmware
//! dependent): such a sample is published without [`RangeFlags::VALID`], as is one outside
//! the configured range. Each frame is stamped with its first byte's arrival (the sensor
//! sends right after it measures, 0.8 ms of a frame at 115 200 baud).

use kestrel_types::{RangeFlags, RangeSample};
use serde::Deserialize;

use crate::arrival::ArrivalClock;
use crate::deframe::{Deframer, Examine, Verdict};
use crate::stats::ParseStats;

/// Bytes of a frame.
pub const FRAME_LEN: usize = 9;
/// Strength below which a distance is unreliable.
pub const MIN_STRENGTH: u16 = 100;

/// The checksum of a frame's first eight bytes.
pub fn checksum(bytes: &[u8]) -> u8 {
    bytes.iter().fold(0u8, |s, &b| s.wrapping_add(b))
}

/// Recognises a frame at the start of `buf`.
pub fn examine(buf: &[u8]) -> Examine {
    if buf[0] != 0x59 {
        return Examine::NotAFrame;
    }
    if buf.len() < 2 {
        return Examine::NeedMore;
    }
    if buf[1] != 0x59 {
        return Examine::NotAFrame;
    }
    if buf.len() < FRAME_LEN {
        return Examine::NeedMore;
    }
    if checksum(&buf[..FRAME_LEN - 1]) == buf[FRAME_LEN - 1] { Examine::Frame(FRAME_LEN) } else { Examine::BadChecksum }
}

/// How to read a TFmini-family sensor.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TfminiConfig {
    /// The shortest distance the sensor measures, m (TFmini Plus 0.1, TF-Luna 0.2).
    pub min_m: f32,
    /// The longest, m (TFmini Plus 12, TF-Luna 8).
    pub max_m: f32,
    /// Full beam angle, rad (TFmini Plus 3.6°, TF-Luna 2°).
    pub field_of_view_rad: f32,
}

impl Default for TfminiConfig {
    fn default() -> Self {
        Self { min_m: 0.1, max_m: 12.0, field_of_view_rad: 3.6f32.to_radians() }
    }
}

/// Streaming TFmini decoder: bytes in, distances out.
#[derive(Debug)]
pub struct TfminiDecoder {
    deframer: Deframer,
    config: TfminiConfig,
}

impl TfminiDecoder {
    /// A decoder stamping with `clock`.
    pub fn new(config: TfminiConfig, clock: ArrivalClock) -> Self {
        Self { deframer: Deframer::new(32 * FRAME_LEN, clock), config }
    }

    /// Frame counters.
    pub fn stats(&self) -> ParseStats {
        *self.deframer.stats()
    }

    /// Feeds bytes read at host time `t_ns`; every frame's distance goes to `out`.
    pub fn push(&mut self, bytes: &[u8], t_ns: u64, out: &mut dyn FnMut(&RangeSample)) {
        let config = self.config;
        self.deframer.push(bytes, t_ns, examine, |frame, info| {
            let cm = u16::from_le_bytes([frame[2], frame[3]]);
            let strength = u16::from_le_bytes([frame[4], frame[5]]);
            let mut sample = RangeSample::new(info.t_ns, 0, f32::from(cm) / 100.0, config.min_m, config.max_m);
            sample.strength = f32::from(strength);
            sample.field_of_view_rad = config.field_of_view_rad;
            let reliable = strength >= MIN_STRENGTH && strength != u16::MAX && cm != 0 && cm != u16::MAX;
            if !(reliable && sample.is_valid()) {
                sample.flags &= !RangeFlags::VALID;
            }
            out(&sample);
            Verdict::Used
        });
    }

    /// The link dropped or the input ended: a partial frame is counted as skipped.
    pub fn finish(&mut self) {
        self.deframer.finish();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encode;

    fn decode(bytes: &[u8]) -> (Vec<RangeSample>, ParseStats) {
        let mut d = TfminiDecoder::new(TfminiConfig::default(), ArrivalClock::for_baud(115_200));
        let mut got = Vec::new();
        d.push(bytes, 1_000_000, &mut |s| got.push(*s));
        d.finish();
        (got, d.stats())
    }

    #[test]
    fn frames_by_the_data_sheet_give_metres_and_strength() {
        // The data sheet's layout: 59 59, 200 cm, strength 1 200, 25 °C (25 × 8 + 2048), sum.
        let frame = [0x59, 0x59, 0xC8, 0x00, 0xB0, 0x04, 0xC8, 0x08, 0x00];
        let mut frame = frame;
        frame[8] = checksum(&frame[..8]);
        assert_eq!(frame[8], 0xFE, "0x2FE's low byte");
        let (got, stats) = decode(&frame);
        assert_eq!(got.len(), 1);
        assert_eq!((got[0].distance_m, got[0].strength, got[0].is_valid()), (2.0, 1200.0, true));
        assert_eq!((got[0].min_range_m, got[0].max_range_m), (0.1, 12.0));
        assert_eq!(stats.frames_ok, 1);
    }

    #[test]
    fn weak_saturated_and_out_of_range_distances_are_published_invalid() {
        let bytes: Vec<u8> = [(150, 50), (150, u16::MAX), (0, 2000), (1300, 2000), (5, 2000), (150, 2000)]
            .iter()
            .flat_map(|&(cm, strength)| encode::tfmini_frame(cm, strength, 2248))
            .collect();
        let (got, _) = decode(&bytes);
        let valid: Vec<bool> = got.iter().map(RangeSample::is_valid).collect();
        assert_eq!(valid, [false, false, false, false, false, true]);
    }

    #[test]
    fn garbage_and_bad_checksums_are_skipped_and_counted() {
        let good = encode::tfmini_frame(123, 500, 2248);
        let mut c = encode::Corrupt::new();
        c.frame(&good).garbage(20, 1, &[0x59]).frame(&good).bad_checksum(&good).frame(&good).truncated(&good, 4);
        let (got, stats) = decode(&c.bytes);
        assert_eq!(got.len(), 3);
        assert!(got.iter().all(|s| (s.distance_m - 1.23).abs() < 1e-6));
        // One resync for the garbage, one past the corrupt frame (retried a byte later), one
        // for the cut frame's bytes left at the end; 20 + 9 + 4 bytes skipped.
        assert_eq!((stats.frames_ok, stats.checksum_errors, stats.resyncs), (3, 1, 3), "{stats:?}");
        assert_eq!(stats.bytes_skipped, 33);
    }
}
