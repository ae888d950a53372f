use crate::payload::ZeroCopySend;

use crate::assert_layout;

/// Bytes of [`Health::source`].
pub const HEALTH_SOURCE_LEN: usize = 64;

/// State of an acquisition source, as carried in [`Health::state`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum HealthState {
    /// Opening the device or waiting for its first valid frame.
    Starting = 0,
    /// Valid frames arrive at the expected rate.
    Ok = 1,
    /// Frames arrive, but with errors or below the expected rate.
    Degraded = 2,
    /// The device is gone or silent; the driver is reopening it with backoff.
    Disconnected = 3,
}

impl HealthState {
    /// The state for a raw field value; `None` for a value this version does not know.
    pub fn from_u32(value: u32) -> Option<Self> {
        match value {
            0 => Some(Self::Starting),
            1 => Some(Self::Ok),
            2 => Some(Self::Degraded),
            3 => Some(Self::Disconnected),
            _ => None,
        }
    }

    /// Lower-case name, as printed by the tools.
    pub fn name(self) -> &'static str {
        match self {
            Self::Starting => "starting",
            Self::Ok => "ok",
            Self::Degraded => "degraded",
            Self::Disconnected => "disconnected",
        }
    }
}

/// Status of one acquisition source, published about once a second on `imu/health` or
/// `lidar/health`. Counters are totals since the daemon started.
///
/// Type name `kestrel.Health.v1`, 128 bytes, alignment 8:
///
/// | offset | field | C type |
/// | --- | --- | --- |
/// | 0 | `stamp_ns` | `uint64_t` |
/// | 8 | `seq` | `uint64_t` |
/// | 16 | `frames_ok` | `uint64_t` |
/// | 24 | `checksum_errors` | `uint64_t` |
/// | 32 | `resyncs` | `uint64_t` |
/// | 40 | `reconnects` | `uint64_t` |
/// | 48 | `dropped` | `uint64_t` |
/// | 56 | `state` | `uint32_t` ([`HealthState`]) |
/// | 60 | `reserved` | `uint32_t`, 0 |
/// | 64 | `source` | `char[64]`, UTF-8, NUL-padded |
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("kestrel.Health.v1")]
#[repr(C)]
pub struct Health {
    /// Time of this report, ns.
    pub stamp_ns: u64,
    /// Counts up by one per report.
    pub seq: u64,
    /// Frames (packets, revolutions or samples) decoded without error.
    pub frames_ok: u64,
    /// Frames dropped because their checksum or CRC was wrong.
    pub checksum_errors: u64,
    /// Times the parser skipped bytes to find the next frame start.
    pub resyncs: u64,
    /// Times the device was reopened after it vanished or fell silent.
    pub reconnects: u64,
    /// Samples that could not be delivered to a subscriber (its buffer was full).
    pub dropped: u64,
    /// A [`HealthState`] as `u32`.
    pub state: u32,
    /// Always 0.
    pub reserved: u32,
    /// The source, e.g. `ydlidar:/dev/ttyUSB0`, UTF-8, NUL-padded, cut at 64 bytes.
    pub source: [u8; HEALTH_SOURCE_LEN],
}
assert_layout!(Health, size = 128, align = 8);
crate::layout!(Health { stamp_ns, seq, frames_ok, checksum_errors, resyncs, reconnects, dropped, state, reserved, source as "char" });
crate::payload::copy_sample!(Health);

impl Health {
    /// A report for `source` in state `Starting`, all counters zero.
    pub fn new(source: &str) -> Self {
        let mut bytes = [0u8; HEALTH_SOURCE_LEN];
        // Cut at a character boundary so the field stays valid UTF-8.
        let mut end = source.len().min(HEALTH_SOURCE_LEN);
        while !source.is_char_boundary(end) {
            end -= 1;
        }
        bytes[..end].copy_from_slice(&source.as_bytes()[..end]);
        Self {
            stamp_ns: 0,
            seq: 0,
            frames_ok: 0,
            checksum_errors: 0,
            resyncs: 0,
            reconnects: 0,
            dropped: 0,
            state: HealthState::Starting as u32,
            reserved: 0,
            source: bytes,
        }
    }

    /// The source name, up to its first NUL; invalid UTF-8 yields the valid prefix.
    pub fn source_name(&self) -> &str {
        let end = self.source.iter().position(|&b| b == 0).unwrap_or(HEALTH_SOURCE_LEN);
        match core::str::from_utf8(&self.source[..end]) {
            Ok(s) => s,
            Err(e) => core::str::from_utf8(&self.source[..e.valid_up_to()]).unwrap_or(""),
        }
    }

    /// The state, `None` for an unknown value.
    pub fn health_state(&self) -> Option<HealthState> {
        HealthState::from_u32(self.state)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn source_name_round_trips_and_cuts_at_a_char_boundary() {
        assert_eq!(Health::new("ydlidar:/dev/ttyUSB0").source_name(), "ydlidar:/dev/ttyUSB0");
        let long = "é".repeat(40); // 80 bytes
        let h = Health::new(&long);
        assert_eq!(h.source_name(), "é".repeat(32));
    }
}
