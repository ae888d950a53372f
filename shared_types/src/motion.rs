use crate::payload::ZeroCopySend;

use crate::assert_layout;

/// What a [`MotionEvent`] reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum MotionEventKind {
    /// The device came to rest at `event_time_ns`; the motion phase
    /// `phase_start_ns..event_time_ns` has been corrected.
    StandstillBegan = 1,
    /// The device started to move at `event_time_ns`.
    StandstillEnded = 2,
}

impl MotionEventKind {
    /// The kind for a raw field value; `None` for a value this version does not know.
    pub fn from_u32(value: u32) -> Option<Self> {
        match value {
            1 => Some(Self::StandstillBegan),
            2 => Some(Self::StandstillEnded),
            _ => None,
        }
    }

    /// Lower-case name, as printed by the tools.
    pub fn name(self) -> &'static str {
        match self {
            Self::StandstillBegan => "standstill_began",
            Self::StandstillEnded => "standstill_ended",
        }
    }
}

/// Which detector decided a standstill.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum StandstillSource {
    /// The LiDAR scans stopped changing (paper, eq. 8–9).
    Lidar = 1,
    /// Gyro and accelerometer variance fell below their thresholds.
    Imu = 2,
    /// Both detectors agreed.
    Both = 3,
}

impl StandstillSource {
    /// The source for a raw field value; `None` for a value this version does not know.
    pub fn from_u32(value: u32) -> Option<Self> {
        match value {
            1 => Some(Self::Lidar),
            2 => Some(Self::Imu),
            3 => Some(Self::Both),
            _ => None,
        }
    }

    /// Lower-case name, as printed by the tools.
    pub fn name(self) -> &'static str {
        match self {
            Self::Lidar => "lidar",
            Self::Imu => "imu",
            Self::Both => "both",
        }
    }
}

/// A standstill began or ended, published on `motion`.
///
/// Type name `kestrel.MotionEvent.v1`, 80 bytes, alignment 8:
///
/// | offset | field | C type |
/// | --- | --- | --- |
/// | 0 | `stamp_ns` | `uint64_t` |
/// | 8 | `seq` | `uint64_t` |
/// | 16 | `event_time_ns` | `uint64_t` |
/// | 24 | `phase_start_ns` | `uint64_t` |
/// | 32 | `velocity_removed_m_s` | `double[3]` |
/// | 56 | `kind` | `uint32_t` ([`MotionEventKind`]) |
/// | 60 | `source` | `uint32_t` ([`StandstillSource`]) |
/// | 64 | `correction_epoch` | `uint32_t` |
/// | 68 | `phase_samples` | `uint32_t` |
/// | 72 | `reserved` | `uint64_t`, 0 |
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("kestrel.MotionEvent.v1")]
#[repr(C)]
pub struct MotionEvent {
    /// Time the event was decided (at or after `event_time_ns`), ns.
    pub stamp_ns: u64,
    /// Counts up by one per event from this publisher.
    pub seq: u64,
    /// When the device stopped (began) or started moving (ended), ns. For a stop this is
    /// the detected moment of rest, earlier than `stamp_ns` by the detector's window.
    pub event_time_ns: u64,
    /// For `StandstillBegan`: start of the motion phase that was corrected, ns; else 0.
    pub phase_start_ns: u64,
    /// For `StandstillBegan`: the velocity error found at the stop and removed from the
    /// phase (world frame, m/s); else zero.
    pub velocity_removed_m_s: [f64; 3],
    /// A [`MotionEventKind`] as `u32`.
    pub kind: u32,
    /// A [`StandstillSource`] as `u32`.
    pub source: u32,
    /// The correction epoch after this event.
    pub correction_epoch: u32,
    /// For `StandstillBegan`: IMU samples in the corrected phase (`k` of eq. 15); else 0.
    pub phase_samples: u32,
    /// Always 0.
    pub reserved: u64,
}
assert_layout!(MotionEvent, size = 80, align = 8);
crate::layout!(MotionEvent {
    stamp_ns,
    seq,
    event_time_ns,
    phase_start_ns,
    velocity_removed_m_s,
    kind,
    source,
    correction_epoch,
    phase_samples,
    reserved
});
crate::payload::copy_sample!(MotionEvent);

impl MotionEvent {
    /// The kind, `None` for an unknown value.
    pub fn event_kind(&self) -> Option<MotionEventKind> {
        MotionEventKind::from_u32(self.kind)
    }

    /// The detector, `None` for an unknown value.
    pub fn standstill_source(&self) -> Option<StandstillSource> {
        StandstillSource::from_u32(self.source)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::offset_of;

    #[test]
    fn layout_matches_the_documented_table() {
        assert_eq!(offset_of!(MotionEvent, velocity_removed_m_s), 32);
        assert_eq!(offset_of!(MotionEvent, kind), 56);
        assert_eq!(offset_of!(MotionEvent, source), 60);
        assert_eq!(offset_of!(MotionEvent, correction_epoch), 64);
        assert_eq!(offset_of!(MotionEvent, phase_samples), 68);
        assert_eq!(offset_of!(MotionEvent, reserved), 72);
    }

    #[test]
    fn kinds_and_sources_round_trip() {
        for k in [MotionEventKind::StandstillBegan, MotionEventKind::StandstillEnded] {
            assert_eq!(MotionEventKind::from_u32(k as u32), Some(k));
        }
        for s in [StandstillSource::Lidar, StandstillSource::Imu, StandstillSource::Both] {
            assert_eq!(StandstillSource::from_u32(s as u32), Some(s));
        }
        assert_eq!(MotionEventKind::from_u32(0), None);
    }
}
