//! The viewer's copy of the mapper's voxel map, built from the `map` updates, so that a
//! client that subscribes late gets the whole map.
//!
//! The mapper publishes each changed voxel as the mean of its points. The mean of points in
//! a cube lies in that cube, and rounding it to `f32` keeps it between the smallest and the
//! largest of them, so the cell the mapper filed the points under is found again from the
//! mean alone with the same edge: an update replaces the voxel it updates.

use std::collections::HashMap;

use kestrel_types::WorldPoint;

type Key = (i32, i32, i32);

/// The map as the mapper last published each voxel, in the order voxels first appeared.
#[derive(Debug)]
pub struct MapCopy {
    voxel_m: f64,
    max_voxels: usize,
    index: HashMap<Key, usize>,
    points: Vec<WorldPoint>,
    /// Updates not kept because the copy was full.
    refused: u64,
    /// Updates whose position could not be filed (not finite or too far out).
    rejected: u64,
}

impl MapCopy {
    /// An empty copy for voxels of edge `voxel_m` (> 0), holding at most `max_voxels`.
    pub fn new(voxel_m: f64, max_voxels: usize) -> Self {
        let initial = max_voxels.min(1 << 16);
        Self {
            voxel_m,
            max_voxels,
            index: HashMap::with_capacity(initial),
            points: Vec::with_capacity(initial),
            refused: 0,
            rejected: 0,
        }
    }

    /// The cell of `p`, as the mapper computes it.
    fn key(&self, p: [f32; 3]) -> Option<Key> {
        kestrel_cloud::voxel_cell(p, self.voxel_m)
    }

    /// Takes one `map` update: each voxel replaces the one of its cell, or is added.
    pub fn update(&mut self, voxels: &[WorldPoint]) {
        for v in voxels {
            let Some(key) = self.key(v.position_m) else {
                self.rejected += 1;
                continue;
            };
            match self.index.get(&key) {
                Some(&i) => self.points[i] = *v,
                None if self.points.len() < self.max_voxels => {
                    self.index.insert(key, self.points.len());
                    self.points.push(*v);
                }
                None => self.refused += 1,
            }
        }
    }

    /// Adds the voxels of `voxels` whose cell has none yet (the mapper's map from before the
    /// viewer started): a voxel an update already brought is newer and stays. Returns how
    /// many were added.
    pub fn fill(&mut self, voxels: &[WorldPoint]) -> usize {
        let before = self.points.len();
        for v in voxels {
            let Some(key) = self.key(v.position_m) else {
                self.rejected += 1;
                continue;
            };
            if self.index.contains_key(&key) {
                continue;
            }
            if self.points.len() < self.max_voxels {
                self.index.insert(key, self.points.len());
                self.points.push(*v);
            } else {
                self.refused += 1;
            }
        }
        self.points.len() - before
    }

    /// Every voxel.
    pub fn points(&self) -> &[WorldPoint] {
        &self.points
    }

    /// Number of voxels.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when no voxel is known.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Updates not kept because the copy was full.
    pub fn refused(&self) -> u64 {
        self.refused
    }

    /// Updates with a position that is not a voxel's.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }
}

/// A map PLY that is not the mapper's format.
#[derive(Debug, thiserror::Error)]
#[error("not a kestrel-mapper PLY: {0}")]
pub struct PlyError(String);

