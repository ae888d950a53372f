use crate::payload::ZeroCopySend;

use crate::assert_layout;

/// What the estimator believes the device is doing, as carried in [`Pose::motion_state`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum MotionState {
    /// Orientation and biases are still settling; position is not yet meaningful.
    Initialising = 0,
    /// The device moves; position is dead-reckoned and will be corrected at the next stop.
    Moving = 1,
    /// The device stands still; velocity is held at zero.
    Standstill = 2,
    /// The device moves, and the IMU's data had a gap since the last standstill: the motion
    /// during the gap is unknown (not extrapolated), so position and heading are not to be
    /// trusted until the next standstill, when velocity is known again.
    Degraded = 3,
}

impl MotionState {
    /// The state for a raw field value; `None` for a value this version does not know.
    pub fn from_u32(value: u32) -> Option<Self> {
        match value {
            0 => Some(Self::Initialising),
            1 => Some(Self::Moving),
            2 => Some(Self::Standstill),
            3 => Some(Self::Degraded),
            _ => None,
        }
    }

    /// Lower-case name, as printed by the tools.
    pub fn name(self) -> &'static str {
        match self {
            Self::Initialising => "initialising",
            Self::Moving => "moving",
            Self::Standstill => "standstill",
            Self::Degraded => "degraded",
        }
    }
}

/// The pose of the body in the world at one instant.
///
/// Published on `pose/live` for every IMU sample (the low-latency output, uncorrected since
/// the last stop) and, in chunks, on `pose/corrected` after each standstill.
///
/// Type name `kestrel.Pose.v1`, 120 bytes, alignment 8:
///
/// | offset | field | C type |
/// | --- | --- | --- |
/// | 0 | `stamp_ns` | `uint64_t` |
/// | 8 | `seq` | `uint64_t` |
/// | 16 | `imu_seq` | `uint64_t` |
/// | 24 | `world_from_body` | `double[4]` (w, x, y, z) |
/// | 56 | `position_m` | `double[3]` |
/// | 80 | `velocity_m_s` | `double[3]` |
/// | 104 | `source_stamp_ns` | `uint64_t` |
/// | 112 | `motion_state` | `uint32_t` ([`MotionState`]) |
/// | 116 | `correction_epoch` | `uint32_t` |
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("kestrel.Pose.v1")]
#[repr(C)]
pub struct Pose {
    /// Time the pose refers to (the IMU sample's stamp), `CLOCK_MONOTONIC` ns.
    pub stamp_ns: u64,
    /// Counts up by one per pose from this publisher.
    pub seq: u64,
    /// `seq` of the IMU sample this pose was computed from.
    pub imu_seq: u64,
    /// Orientation: rotates body-frame vectors into the world (z-up) frame. Hamilton,
    /// scalar first `[w, x, y, z]`, unit norm.
    pub world_from_body: [f64; 4],
    /// Position of the body origin in the world, m.
    pub position_m: [f64; 3],
    /// Velocity of the body origin in the world, m/s.
    pub velocity_m_s: [f64; 3],
    /// Host time the estimator published this pose, ns (0 in recordings made offline):
    /// `source_stamp_ns - stamp_ns` is the pipeline's latency.
    pub source_stamp_ns: u64,
    /// A [`MotionState`] as `u32`.
    pub motion_state: u32,
    /// Number of standstill corrections applied before this pose was computed; corrected
    /// poses carry the epoch of the correction that produced them.
    pub correction_epoch: u32,
}
assert_layout!(Pose, size = 120, align = 8);
crate::layout!(Pose {
    stamp_ns,
    seq,
    imu_seq,
    world_from_body,
    position_m,
    velocity_m_s,
    source_stamp_ns,
    motion_state,
    correction_epoch
});
crate::payload::copy_sample!(Pose);
impl crate::ChunkElement for Pose {}

impl Pose {
    /// The pose before anything is known: stamp and counters 0, at the origin, unrotated,
    /// still, [`MotionState::Initialising`].
    pub const INITIAL: Pose = Pose {
        stamp_ns: 0,
        seq: 0,
        imu_seq: 0,
        world_from_body: [1.0, 0.0, 0.0, 0.0],
        position_m: [0.0; 3],
        velocity_m_s: [0.0; 3],
        source_stamp_ns: 0,
        motion_state: MotionState::Initialising as u32,
        correction_epoch: 0,
    };

    /// The motion state, `None` when the field holds an unknown value.
    pub fn state(&self) -> Option<MotionState> {
        MotionState::from_u32(self.motion_state)
    }
}

/// User header of a `pose/corrected` chunk: a run of consecutive corrected poses.
///
/// Type name `kestrel.PoseChunkHeader.v1`, 40 bytes, alignment 8; the payload is a slice of
/// [`Pose`].
///
/// | offset | field | C type |
/// | --- | --- | --- |
/// | 0 | `seq` | `uint64_t` |
/// | 8 | `first_stamp_ns` | `uint64_t` |
/// | 16 | `last_stamp_ns` | `uint64_t` |
/// | 24 | `pose_count` | `uint32_t` |
/// | 28 | `correction_epoch` | `uint32_t` |
/// | 32 | `chunk_index` | `uint32_t` |
/// | 36 | `chunk_count` | `uint32_t` |
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[type_name("kestrel.PoseChunkHeader.v1")]
#[repr(C)]
pub struct PoseChunkHeader {
    /// Counts up by one per chunk from this publisher.
    pub seq: u64,
    /// Stamp of the first pose in the chunk, ns.
    pub first_stamp_ns: u64,
    /// Stamp of the last pose in the chunk, ns.
    pub last_stamp_ns: u64,
    /// Number of poses in the payload slice.
    pub pose_count: u32,
    /// The correction that produced these poses.
    pub correction_epoch: u32,
    /// Index of this chunk among the chunks of the same correction, from 0.
    pub chunk_index: u32,
    /// Number of chunks the correction was split into.
    pub chunk_count: u32,
}
assert_layout!(PoseChunkHeader, size = 40, align = 8);
crate::layout!(PoseChunkHeader {
    seq,
    first_stamp_ns,
    last_stamp_ns,
    pose_count,
    correction_epoch,
    chunk_index,
    chunk_count
});

impl crate::ChunkHeader for PoseChunkHeader {
    fn element_count(&self) -> u32 {
        self.pose_count
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::offset_of;

    #[test]
    fn layout_matches_the_documented_table() {
        assert_eq!(offset_of!(Pose, imu_seq), 16);
        assert_eq!(offset_of!(Pose, world_from_body), 24);
        assert_eq!(offset_of!(Pose, position_m), 56);
        assert_eq!(offset_of!(Pose, velocity_m_s), 80);
        assert_eq!(offset_of!(Pose, source_stamp_ns), 104);
        assert_eq!(offset_of!(Pose, motion_state), 112);
        assert_eq!(offset_of!(Pose, correction_epoch), 116);
        assert_eq!(offset_of!(PoseChunkHeader, pose_count), 24);
        assert_eq!(offset_of!(PoseChunkHeader, chunk_count), 36);
    }

    #[test]
    fn motion_state_round_trips_and_rejects_unknown() {
        for s in [MotionState::Initialising, MotionState::Moving, MotionState::Standstill, MotionState::Degraded] {
            assert_eq!(MotionState::from_u32(s as u32), Some(s));
        }
        assert_eq!(MotionState::from_u32(7), None);
    }
}
