//! A voxel map of world points with bounded memory: each occupied voxel keeps the running
//! mean of its points, so the map is a down-sampled, noise-averaged cloud.

use std::collections::HashMap;

use kestrel_types::WorldPoint;

type Key = (i32, i32, i32);

#[derive(Debug, Clone, Copy)]
struct Voxel {
    sum_m: [f64; 3],
    sum_intensity: f64,
    count: u32,
    /// Insertion tick of the last point, for evicting the least recently seen voxels.
    last_tick: u64,
    /// True while the voxel changed since the last [`VoxelMap::take_updates`].
    dirty: bool,
}

/// One voxel of the map as it is written and published: the mean of its points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapPoint {
    /// Mean position, m, world frame.
    pub position_m: [f32; 3],
    /// Mean intensity.
    pub intensity: f32,
    /// Points that fell into the voxel.
    pub count: u32,
}

impl From<&Voxel> for MapPoint {
    fn from(v: &Voxel) -> Self {
        let n = f64::from(v.count.max(1));
        MapPoint {
            position_m: [(v.sum_m[0] / n) as f32, (v.sum_m[1] / n) as f32, (v.sum_m[2] / n) as f32],
            intensity: (v.sum_intensity / n) as f32,
            count: v.count,
        }
    }
}

/// Counters of a map.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MapStats {
    /// Points inserted.
    pub points: u64,
    /// Points refused because a coordinate was not finite or too far out for the grid.
    pub rejected: u64,
    /// Voxels removed to keep within `max_voxels`.
    pub evicted: u64,
}

/// A voxel map holding at most `max_voxels` voxels. When full, the least recently seen
/// tenth is evicted, so a moving vehicle keeps the map around where it is.
#[derive(Debug)]
pub struct VoxelMap {
    voxel_m: f64,
    max_voxels: usize,
    voxels: HashMap<Key, Voxel>,
    tick: u64,
    /// Voxels changed since the last [`VoxelMap::take_updates`], when updates are taken.
    dirty: Vec<Key>,
    track_updates: bool,
    /// The voxels' ticks at an eviction, kept so that evictions after the first allocate
    /// nothing (it grows once to `max_voxels`).
    ticks: Vec<u64>,
    stats: MapStats,
}

impl VoxelMap {
    /// An empty map of cubes of edge `voxel_m` (> 0), holding at most `max_voxels` (≥ 10).
    pub fn new(voxel_m: f64, max_voxels: usize) -> Self {
        let max_voxels = max_voxels.max(10);
        // Reserve a useful start without committing the whole bound up front.
        let initial = max_voxels.min(1 << 16);
        Self {
            voxel_m,
            max_voxels,
            voxels: HashMap::with_capacity(initial),
            tick: 0,
            dirty: Vec::with_capacity(initial),
            track_updates: true,
            ticks: Vec::new(),
            stats: MapStats::default(),
        }
    }

    /// The map of a mapper that publishes no updates: changed voxels are not listed (the
    /// list would grow with every voxel ever made, evicted ones included).
    pub fn without_updates(mut self) -> Self {
        self.track_updates = false;
        self.dirty = Vec::new();
        self
    }

    fn key(&self, p: [f32; 3]) -> Option<Key> {
        kestrel_cloud::voxel_cell(p, self.voxel_m)
    }

    /// Adds points to the map.
    pub fn insert(&mut self, points: &[WorldPoint]) {
        self.tick += 1;
        for p in points {
            let Some(key) = self.key(p.position_m) else {
                self.stats.rejected += 1;
                continue;
            };
            if self.voxels.len() >= self.max_voxels && !self.voxels.contains_key(&key) {
                self.evict();
            }
            let voxel = self.voxels.entry(key).or_insert(Voxel {
                sum_m: [0.0; 3],
                sum_intensity: 0.0,
                count: 0,
                last_tick: 0,
                dirty: false,
            });
            for (s, &c) in voxel.sum_m.iter_mut().zip(p.position_m.iter()) {
                *s += f64::from(c);
            }
            voxel.sum_intensity += f64::from(p.intensity);
            voxel.count = voxel.count.saturating_add(1);
            voxel.last_tick = self.tick;
            if self.track_updates && !voxel.dirty {
                voxel.dirty = true;
                self.dirty.push(key);
            }
            self.stats.points += 1;
        }
    }

    fn evict(&mut self) {
        self.ticks.clear();
        self.ticks.extend(self.voxels.values().map(|v| v.last_tick));
        let tenth = (self.max_voxels / 10).max(1);
        let nth = tenth.min(self.ticks.len() - 1);
        let (_, cut, _) = self.ticks.select_nth_unstable(nth);
        let cut = *cut;
        let before = self.voxels.len();
        self.voxels.retain(|_, v| v.last_tick > cut);
        // Never fewer than one slot freed, even if every voxel has the same tick.
        if self.voxels.len() == before
            && let Some(key) = self.voxels.keys().next().copied()
        {
            self.voxels.remove(&key);
        }
        let evicted = (before - self.voxels.len()) as u64;
        self.stats.evicted += evicted;
        tracing::warn!(
            evicted,
            kept = self.voxels.len(),
            max_voxels = self.max_voxels,
            "map full: evicted the least recently seen voxels"
        );
    }