/// The voxels of a map PLY as kestrel-mapper writes it: binary little-endian, per vertex
/// `float x, y, z, intensity` and `uint count`.
pub fn read_mapper_ply(bytes: &[u8]) -> Result<Vec<WorldPoint>, PlyError> {
    let bad = |m: &str| PlyError(m.to_string());
    let end = bytes.windows(11).position(|w| w == b"end_header\n").ok_or_else(|| bad("no end_header"))? + 11;
    let head = core::str::from_utf8(&bytes[..end]).map_err(|_| bad("header is not text"))?;
    let mut lines = head.lines().filter(|l| !l.starts_with("comment"));
    let want = ["ply", "format binary_little_endian 1.0"];
    for w in want {
        if lines.next() != Some(w) {
            return Err(bad(&format!("expected `{w}`")));
        }
    }
    let count: usize = lines
        .next()
        .and_then(|l| l.strip_prefix("element vertex "))
        .and_then(|n| n.trim().parse().ok())
        .ok_or_else(|| bad("expected `element vertex N`"))?;
    let properties: Vec<&str> = lines.take_while(|l| *l != "end_header").collect();
    let expected =
        ["property float x", "property float y", "property float z", "property float intensity", "property uint count"];
    if properties != expected {
        return Err(bad(&format!("properties {properties:?}")));
    }
    let body = &bytes[end..];
    let n = body.len() / 20;
    if n < count {
        return Err(bad(&format!("{count} vertices announced, {n} present")));
    }
    let f = |b: &[u8], i: usize| f32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    Ok(body
        .chunks_exact(20)
        .take(count)
        .map(|r| WorldPoint { position_m: [f(r, 0), f(r, 4), f(r, 8)], intensity: f(r, 12) })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mapper_s_ply_reads_back_and_fills_only_empty_cells() {
        let dir = std::env::temp_dir().join(format!("kestrel-viewer-ply-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("map.ply");
        let xyz = [[0.01f32, 0.02, 0.03], [1.0, -2.0, 3.5]];
        kestrel_cloud::write_ply(
            &path,
            "test",
            &xyz,
            &[kestrel_cloud::Column::Float("intensity", &[5.0, 6.0]), kestrel_cloud::Column::UInt("count", &[1, 2])],
        )
        .expect("write");
        let points = read_mapper_ply(&std::fs::read(&path).expect("read")).expect("parses");
        std::fs::remove_dir_all(&dir).ok();
        assert_eq!(points.len(), 2);
        assert_eq!((points[1].position_m, points[1].intensity), ([1.0, -2.0, 3.5], 6.0));
        let mut map = MapCopy::new(0.05, 100);
        map.update(&[wp(0.04, 0.04, 0.04)]);
        assert_eq!(map.fill(&points), 1, "the cell an update filled keeps the update");
        assert_eq!(map.points()[0].position_m, [0.04, 0.04, 0.04]);
        assert!(read_mapper_ply(b"ply\nformat ascii 1.0\nend_header\n").is_err());
        assert!(read_mapper_ply(b"garbage").is_err());
    }

    fn wp(x: f32, y: f32, z: f32) -> WorldPoint {
        WorldPoint { position_m: [x, y, z], intensity: 1.0 }
    }

    #[test]
    fn an_update_replaces_its_voxel_and_new_voxels_are_added() {
        let mut map = MapCopy::new(0.05, 100);
        map.update(&[wp(0.01, 0.01, 0.01), wp(-0.01, 0.0, 0.0)]);
        map.update(&[wp(0.04, 0.02, 0.049), wp(1.0, 1.0, 1.0)]);
        assert_eq!(map.len(), 3);
        assert_eq!(map.points()[0].position_m, [0.04, 0.02, 0.049]);
    }

    #[test]
    fn the_mean_of_a_voxel_s_points_files_under_the_voxel_the_points_did() {
        // Points near the upper faces of a 5 cm cell: their f64 mean rounded to f32, as the
        // mapper publishes it, stays in the cell.
        let mut map = MapCopy::new(0.05, 100);
        let edge = 0.05f32.next_down();
        let pts = [edge, edge.next_down(), 0.0f32.next_up(), 0.049];
        let key_of_points: Vec<Key> = pts.iter().filter_map(|&c| map.key([c, c, c])).collect();
        assert!(key_of_points.iter().all(|k| *k == (0, 0, 0)), "{key_of_points:?}");
        let mean = (pts.iter().map(|&c| f64::from(c)).sum::<f64>() / pts.len() as f64) as f32;
        assert_eq!(map.key([mean, mean, mean]), Some((0, 0, 0)));
        map.update(&[wp(mean, mean, mean), wp(edge, edge, edge)]);
        assert_eq!(map.len(), 1);
    }

    #[test]
    fn a_full_copy_refuses_new_voxels_and_counts_them() {
        let mut map = MapCopy::new(1.0, 10);
        let pts: Vec<WorldPoint> = (0..15).map(|i| wp(i as f32 + 0.5, 0.5, 0.5)).collect();
        map.update(&pts);
        map.update(&[wp(f32::NAN, 0.0, 0.0), wp(0.7, 0.7, 0.7)]);
        assert_eq!((map.len(), map.refused(), map.rejected()), (10, 5, 1));
        assert_eq!(map.points()[0].position_m, [0.7, 0.7, 0.7]);
    }
}
