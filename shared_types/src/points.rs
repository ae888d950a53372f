use crate::payload::ZeroCopySend;

use crate::assert_layout;

/// The frame a chunk of points is expressed in, as carried in [`PointChunkHeader::frame`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Frame {
    /// The z-up world frame of the estimator.
    World = 1,
    /// The body (IMU) frame.
    Body = 2,
    /// The LiDAR's own frame.
    Lidar = 3,
}

impl Frame {
    /// The frame for a raw field value; `None` for a value this version does not know.
    pub fn from_u32(value: u32) -> Option<Self> {
        match value {
            1 => Some(Self::World),
            2 => Some(Self::Body),
            3 => Some(Self::Lidar),
            _ => None,
        }
    }
}

/// One point of a point chunk (`points` and `map` services).
///
/// Type name `kestrel.WorldPoint.v1`, 16 bytes, alignment 4: `float position_m[3]` at 0,
/// `float intensity` at 12. `f32` keeps millimetres within ±16 km of the origin.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("kestrel.WorldPoint.v1")]
#[repr(C)]
pub struct WorldPoint {
    /// Position in the chunk's frame, m.
    pub position_m: [f32; 3],
    /// The LiDAR's return strength (raw scale); for map voxels, the mean of its points.
    pub intensity: f32,
}
assert_layout!(WorldPoint, size = 16, align = 4);
crate::layout!(WorldPoint { position_m, intensity });
impl crate::ChunkElement for WorldPoint {}

/// User header of a point chunk: a slice of [`WorldPoint`] follows as the payload.
///
/// On `points` one chunk holds the points of one scan, moved to the world with the
/// corrected trajectory; on `map` a chunk holds updated voxel centroids.
///
/// Type name `kestrel.PointChunkHeader.v1`, 48 bytes, alignment 8:
///
/// | offset | field | C type |
/// | --- | --- | --- |
/// | 0 | `seq` | `uint64_t` |
/// | 8 | `first_stamp_ns` | `uint64_t` |
/// | 16 | `last_stamp_ns` | `uint64_t` |
/// | 24 | `scan_seq` | `uint64_t` |
/// | 32 | `frame` | `uint32_t` ([`Frame`]) |
/// | 36 | `point_count` | `uint32_t` |
/// | 40 | `correction_epoch` | `uint32_t` |
/// | 44 | `voxel_um` | `uint32_t`: on `map`, the mapper's voxel edge in µm; 0 on `points` (and from a mapper before this field, which had it reserved) |
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[type_name("kestrel.PointChunkHeader.v1")]
#[repr(C)]
pub struct PointChunkHeader {
    /// Counts up by one per chunk from this publisher.
    pub seq: u64,
    /// Time of the earliest point in the chunk, ns.
    pub first_stamp_ns: u64,
    /// Time of the latest point in the chunk, ns.
    pub last_stamp_ns: u64,
    /// `seq` of the scan the points came from; 0 for map chunks.
    pub scan_seq: u64,
    /// A [`Frame`] as `u32`.
    pub frame: u32,
    /// Number of points in the payload slice.
    pub point_count: u32,
    /// The correction epoch of the trajectory that placed the points.
    pub correction_epoch: u32,
    /// On `map`: the edge of the mapper's voxels, µm, so that a consumer files the updates
    /// under the mapper's cells without being configured to match. 0 on `points`, and from
    /// mappers before this field (the same 4 bytes were reserved, always 0).
    pub voxel_um: u32,
}
assert_layout!(PointChunkHeader, size = 48, align = 8);
crate::layout!(PointChunkHeader {
    seq,
    first_stamp_ns,
    last_stamp_ns,
    scan_seq,
    frame,
    point_count,
    correction_epoch,
    voxel_um
});

impl PointChunkHeader {
    /// `voxel_m` as [`PointChunkHeader::voxel_um`] (rounded; 0 when not positive or beyond
    /// 4 km).
    pub fn voxel_um_of(voxel_m: f64) -> u32 {
        let um = (voxel_m * 1e6).round();
        if um.is_finite() && um >= 1.0 && um <= f64::from(u32::MAX) { um as u32 } else { 0 }
    }

    /// The mapper's voxel edge, m, when the header says it.
    pub fn voxel_m(&self) -> Option<f64> {
        (self.voxel_um > 0).then(|| f64::from(self.voxel_um) / 1e6)
    }
}

impl crate::ChunkHeader for PointChunkHeader {
    fn element_count(&self) -> u32 {
        self.point_count
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::offset_of;

    #[test]
    fn layout_matches_the_documented_table() {
        assert_eq!(offset_of!(WorldPoint, intensity), 12);
        assert_eq!(offset_of!(PointChunkHeader, scan_seq), 24);
        assert_eq!(offset_of!(PointChunkHeader, frame), 32);
        assert_eq!(offset_of!(PointChunkHeader, point_count), 36);
        assert_eq!(offset_of!(PointChunkHeader, correction_epoch), 40);
        assert_eq!(offset_of!(PointChunkHeader, voxel_um), 44);
    }

    #[test]
    fn the_voxel_edge_goes_in_micrometres() {
        assert_eq!(PointChunkHeader::voxel_um_of(0.05), 50_000);
        assert_eq!(PointChunkHeader::voxel_um_of(0.001), 1_000);
        assert_eq!(PointChunkHeader::voxel_um_of(10.0), 10_000_000);
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e-9, 5e3] {
            assert_eq!(PointChunkHeader::voxel_um_of(bad), 0, "{bad}");
        }
        let h = PointChunkHeader { voxel_um: 50_000, ..Default::default() };
        assert_eq!(h.voxel_m(), Some(0.05));
        assert_eq!(PointChunkHeader::default().voxel_m(), None);
    }

    #[test]
    fn frame_rejects_unknown_values() {
        assert_eq!(Frame::from_u32(1), Some(Frame::World));
        assert_eq!(Frame::from_u32(0), None);
    }
}
