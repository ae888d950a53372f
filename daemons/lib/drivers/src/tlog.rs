//! MAVLink telemetry logs (`.tlog`, what QGroundControl, Mission Planner and MAVProxy write):
//! each record is the host's receive time, 8 bytes big-endian microseconds since the UNIX
//! epoch, then one MAVLink v1 or v2 frame. The IMU samples in the frames are decoded by
//! [`MavlinkImuDecoder`] and stamped with their record's time (the ground station's clock,
//! the only one a telemetry log has for every message).
//!
//! A record is taken when its frame passes the checksum (the `mavlink` crate's dialect) and
//! its time lies in 2000–2100 and within a day of the previous record's; anything else is
//! skipped byte by byte until the next such record, and counted. So a torn or corrupt record
//! costs its own bytes, never the rest of the log.

use kestrel_types::ImuSample;

use crate::arrival::ArrivalClock;
use crate::deframe::Examine;
use crate::mavlink_imu::{MavlinkConfig, MavlinkImuDecoder, examine};
use crate::stats::ParseStats;

/// Bytes of a record's time stamp.
const STAMP: usize = 8;
/// The longest MAVLink frame (v2, 255 bytes of payload, signed).
const MAX_FRAME: usize = 10 + 255 + 2 + 13;
/// Plausible record times, µs since the epoch (2000-01-01 .. 2100-01-01).
const PLAUSIBLE_US: std::ops::Range<u64> = 946_684_800_000_000..4_102_444_800_000_000;
/// Most a record's time may differ from the previous one's, µs.
const MAX_STEP_US: u64 = 86_400_000_000;

/// Counters of a telemetry log.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TlogStats {
    /// Records with a valid frame.
    pub records: u64,
    /// Bytes that belonged to no valid record.
    pub bytes_skipped: u64,
    /// Places where a record's frame began with a plausible time but failed its checksum.
    pub checksum_errors: u64,
    /// Records whose time went back from the previous record's (kept, stamped as written).
    pub stamps_back: u64,
}

/// Streaming `.tlog` decoder: bytes in, stamped IMU samples out.
#[derive(Debug)]
pub struct TlogDecoder {
    imu: MavlinkImuDecoder,
    buf: Vec<u8>,
    stats: TlogStats,
    last_us: Option<u64>,
}

impl TlogDecoder {
    /// A decoder taking the IMU messages `config` selects.
    pub fn new(config: MavlinkConfig) -> Self {
        Self {
            imu: MavlinkImuDecoder::new(config, ArrivalClock::with_byte_ns(0)),
            buf: Vec::with_capacity(4 * (STAMP + MAX_FRAME)),
            stats: TlogStats::default(),
            last_us: None,
        }
    }

    /// The log's counters.
    pub fn stats(&self) -> TlogStats {
        self.stats
    }

    /// The MAVLink decoder's counters (`frames_ok`: frames that gave a sample).
    pub fn frame_stats(&self) -> ParseStats {
        self.imu.stats()
    }

    fn plausible(&self, us: u64) -> bool {
        PLAUSIBLE_US.contains(&us) && self.last_us.is_none_or(|last| us.abs_diff(last) <= MAX_STEP_US)
    }

    /// Feeds the log's next bytes; samples go to `out`.
    pub fn push(&mut self, bytes: &[u8], out: &mut dyn FnMut(&ImuSample)) {
        let mut input = bytes;
        while !input.is_empty() {
            let room = self.buf.capacity() - self.buf.len();
            let (now, rest) = input.split_at(room.min(input.len()));
            self.buf.extend_from_slice(now);
            input = rest;
            self.drain(false, out);
        }
    }

    /// The end of the log: what is left is counted as skipped.
    pub fn finish(&mut self, out: &mut dyn FnMut(&ImuSample)) {
        self.drain(true, out);
        self.stats.bytes_skipped += self.buf.len() as u64;
        self.buf.clear();
        self.imu.finish();
    }

    /// Takes every complete record at the front of the buffer.
    fn drain(&mut self, at_end: bool, out: &mut dyn FnMut(&ImuSample)) {
        let mut pos = 0;
        while self.buf.len() - pos > STAMP {
            let at = &self.buf[pos..];
            let us = u64::from_be_bytes(at[..STAMP].try_into().expect("8 bytes"));
            let verdict = if self.plausible(us) { examine(&at[STAMP..]) } else { Examine::NotAFrame };
            match verdict {
                Examine::Frame(n) => {
                    if self.last_us.is_some_and(|last| us < last) {
                        self.stats.stamps_back += 1;
                    }
                    self.last_us = Some(us);
                    self.stats.records += 1;
                    let frame_end = pos + STAMP + n;
                    self.imu.push(&self.buf[pos + STAMP..frame_end], us.saturating_mul(1000), out);
                    pos = frame_end;
                }
                Examine::NeedMore if !at_end && at.len() < STAMP + MAX_FRAME + 1 => break,
                Examine::BadChecksum => {
                    self.stats.checksum_errors += 1;
                    self.stats.bytes_skipped += 1;
                    pos += 1;
                }
                _ => {
                    self.stats.bytes_skipped += 1;
                    pos += 1;
                }
            }
        }
        self.buf.drain(..pos);
    }
}

#[cfg(test)]
mod tests {
    use mavlink::dialects::ardupilotmega::{MavMessage, RAW_IMU_DATA};
    use mavlink::{MavHeader, MavlinkVersion};

    use super::*;

    fn record(us: u64, seq: u8, xgyro: i16) -> Vec<u8> {
        let msg = MavMessage::RAW_IMU(RAW_IMU_DATA { xgyro, zacc: -1000, ..RAW_IMU_DATA::default() });
        let header = MavHeader { system_id: 1, component_id: 1, sequence: seq };
        let mut frame = Vec::new();
        mavlink::write_versioned_msg(&mut frame, MavlinkVersion::V2, header, &msg).expect("encode");
        let mut out = us.to_be_bytes().to_vec();
        out.extend_from_slice(&frame);
        out
    }

    #[test]
    fn stamps_come_from_the_records_and_garbage_costs_only_its_bytes() {
        let t0 = 1_700_000_000_000_000u64;
        let mut log = Vec::new();
        for k in 0..10u64 {
            log.extend(record(t0 + k * 500_000, k as u8, k as i16));
            if k == 4 {
                log.extend_from_slice(&[0xFD, 0x00, 0x13, 0x37, 0xFE]);
            }
        }
        // A torn record at the end.
        let torn = record(t0 + 5_000_000, 10, 10);
        log.extend_from_slice(&torn[..torn.len() - 3]);
        for chunk in [1usize, 7, 4096] {
            let mut d = TlogDecoder::new(MavlinkConfig::default());
            let mut samples = Vec::new();
            for part in log.chunks(chunk) {
                d.push(part, &mut |s| samples.push(*s));
            }
            d.finish(&mut |s| samples.push(*s));
            let stamps: Vec<u64> = samples.iter().map(|s| s.stamp_ns).collect();
            assert_eq!(stamps, (0..10).map(|k| (t0 + k * 500_000) * 1000).collect::<Vec<_>>(), "chunks of {chunk}");
            assert!((samples[3].gyro_rad_s[0] - 0.003).abs() < 1e-12);
            let s = d.stats();
            assert_eq!(s.records, 10);
            assert_eq!(s.bytes_skipped, 5 + torn.len() as u64 - 3, "chunks of {chunk}");
        }
    }
}
