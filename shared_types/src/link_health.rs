use crate::payload::ZeroCopySend;

use crate::assert_layout;
use crate::health::HEALTH_SOURCE_LEN;

/// Which clock `time_usec` of the messages sent to the autopilot is read from, as carried in
/// [`LinkHealth::time_base`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum TimeBase {
    /// The companion's `CLOCK_MONOTONIC` (time since its boot), µs.
    Companion = 0,
    /// The autopilot's boot time, from the companion's clock and the smoothed `TIMESYNC`
    /// offset.
    Autopilot = 1,
}

impl TimeBase {
    /// The base for a raw field value; `None` for a value this version does not know.
    pub fn from_u32(value: u32) -> Option<Self> {
        match value {
            0 => Some(Self::Companion),
            1 => Some(Self::Autopilot),
            _ => None,
        }
    }

    /// Lower-case name, as printed by the tools.
    pub fn name(self) -> &'static str {
        match self {
            Self::Companion => "companion",
            Self::Autopilot => "autopilot",
        }
    }
}

/// Status of the link to an autopilot, published about once a second by kestrel-mavlink on
/// `mavlink/health`. Counters are totals since the daemon started; `state` is a
/// [`HealthState`](crate::HealthState): `starting` (no heartbeat from the autopilot yet),
/// `ok` (heartbeats arrive), `degraded` (heartbeats arrive, but messages were lost or the
/// link failed writes in the last period), `disconnected` (heartbeats stopped or the port is
/// gone).
///
/// Type name `kestrel.LinkHealth.v1`, 184 bytes, alignment 8:
///
/// | offset | field | C type |
/// | --- | --- | --- |
/// | 0 | `stamp_ns` | `uint64_t` |
/// | 8 | `seq` | `uint64_t` |
/// | 16 | `sent` | `uint64_t` |
/// | 24 | `odometry_sent` | `uint64_t` |
/// | 32 | `dropped` | `uint64_t` |
/// | 40 | `write_errors` | `uint64_t` |
/// | 48 | `frames_received` | `uint64_t` |
/// | 56 | `checksum_errors` | `uint64_t` |
/// | 64 | `autopilot_losses` | `uint64_t` |
/// | 72 | `poses_refused` | `uint64_t` |
/// | 80 | `time_offset_ns` | `int64_t` |
/// | 88 | `timesync_rtt_ns` | `uint64_t` |
/// | 96 | `state` | `uint32_t` (`HealthState`) |
/// | 100 | `time_base` | `uint32_t` ([`TimeBase`]) |
/// | 104 | `reset_counter` | `uint32_t` |
/// | 108 | `quality` | `int32_t` |
/// | 112 | `autopilot_system_id` | `uint32_t` |
/// | 116 | `reserved` | `uint32_t`, 0 |
/// | 120 | `link` | `char[64]`, UTF-8, NUL-padded |
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("kestrel.LinkHealth.v1")]
#[repr(C)]
pub struct LinkHealth {
    /// Time of this report, ns.
    pub stamp_ns: u64,
    /// Counts up by one per report.
    pub seq: u64,
    /// MAVLink messages written to the link (every kind).
    pub sent: u64,
    /// Pose messages written (`ODOMETRY`, or `VISION_POSITION_ESTIMATE` in the fallback).
    pub odometry_sent: u64,
    /// Messages replaced by a newer one of their kind before the link took them (a slow
    /// link: the newest wins, nothing queues).
    pub dropped: u64,
    /// Writes the link refused (port gone, no route).
    pub write_errors: u64,
    /// Valid MAVLink frames received from the link.
    pub frames_received: u64,
    /// Received frames whose CRC was wrong.
    pub checksum_errors: u64,
    /// Times the autopilot vanished (no heartbeat within the timeout, or the port went away).
    pub autopilot_losses: u64,
    /// `pose/live` samples refused (not finite, not a rotation, unknown state).
    pub poses_refused: u64,
    /// Autopilot time minus companion time (`CLOCK_MONOTONIC`), smoothed, ns; 0 until a
    /// `TIMESYNC` reply arrived.
    pub time_offset_ns: i64,
    /// Round trip of the last accepted `TIMESYNC` exchange, ns; 0 until one.
    pub timesync_rtt_ns: u64,
    /// A [`HealthState`](crate::HealthState) as `u32`.
    pub state: u32,
    /// The [`TimeBase`] of `time_usec` now, as `u32`.
    pub time_base: u32,
    /// `reset_counter` of the last pose message sent.
    pub reset_counter: u32,
    /// `quality` of the last pose message sent (−1 failed, 0 unknown, 1–100).
    pub quality: i32,
    /// System id of the autopilot heard last (0: none yet).
    pub autopilot_system_id: u32,
    /// Always 0.
    pub reserved: u32,
    /// The link, e.g. `udpout:127.0.0.1:14550`, UTF-8, NUL-padded, cut at 64 bytes.
    pub link: [u8; HEALTH_SOURCE_LEN],
}
assert_layout!(LinkHealth, size = 184, align = 8);
crate::layout!(LinkHealth {
    stamp_ns,
    seq,
    sent,
    odometry_sent,
    dropped,
    write_errors,
    frames_received,
    checksum_errors,
    autopilot_losses,
    poses_refused,
    time_offset_ns,
    timesync_rtt_ns,
    state,
    time_base,
    reset_counter,
    quality,
    autopilot_system_id,
    reserved,
    link as "char"
});
crate::payload::copy_sample!(LinkHealth);

impl LinkHealth {
    /// A report for `link` in state `Starting`, all counters zero.
    pub fn new(link: &str) -> Self {
        let health = crate::Health::new(link);
        Self {
            stamp_ns: 0,
            seq: 0,
            sent: 0,
            odometry_sent: 0,
            dropped: 0,
            write_errors: 0,
            frames_received: 0,
            checksum_errors: 0,
            autopilot_losses: 0,
            poses_refused: 0,
            time_offset_ns: 0,
            timesync_rtt_ns: 0,
            state: crate::HealthState::Starting as u32,
            time_base: TimeBase::Companion as u32,
            reset_counter: 0,
            quality: 0,
            autopilot_system_id: 0,
            reserved: 0,
            link: health.source,
        }
    }

    /// The link name, up to its first NUL; invalid UTF-8 yields the valid prefix.
    pub fn link_name(&self) -> &str {
        let end = self.link.iter().position(|&b| b == 0).unwrap_or(HEALTH_SOURCE_LEN);
        match core::str::from_utf8(&self.link[..end]) {
            Ok(s) => s,
            Err(e) => core::str::from_utf8(&self.link[..e.valid_up_to()]).unwrap_or(""),
        }
    }

    /// The state, `None` for an unknown value.
    pub fn health_state(&self) -> Option<crate::HealthState> {
        crate::HealthState::from_u32(self.state)
    }

    /// The time base, `None` for an unknown value.
    pub fn base(&self) -> Option<TimeBase> {
        TimeBase::from_u32(self.time_base)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn link_name_round_trips_and_the_new_report_is_starting() {
        let h = LinkHealth::new("udpout:127.0.0.1:14550");
        assert_eq!(h.link_name(), "udpout:127.0.0.1:14550");
        assert_eq!(h.health_state(), Some(crate::HealthState::Starting));
        assert_eq!(h.base(), Some(TimeBase::Companion));
        assert_eq!(TimeBase::from_u32(7), None);
    }
}
