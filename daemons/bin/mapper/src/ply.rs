//! Writing the map as binary little-endian PLY: `x y z` float32 (the kestrel cloud format),
//! plus `intensity` float32 and `count` uint32 per voxel, through `kestrel-cloud` (which
//! writes atomically: a reader never sees half a map).

use std::path::Path;

use kestrel_cloud::{CloudError, Column, write_ply};

use crate::voxel_map::MapPoint;

/// Writes `points` to `path`.
pub fn write_map(path: &Path, points: &[MapPoint]) -> Result<(), CloudError> {
    let xyz: Vec<[f32; 3]> = points.iter().map(|p| p.position_m).collect();
    let intensity: Vec<f32> = points.iter().map(|p| p.intensity).collect();
    let count: Vec<u32> = points.iter().map(|p| p.count).collect();
    write_ply(
        path,
        "kestrel voxel map: mean of the corrected world points in each voxel",
        &xyz,
        &[Column::Float("intensity", &intensity), Column::UInt("count", &count)],
    )
}