    /// The voxels that changed since the last call, handed to `f` in chunks of at most
    /// `chunk` points; returns the number of voxels. When `f` fails, the voxels are still
    /// taken (they are no longer changed) and the first failure is returned: the mapper
    /// stops on it.
    pub fn take_updates<E>(
        &mut self,
        chunk: usize,
        scratch: &mut Vec<WorldPoint>,
        mut f: impl FnMut(&[WorldPoint]) -> Result<(), E>,
    ) -> Result<usize, E> {
        let chunk = chunk.max(1);
        let mut n = 0;
        let mut result = Ok(());
        let mut offer = |points: &[WorldPoint]| {
            if result.is_ok() {
                result = f(points);
            }
        };
        scratch.clear();
        for key in self.dirty.drain(..) {
            // Evicted voxels are simply gone.
            let Some(v) = self.voxels.get_mut(&key) else { continue };
            v.dirty = false;
            let p = MapPoint::from(&*v);
            scratch.push(WorldPoint { position_m: p.position_m, intensity: p.intensity });
            n += 1;
            if scratch.len() == chunk {
                offer(scratch);
                scratch.clear();
            }
        }
        if !scratch.is_empty() {
            offer(scratch);
            scratch.clear();
        }
        result.map(|()| n)
    }

    /// Every voxel, in a stable order (by grid cell), for writing.
    pub fn points(&self) -> Vec<MapPoint> {
        let mut keys: Vec<&Key> = self.voxels.keys().collect();
        keys.sort_unstable();
        keys.into_iter().filter_map(|k| self.voxels.get(k)).map(MapPoint::from).collect()
    }

    /// Number of voxels.
    pub fn len(&self) -> usize {
        self.voxels.len()
    }

    /// True when no voxel is occupied.
    pub fn is_empty(&self) -> bool {
        self.voxels.is_empty()
    }

    /// The counters.
    pub fn stats(&self) -> MapStats {
        self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wp(x: f32, y: f32, z: f32) -> WorldPoint {
        WorldPoint { position_m: [x, y, z], intensity: 10.0 }
    }

    #[test]
    fn a_map_without_updates_lists_no_changed_voxels_however_many_come_and_go() {
        let mut map = VoxelMap::new(1.0, 100).without_updates();
        for i in 0..10_000u32 {
            map.insert(&[WorldPoint { position_m: [i as f32, 0.0, 0.0], intensity: 0.0 }]);
        }
        assert!(map.len() <= 100 && map.stats().evicted >= 9_900, "{} voxels, {:?}", map.len(), map.stats());
        assert_eq!(map.dirty.capacity(), 0);
        let mut scratch = Vec::new();
        assert_eq!(map.take_updates(10, &mut scratch, |_| Ok::<(), ()>(())), Ok(0));
    }

    #[test]
    fn points_in_one_voxel_are_averaged() {
        let mut map = VoxelMap::new(0.1, 1000);
        map.insert(&[wp(0.01, 0.01, 0.01), wp(0.03, 0.05, 0.07)]);
        assert_eq!(map.len(), 1);
        let p = map.points()[0];
        assert_eq!(p.count, 2);
        assert!((p.position_m[0] - 0.02).abs() < 1e-6 && (p.position_m[2] - 0.04).abs() < 1e-6);
    }

    #[test]
    fn negative_coordinates_fall_into_their_own_voxels() {
        let mut map = VoxelMap::new(0.1, 1000);
        map.insert(&[wp(-0.01, 0.0, 0.0), wp(0.01, 0.0, 0.0)]);
        assert_eq!(map.len(), 2);
    }

    #[test]
    fn non_finite_points_are_counted_not_stored() {
        let mut map = VoxelMap::new(0.1, 1000);
        map.insert(&[wp(f32::NAN, 0.0, 0.0), wp(1e30, 0.0, 0.0), wp(1.0, 1.0, 1.0)]);
        assert_eq!(map.len(), 1);
        assert_eq!(map.stats().rejected, 2);
    }

    #[test]
    fn evictions_after_the_first_reuse_one_buffer() {
        let mut map = VoxelMap::new(1.0, 100);
        for i in 0..101 {
            map.insert(&[wp(i as f32, 0.0, 0.0)]);
        }
        assert!((1..=20).contains(&map.stats().evicted), "one eviction so far");
        let (at, capacity) = (map.ticks.as_ptr(), map.ticks.capacity());
        for i in 101..1000 {
            map.insert(&[wp(i as f32, 0.0, 0.0)]);
        }
        assert!(map.stats().evicted >= 900, "many evictions since");
        assert_eq!((map.ticks.as_ptr(), map.ticks.capacity()), (at, capacity), "no new allocation");
    }

    #[test]
    fn memory_stays_bounded_and_the_recent_voxels_survive() {
        let mut map = VoxelMap::new(1.0, 100);
        for i in 0..1000 {
            map.insert(&[wp(i as f32, 0.0, 0.0)]);
            assert!(map.len() <= 100);
        }
        assert!(map.stats().evicted >= 900);
        let xs: Vec<f32> = map.points().iter().map(|p| p.position_m[0]).collect();
        assert!(xs.contains(&999.0), "the newest voxel is kept");
        assert!(!xs.contains(&0.0), "the oldest voxel is gone");
    }

    #[test]
    fn updates_report_each_changed_voxel_once_in_chunks() {
        let mut map = VoxelMap::new(1.0, 1000);
        map.insert(&[wp(0.5, 0.5, 0.5), wp(0.6, 0.5, 0.5), wp(5.5, 0.5, 0.5), wp(9.5, 0.5, 0.5)]);
        let mut scratch = Vec::new();
        let mut chunks = Vec::new();
        let Ok(n) = map.take_updates(2, &mut scratch, |c| {
            chunks.push(c.len());
            Ok::<_, std::convert::Infallible>(())
        });
        assert_eq!(n, 3);
        assert_eq!(chunks, vec![2, 1]);
        assert_eq!(map.take_updates(2, &mut scratch, |_| -> Result<(), ()> { panic!("nothing changed") }), Ok(0));
        map.insert(&[wp(0.5, 0.5, 0.5)]);
        assert_eq!(map.take_updates(2, &mut scratch, |_| Ok::<_, ()>(())), Ok(1));
    }
}
