//! IMU samples from a flight controller's MAVLink stream: `HIGHRES_IMU`, `SCALED_IMU`
//! (and its 2 and 3), `RAW_IMU`.
//!
//! The framing (v1 `FE`, v2 `FD`, signed v2 frames) is found here, resynchronising like every
//! kestrel parser; checksums and payloads are the `mavlink` crate's (ardupilotmega dialect,
//! which contains common). A frame whose CRC fails is a checksum error when its message id
//! is known to the dialect. A message the dialect does not know cannot be checked (its
//! CRC_EXTRA is unknown); it is taken as an "other" frame when the next frame's start
//! marker follows it directly, as in any healthy stream, and skipped otherwise.
//!
//! Units: `HIGHRES_IMU` is SI already (m/s², rad/s, gauss). `SCALED_IMU*` are mG, mrad/s,
//! mgauss and cdegC. `RAW_IMU` is "raw" by the spec; ArduPilot fills it with the units of
//! `SCALED_IMU` (mG, mrad/s, mgauss), which is what [`RawImuScale::default`] assumes;
//! another autopilot's raw counts need its own scale in the configuration. Axes are the
//! autopilot's body frame (FRD: at rest `z` reads −9.81 m/s²).
//!
//! A flight controller usually streams several of these at once; the decoder takes one
//! message kind (and one `id`, the IMU instance), so the same motion is not published
//! twice: the configured one, or with `auto` the first kind it sees, preferring
//! `HIGHRES_IMU` once one arrives.

use kestrel_types::{ImuFlags, ImuSample};
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavlinkVersion, Message};
use serde::Deserialize;

use crate::arrival::ArrivalClock;
use crate::deframe::{Deframer, Examine, Verdict};
use crate::stats::ParseStats;

/// Standard gravity, m/s² per g.
pub const G0: f64 = 9.80665;

/// Which message the samples come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ImuMessage {
    /// The first kind seen; switches to `HIGHRES_IMU` once one arrives.
    #[default]
    Auto,
    /// `HIGHRES_IMU` (105).
    HighresImu,
    /// `SCALED_IMU` (26).
    ScaledImu,
    /// `SCALED_IMU2` (116).
    ScaledImu2,
    /// `SCALED_IMU3` (129).
    ScaledImu3,
    /// `RAW_IMU` (27).
    RawImu,
}

/// Scale of `RAW_IMU`'s integer fields.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawImuScale {
    /// m/s² per count (ArduPilot: 1 mG = 0.00980665).
    pub accel_m_s2_per_count: f64,
    /// rad/s per count (ArduPilot: 1 mrad/s = 0.001).
    pub gyro_rad_s_per_count: f64,
    /// µT per count (ArduPilot: 1 mgauss = 0.1 µT).
    pub mag_ut_per_count: f64,
}

impl Default for RawImuScale {
    fn default() -> Self {
        Self { accel_m_s2_per_count: G0 / 1000.0, gyro_rad_s_per_count: 0.001, mag_ut_per_count: 0.1 }
    }
}

/// What to take from the stream.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MavlinkConfig {
    /// The message kind.
    pub message: ImuMessage,
    /// Only frames from this system id; 0 takes any.
    pub system_id: u8,
    /// Only the IMU with this `id` field (HIGHRES_IMU, RAW_IMU; 0 is the first IMU).
    pub imu_id: u8,
    /// Scale of RAW_IMU.
    pub raw: RawImuScale,
}

impl Default for MavlinkConfig {
    fn default() -> Self {
        Self { message: ImuMessage::Auto, system_id: 0, imu_id: 0, raw: RawImuScale::default() }
    }
}

const V1_HEADER: usize = 6;
const V2_HEADER: usize = 10;
const SIGNATURE: usize = 13;
const MAX_FRAME: usize = V2_HEADER + 255 + 2 + SIGNATURE;

