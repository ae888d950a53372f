//! YDLIDAR X2/X4 family (and the intensity models' 3-byte samples): packets to revolutions.
//!
//! The device only transmits. After power-up it sends the 7-byte header
//! `A5 5A 05 00 00 40 81`, then packets:
//!
//! | bytes | field |
//! | --- | --- |
//! | 0–1 | `AA 55` |
//! | 2 | CT: bit 0 set on the first packet of a revolution (the "zero packet", LSN 1) |
//! | 3 | LSN, samples in the packet |
//! | 4–5 | FSA, first sample angle, LE: bit 0 a check bit (1), angle = (FSA >> 1) / 64 ° |
//! | 6–7 | LSA, last sample angle, same encoding |
//! | 8–9 | CS: XOR of all 16-bit LE words of the packet except CS itself |
//! | 10… | LSN samples: 2 bytes, distance = word / 4 mm; or 3 bytes (intensity byte, then the distance word, whose low 2 bits are interference flags: distance = word >> 2 mm); in the checksum the intensity byte is a word of its own |
//!
//! Angles are interpolated from FSA to LSA (an LSA below FSA wraps through 360°). The
//! triangulation models (X2, X4, G4, S2, …) see a point at d > 0 mm at an angle corrected
//! by `atan(21.8 · (155.3 − d) / (155.3 · d))` degrees (the laser sits beside the lens);
//! time-of-flight models (T-mini) need no correction. The sensor turns clockwise and its
//! angles grow clockwise; the scan's angles are converted to counter-clockwise about +z
//! ([`Rotation`]), 0° of the sensor staying +x of the LiDAR frame.

use kestrel_types::LidarScan;
use serde::Deserialize;

use crate::arrival::ArrivalClock;
use crate::deframe::{Deframer, Examine, Verdict};
use crate::revolution::{RevolutionAssembler, Rotation};
use crate::stats::ParseStats;

/// The start-up header the device sends once at power-up.
pub const START_HEADER: [u8; 7] = [0xA5, 0x5A, 0x05, 0x00, 0x00, 0x40, 0x81];
/// Bytes before the samples.
pub const PACKET_HEADER_LEN: usize = 10;

/// How a sample is encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(try_from = "u8")]
pub enum SampleFormat {
    /// 2 bytes: the distance word (X2, X4 and other models without intensity).
    #[default]
    Distance,
    /// 3 bytes: intensity, then the distance word (S2/S4B/G4/T-mini with intensity).
    IntensityDistance,
}

impl TryFrom<u8> for SampleFormat {
    type Error = String;
    fn try_from(bytes: u8) -> Result<Self, Self::Error> {
        match bytes {
            2 => Ok(Self::Distance),
            3 => Ok(Self::IntensityDistance),
            n => Err(format!("sample_bytes must be 2 or 3, got {n}")),
        }
    }
}

impl SampleFormat {
    /// Bytes per sample.
    pub fn bytes(self) -> usize {
        match self {
            Self::Distance => 2,
            Self::IntensityDistance => 3,
        }
    }
}

/// How to read a YDLIDAR model; the defaults are the X2's.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct YdlidarConfig {
    /// `sample_bytes`: 2 (X2, X4) or 3 (models with an intensity byte).
    #[serde(rename = "sample_bytes")]
    pub format: SampleFormat,
    /// Apply the triangulation angle correction (X2/X4/G4/S2: true; T-mini TOF: false).
    pub angle_correction: bool,
    /// Samples per second the model measures (X2 3000, X4 5000, T-mini Pro 4000): spaces
    /// the points of a packet in time.
    pub sample_rate_hz: f64,
    /// Direction the angles grow.
    pub rotation: Rotation,
}

impl Default for YdlidarConfig {
    fn default() -> Self {
        Self {
            format: SampleFormat::Distance,
            angle_correction: true,
            sample_rate_hz: 3000.0,
            rotation: Rotation::Clockwise,
        }
    }
}

/// The triangulation correction of a point at `d_mm`, degrees; 0 for no return.
pub fn angle_correction_deg(d_mm: f64) -> f64 {
    if d_mm > 0.0 { (21.8 * (155.3 - d_mm) / (155.3 * d_mm)).atan().to_degrees() } else { 0.0 }
}

/// Angle in degrees of an FSA/LSA field.
pub fn field_angle_deg(field: u16) -> f64 {
    f64::from(field >> 1) / 64.0
}

fn le16(b: &[u8], i: usize) -> u16 {
    u16::from_le_bytes([b[i], b[i + 1]])
}

/// The checksum of a whole packet (CS field excluded).
pub fn checksum(packet: &[u8], format: SampleFormat) -> u16 {
    let mut cs = le16(packet, 0) ^ le16(packet, 2) ^ le16(packet, 4) ^ le16(packet, 6);
    let mut i = PACKET_HEADER_LEN;
    while i + format.bytes() <= packet.len() {
        match format {
            SampleFormat::Distance => cs ^= le16(packet, i),
            SampleFormat::IntensityDistance => cs ^= u16::from(packet[i]) ^ le16(packet, i + 1),
        }
        i += format.bytes();
    }
    cs
}

