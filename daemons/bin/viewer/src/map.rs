//! The viewer's copy of the mapper's voxel map, built from the `map` updates, so that a
//! client that subscribes late gets the whole map.
//!
//! The mapper publishes each changed voxel as the mean of its points. The mean of points in
//! a cube lies in that cube, and rounding it to `f32` keeps it between the smallest and the
//! largest of them, so the cell the mapper filed the points under is found again from the
//! mean alone with the same edge: an update replaces the voxel it updates. The edge is the
//! one each update's header says (`voxel_um`), the configured one until then.
//!
//! At its bound the copy drops the least recently updated tenth, as the mapper drops its
//! least recently seen tenth at the same bound: every voxel the mapper sees is in its next
//! update, so with `map_max_voxels` equal to the mapper's `max_voxels` the two orders agree
//! to within one update interval and the copy follows the mapper's evictions.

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
    /// Per voxel, the update that last brought it (0: the mapper's map from before).
    ticks: Vec<u64>,
    tick: u64,
    /// The ticks at an eviction, kept so that evictions after the first allocate nothing.
    scratch: Vec<u64>,
    /// Voxels dropped at the bound.
    evicted: u64,
    /// Voxels of the mapper's earlier map not kept because the copy was full.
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
            ticks: Vec::with_capacity(initial),
            tick: 0,
            scratch: Vec::new(),
            evicted: 0,
            refused: 0,
            rejected: 0,
        }
    }

    /// The cell of `p`, as the mapper computes it.
    fn key(&self, p: [f32; 3]) -> Option<Key> {
        kestrel_cloud::voxel_cell(p, self.voxel_m)
    }

    /// The voxel edge the copy files by, m.
    pub fn voxel_m(&self) -> f64 {
        self.voxel_m
    }

    /// Files the voxels by `voxel_m` from now on (the edge an update's header says); the
    /// voxels already held are filed again, so a copy started with another edge (the
    /// configured one, then the mapper's) is as if it had used this one. Of two voxels that
    /// then share a cell the later one stays. True when the edge changed.
    pub fn set_voxel_m(&mut self, voxel_m: f64) -> bool {
        if voxel_m == self.voxel_m || !voxel_m.is_finite() || voxel_m <= 0.0 {
            return false;
        }
        self.voxel_m = voxel_m;
        self.index.clear();
        let mut kept = 0;
        for i in 0..self.points.len() {
            let Some(key) = self.key(self.points[i].position_m) else {
                self.rejected += 1;
                continue;
            };
            let at = *self.index.entry(key).or_insert(kept);
            self.points[at] = self.points[i];
            self.ticks[at] = self.ticks[i];
            if at == kept {
                kept += 1;
            }
        }
        self.points.truncate(kept);
        self.ticks.truncate(kept);
        true
    }

    /// Takes one `map` update: each voxel replaces the one of its cell, or is added.
    pub fn update(&mut self, voxels: &[WorldPoint]) {
        self.tick += 1;
        for v in voxels {
            let Some(key) = self.key(v.position_m) else {
                self.rejected += 1;
                continue;
            };
            match self.index.get(&key) {
                Some(&i) => {
                    self.points[i] = *v;
                    self.ticks[i] = self.tick;
                }
                None => {
                    if self.points.len() >= self.max_voxels {
                        self.evict();
                    }
                    self.index.insert(key, self.points.len());
                    self.points.push(*v);
                    self.ticks.push(self.tick);
                }
            }
        }
    }

    /// Drops the least recently updated tenth (at least one voxel), keeping the order of
    /// the rest. Of voxels last updated by the same update (the mapper's earlier map, all
    /// at tick 0), the first in the order go first, so exactly a tenth goes.
    fn evict(&mut self) {
        let n = (self.max_voxels / 10).clamp(1, self.points.len());
        self.scratch.clear();
        self.scratch.extend_from_slice(&self.ticks);
        let cut = *self.scratch.select_nth_unstable(n - 1).1;
        let mut at_cut = n - self.ticks.iter().filter(|&&t| t < cut).count();
        let before = self.points.len();
        let mut kept = 0;
        for i in 0..before {
            let t = self.ticks[i];
            let drop = t < cut || (t == cut && at_cut > 0);
            if t == cut && drop {
                at_cut -= 1;
            }
            if !drop {
                self.points[kept] = self.points[i];
                self.ticks[kept] = t;
                kept += 1;
            }
        }
        self.points.truncate(kept);
        self.ticks.truncate(kept);
        self.index.clear();
        for (i, p) in self.points.iter().enumerate() {
            if let Some(key) = kestrel_cloud::voxel_cell(p.position_m, self.voxel_m) {
                self.index.insert(key, i);
            }
        }
        self.evicted += (before - kept) as u64;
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
                self.ticks.push(0);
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

    /// Voxels dropped at the bound, the least recently updated first.
    pub fn evicted(&self) -> u64 {
        self.evicted
    }

    /// Voxels of the mapper's earlier map not kept because the copy was full.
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
        let dir = tempfile::tempdir().expect("dir");
        let path = dir.path().join("map.ply");
        let xyz = [[0.01f32, 0.02, 0.03], [1.0, -2.0, 3.5]];
        kestrel_cloud::write_ply(
            &path,
            "test",
            &xyz,
            &[kestrel_cloud::Column::Float("intensity", &[5.0, 6.0]), kestrel_cloud::Column::UInt("count", &[1, 2])],
        )
        .expect("write");
        let points = read_mapper_ply(&std::fs::read(&path).expect("read")).expect("parses");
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
    fn a_full_copy_drops_the_least_recently_updated_tenth_as_the_mapper_does() {
        // 20 voxels, one update each; voxels 0 and 1 updated again later: at the bound the
        // oldest updates go, the refreshed ones stay.
        let mut map = MapCopy::new(1.0, 20);
        for i in 0..20 {
            map.update(&[wp(i as f32 + 0.5, 0.5, 0.5)]);
        }
        map.update(&[wp(0.7, 0.7, 0.7), wp(1.7, 0.5, 0.5)]);
        map.update(&[wp(f32::NAN, 0.0, 0.0), wp(100.5, 0.5, 0.5)]);
        // A tenth of 20: voxels 2 and 3, the least recently updated, make room for the new one.
        assert_eq!((map.len(), map.evicted(), map.rejected()), (19, 2, 1));
        let xs: Vec<f32> = map.points().iter().map(|p| p.position_m[0]).collect();
        assert_eq!(xs[..4], [0.7, 1.7, 4.5, 5.5], "the order of the rest is kept");
        assert_eq!(xs.last(), Some(&100.5));
        // Still keyed: an update of a kept voxel replaces it, an evicted one comes back new.
        map.update(&[wp(5.2, 0.5, 0.5), wp(2.5, 0.5, 0.5)]);
        assert_eq!((map.len(), map.points()[3].position_m[0]), (20, 5.2));
        assert_eq!(map.points().last().map(|p| p.position_m[0]), Some(2.5));
    }

    #[test]
    fn a_copy_started_with_another_edge_is_filed_again_by_the_mapper_s() {
        // The mapper files by 0.1 m; the viewer was configured with 0.05 m. Two means of one
        // 0.1 m voxel, one update apart, fall into different 5 cm cells: two entries.
        let mut map = MapCopy::new(0.05, 100);
        map.update(&[wp(0.02, 0.02, 0.02), wp(0.51, 0.5, 0.5)]);
        map.update(&[wp(0.07, 0.02, 0.02)]);
        assert_eq!(map.len(), 3, "the wrong edge keeps both means of one voxel");
        assert!(map.set_voxel_m(0.1));
        assert!(!map.set_voxel_m(0.1), "the same edge again changes nothing");
        assert_eq!(map.voxel_m(), 0.1);
        let xs: Vec<f32> = map.points().iter().map(|p| p.position_m[0]).collect();
        assert_eq!(xs, [0.07, 0.51], "one per 0.1 m cell, the later mean kept, in the first order");
        map.update(&[wp(0.03, 0.09, 0.01)]);
        assert_eq!(map.len(), 2, "an update of the voxel replaces it");
        assert_eq!(map.points()[0].position_m, [0.03, 0.09, 0.01]);
        assert!(!map.set_voxel_m(0.0) && !map.set_voxel_m(f64::NAN), "not an edge");
    }

    #[test]
    fn the_mapper_s_earlier_map_fills_only_up_to_the_bound() {
        let mut map = MapCopy::new(1.0, 10);
        let pts: Vec<WorldPoint> = (0..15).map(|i| wp(i as f32 + 0.5, 0.5, 0.5)).collect();
        assert_eq!(map.fill(&pts), 10);
        assert_eq!((map.len(), map.refused()), (10, 5));
        // Those voxels count as the oldest, all of one age: the first new voxel evicts a
        // tenth of them (one), not all.
        map.update(&[wp(20.5, 0.5, 0.5)]);
        assert_eq!((map.len(), map.evicted()), (10, 1));
        assert_eq!(map.points().last().map(|p| p.position_m[0]), Some(20.5));
    }
}
