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
        let mut k = [0i32; 3];
        for (ki, &c) in k.iter_mut().zip(p.iter()) {
            let cell = (f64::from(c) / self.voxel_m).floor();
            if !cell.is_finite() || cell.abs() >= f64::from(i32::MAX) {
                return None;
            }
            *ki = cell as i32;
        }
        Some((k[0], k[1], k[2]))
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

#[cfg(test)]
mod tests {
    use super::*;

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