/// Recognises a MAVLink v1 or v2 frame at the start of `buf`.
pub fn examine(buf: &[u8]) -> Examine {
    let (header, version) = match buf[0] {
        mavlink::MAV_STX => (V1_HEADER, MavlinkVersion::V1),
        mavlink::MAV_STX_V2 => (V2_HEADER, MavlinkVersion::V2),
        _ => return Examine::NotAFrame,
    };
    if buf.len() < 3 {
        return Examine::NeedMore;
    }
    let payload_len = usize::from(buf[1]);
    let mut len = header + payload_len + 2;
    if version == MavlinkVersion::V2 {
        let incompat = buf[2];
        // Only the signing flag is standard; a frame with others cannot be read.
        if incompat & !0x01 != 0 {
            return Examine::NotAFrame;
        }
        if incompat & 0x01 != 0 {
            len += SIGNATURE;
        }
    }
    if buf.len() < len {
        return Examine::NeedMore;
    }
    let msg_id = message_id(buf, version);
    let crc_at = header + payload_len;
    let crc = u16::from_le_bytes([buf[crc_at], buf[crc_at + 1]]);
    if mavlink::calculate_crc(&buf[1..crc_at], MavMessage::extra_crc(msg_id)) == crc {
        Examine::Frame(len)
    } else if MavMessage::default_message_from_id(msg_id).is_some() {
        Examine::BadChecksum
    } else if buf.len() < len + 1 {
        // Unknown to the dialect, so its CRC cannot be checked: wait for the next byte.
        Examine::NeedMore
    } else if buf[len] == mavlink::MAV_STX || buf[len] == mavlink::MAV_STX_V2 {
        // Followed directly by the next frame's start: taken as a frame of another dialect.
        Examine::Frame(len)
    } else {
        Examine::NotAFrame
    }
}

fn message_id(buf: &[u8], version: MavlinkVersion) -> u32 {
    match version {
        MavlinkVersion::V1 => u32::from(buf[5]),
        MavlinkVersion::V2 => u32::from_le_bytes([buf[7], buf[8], buf[9], 0]),
    }
}

/// Streaming MAVLink IMU decoder: bytes in, samples out.
#[derive(Debug)]
pub struct MavlinkImuDecoder {
    deframer: Deframer,
    config: MavlinkConfig,
    locked: ImuMessage,
    /// Frames of an IMU message that were not the selected kind or instance.
    ignored_imu: u64,
}

impl MavlinkImuDecoder {
    /// A decoder stamping with `clock`.
    pub fn new(config: MavlinkConfig, clock: ArrivalClock) -> Self {
        Self { deframer: Deframer::new(4 * MAX_FRAME, clock), config, locked: config.message, ignored_imu: 0 }
    }

    /// Frame counters (`frames_ok`: frames that gave a sample).
    pub fn stats(&self) -> ParseStats {
        *self.deframer.stats()
    }

    /// The message kind samples come from now (`Auto` until one was seen).
    pub fn message(&self) -> ImuMessage {
        self.locked
    }

    /// IMU frames of another kind or instance than the selected one.
    pub fn ignored_imu_frames(&self) -> u64 {
        self.ignored_imu
    }

    /// Feeds bytes read at host time `t_ns`; samples go to `out`.
    pub fn push(&mut self, bytes: &[u8], t_ns: u64, out: &mut dyn FnMut(&ImuSample)) {
        let Self { deframer, config, locked, ignored_imu } = self;
        deframer.push(bytes, t_ns, examine, |frame, info| {
            let version = if frame[0] == mavlink::MAV_STX { MavlinkVersion::V1 } else { MavlinkVersion::V2 };
            let (header, system_id) = match version {
                MavlinkVersion::V1 => (V1_HEADER, frame[3]),
                MavlinkVersion::V2 => (V2_HEADER, frame[5]),
            };
            if config.system_id != 0 && system_id != config.system_id {
                return Verdict::Other;
            }
            let payload = &frame[header..header + usize::from(frame[1])];
            let msg = match MavMessage::parse(version, message_id(frame, version), payload) {
                Ok(msg) => msg,
                Err(mavlink::error::ParserError::UnknownMessage { .. }) => return Verdict::Other,
                Err(_) => return Verdict::Malformed,
            };
            let Some((kind, instance, sample)) = to_sample(&msg, info.t_ns, &config.raw) else {
                return Verdict::Other;
            };
            let wanted = match *locked {
                ImuMessage::Auto => true,
                // Auto locked onto a lesser kind switches up when HIGHRES_IMU appears.
                k if config.message == ImuMessage::Auto && kind == ImuMessage::HighresImu && k != kind => true,
                k => k == kind,
            };
            if !wanted || instance.is_some_and(|id| id != config.imu_id) {
                *ignored_imu += 1;
                return Verdict::Other;
            }
            *locked = kind;
            out(&sample);
            Verdict::Used
        });
    }