/// Recognises the start-up header and packets at the start of `buf`.
pub fn examine(buf: &[u8], format: SampleFormat) -> Examine {
    if buf[0] == START_HEADER[0] {
        let n = buf.len().min(START_HEADER.len());
        return if buf[..n] != START_HEADER[..n] {
            Examine::NotAFrame
        } else if n < START_HEADER.len() {
            Examine::NeedMore
        } else {
            Examine::Frame(START_HEADER.len())
        };
    }
    if buf[0] != 0xAA {
        return Examine::NotAFrame;
    }
    if buf.len() < 2 {
        return Examine::NeedMore;
    }
    if buf[1] != 0x55 {
        return Examine::NotAFrame;
    }
    if buf.len() < PACKET_HEADER_LEN {
        return Examine::NeedMore;
    }
    let lsn = usize::from(buf[3]);
    // The check bits are always set; a header without them is no packet.
    if lsn == 0 || buf[4] & 1 == 0 || buf[6] & 1 == 0 {
        return Examine::NotAFrame;
    }
    let len = PACKET_HEADER_LEN + lsn * format.bytes();
    if buf.len() < len {
        return Examine::NeedMore;
    }
    if checksum(&buf[..len], format) == le16(buf, 8) { Examine::Frame(len) } else { Examine::BadChecksum }
}

/// Largest packet: 255 samples of 3 bytes.
const MAX_PACKET: usize = PACKET_HEADER_LEN + 255 * 3;

/// Streaming YDLIDAR decoder: bytes in, revolutions out.
#[derive(Debug)]
pub struct YdlidarDecoder {
    deframer: Deframer,
    config: YdlidarConfig,
    revolution: RevolutionAssembler,
    sample_period_ns: f64,
}

impl YdlidarDecoder {
    /// A decoder stamping with `clock`.
    pub fn new(config: YdlidarConfig, clock: ArrivalClock) -> Self {
        let sample_period_ns = if config.sample_rate_hz > 0.0 { 1e9 / config.sample_rate_hz } else { 0.0 };
        Self {
            deframer: Deframer::new(4 * MAX_PACKET, clock),
            config,
            revolution: RevolutionAssembler::new(config.rotation, config.format == SampleFormat::IntensityDistance),
            sample_period_ns,
        }
    }

    /// Packet counters.
    pub fn stats(&self) -> ParseStats {
        *self.deframer.stats()
    }

    /// Revolutions handed out, and how many of them incomplete.
    pub fn revolutions(&self) -> (u64, u64) {
        (self.revolution.revolutions(), self.revolution.incomplete())
    }

    /// Feeds bytes read at host time `t_ns`; completed revolutions go to `out`.
    pub fn push(&mut self, bytes: &[u8], t_ns: u64, out: &mut dyn FnMut(&LidarScan)) {
        let format = self.config.format;
        let Self { deframer, config, revolution, sample_period_ns } = self;
        deframer.push(
            bytes,
            t_ns,
            |b| examine(b, format),
            |packet, info| {
                if packet[0] == START_HEADER[0] {
                    return Verdict::Other;
                }
                if info.after_fault {
                    revolution.mark_incomplete();
                }
                decode_packet(packet, info.t_ns, config, *sample_period_ns, revolution, out);
                Verdict::Used
            },
        );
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

fn decode_packet(
    packet: &[u8],
    t_first: u64,
    config: &YdlidarConfig,
    sample_period_ns: f64,
    revolution: &mut RevolutionAssembler,
    out: &mut dyn FnMut(&LidarScan),
) {
    let format = config.format;
    let lsn = usize::from(packet[3]);
    if packet[2] & 1 == 1 {
        revolution.start_revolution(out);
    }
    let fsa = field_angle_deg(le16(packet, 4));
    let lsa = field_angle_deg(le16(packet, 6));
    let mut span = lsa - fsa;
    if span < 0.0 {
        span += 360.0;
    }
    let step = if lsn > 1 { span / (lsn - 1) as f64 } else { 0.0 };
    for i in 0..lsn {
        let at = PACKET_HEADER_LEN + i * format.bytes();
        let (intensity, d_mm) = match format {
            SampleFormat::Distance => (0u16, f64::from(le16(packet, at)) / 4.0),
            SampleFormat::IntensityDistance => (u16::from(packet[at]), f64::from(le16(packet, at + 1) >> 2)),
        };
        let mut angle = fsa + step * i as f64;
        if config.angle_correction {
            angle += angle_correction_deg(d_mm);
        }
        // The packet is sent right after its last sample: earlier samples are older.
        let age_ns = ((lsn - 1 - i) as f64 * sample_period_ns) as u64;
        revolution.push(t_first.saturating_sub(age_ns), angle, (d_mm / 1000.0) as f32, intensity, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn correction_vanishes_at_the_baseline_distance_and_grows_near() {
        assert_eq!(angle_correction_deg(0.0), 0.0);
        assert!(angle_correction_deg(155.3).abs() < 1e-12);
        // Near objects are seen at a larger angle, far ones approach −atan(21.8/155.3).
        assert!(angle_correction_deg(50.0) > 10.0);
        let far = angle_correction_deg(8000.0);
        assert!((far + (21.8f64 / 155.3).atan().to_degrees()).abs() < 0.2, "{far}");
    }

    #[test]
    fn sample_bytes_parse_from_the_config_number() {
        assert_eq!(SampleFormat::try_from(3), Ok(SampleFormat::IntensityDistance));
        assert!(SampleFormat::try_from(4).is_err());
    }
}