    /// The end of a capture: counts leftover bytes.
    pub fn finish(&mut self) {
        self.deframer.finish();
    }
}

fn finite3(v: [f64; 3]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// The sample in a message, its kind and IMU instance; `None` for other messages.
fn to_sample(msg: &MavMessage, t_ns: u64, raw: &RawImuScale) -> Option<(ImuMessage, Option<u8>, ImuSample)> {
    let scaled = |time_boot_ms: u32, acc: [i16; 3], gyro: [i16; 3], mag: [i16; 3], temp_cdeg: i16| {
        let mut s = ImuSample::new(t_ns, 0, gyro.map(|g| f64::from(g) * 1e-3), acc.map(|a| f64::from(a) * G0 * 1e-3));
        s.mag_ut = mag.map(|m| f64::from(m) * 0.1);
        s.device_stamp_ns = u64::from(time_boot_ms) * 1_000_000;
        s.flags |= ImuFlags::MAG_VALID | ImuFlags::DEVICE_STAMP_VALID;
        if temp_cdeg != 0 {
            s.temperature_c = f64::from(temp_cdeg) / 100.0;
            s.flags |= ImuFlags::TEMPERATURE_VALID;
        }
        s
    };
    match msg {
        MavMessage::HIGHRES_IMU(d) => {
            let acc = [d.xacc, d.yacc, d.zacc].map(f64::from);
            let gyro = [d.xgyro, d.ygyro, d.zgyro].map(f64::from);
            let mag = [d.xmag, d.ymag, d.zmag].map(|g| f64::from(g) * 100.0);
            if !finite3(acc) || !finite3(gyro) {
                return None;
            }
            let mut s = ImuSample::new(t_ns, 0, gyro, acc);
            s.device_stamp_ns = d.time_usec.saturating_mul(1000);
            s.flags |= ImuFlags::DEVICE_STAMP_VALID;
            if finite3(mag) {
                s.mag_ut = mag;
                s.flags |= ImuFlags::MAG_VALID;
            }
            if d.temperature.is_finite() {
                s.temperature_c = f64::from(d.temperature);
                s.flags |= ImuFlags::TEMPERATURE_VALID;
            }
            Some((ImuMessage::HighresImu, Some(d.id), s))
        }
        MavMessage::SCALED_IMU(d) => Some((
            ImuMessage::ScaledImu,
            None,
            scaled(
                d.time_boot_ms,
                [d.xacc, d.yacc, d.zacc],
                [d.xgyro, d.ygyro, d.zgyro],
                [d.xmag, d.ymag, d.zmag],
                d.temperature,
            ),
        )),
        MavMessage::SCALED_IMU2(d) => Some((
            ImuMessage::ScaledImu2,
            None,
            scaled(
                d.time_boot_ms,
                [d.xacc, d.yacc, d.zacc],
                [d.xgyro, d.ygyro, d.zgyro],
                [d.xmag, d.ymag, d.zmag],
                d.temperature,
            ),
        )),
        MavMessage::SCALED_IMU3(d) => Some((
            ImuMessage::ScaledImu3,
            None,
            scaled(
                d.time_boot_ms,
                [d.xacc, d.yacc, d.zacc],
                [d.xgyro, d.ygyro, d.zgyro],
                [d.xmag, d.ymag, d.zmag],
                d.temperature,
            ),
        )),
        MavMessage::RAW_IMU(d) => {
            let mut s = ImuSample::new(
                t_ns,
                0,
                [d.xgyro, d.ygyro, d.zgyro].map(|g| f64::from(g) * raw.gyro_rad_s_per_count),
                [d.xacc, d.yacc, d.zacc].map(|a| f64::from(a) * raw.accel_m_s2_per_count),
            );
            s.mag_ut = [d.xmag, d.ymag, d.zmag].map(|m| f64::from(m) * raw.mag_ut_per_count);
            s.device_stamp_ns = d.time_usec.saturating_mul(1000);
            s.flags |= ImuFlags::MAG_VALID | ImuFlags::DEVICE_STAMP_VALID;
            if d.temperature != 0 {
                s.temperature_c = f64::from(d.temperature) / 100.0;
                s.flags |= ImuFlags::TEMPERATURE_VALID;
            }
            Some((ImuMessage::RawImu, Some(d.id), s))
        }
        _ => None,
    }
}
