//! Nearest neighbours in the plane without a tree: the reference points sorted into the
//! buckets of a hashed square grid (a counting sort into arrays sized at start-up), and a
//! query looks at the cells within its radius. A hash collision only adds candidates that
//! the distance test then rejects, so the grid never needs to know the map's extent.

use nalgebra::Vector2;

/// Bucket of cell `(ix, iy)` among `mask + 1` (a power of two).
fn bucket(ix: i32, iy: i32, mask: usize) -> usize {
    // The primes of Teschner et al. 2003 (optimized spatial hashing).
    ((ix as u32).wrapping_mul(73_856_093) ^ (iy as u32).wrapping_mul(19_349_663)) as usize & mask
}

fn cell_of(p: &Vector2<f64>, cell_m: f64) -> (i32, i32) {
    ((p.x / cell_m).floor() as i32, (p.y / cell_m).floor() as i32)
}

/// Cells each way that [`NeighbourGrid::for_each_within`] looks at, at most.
pub const MAX_REACH: i32 = 3;

/// The points of a reference in hashed grid buckets.
#[derive(Debug, Clone)]
pub struct NeighbourGrid {
    cell_m: f64,
    mask: usize,
    /// Bucket `b` holds `order[start[b]..start[b + 1]]`.
    start: Vec<u32>,
    order: Vec<u32>,
    bucket_of: Vec<u32>,
}

impl NeighbourGrid {
    /// Room for `capacity` points in `2^buckets_log2` buckets of square cells `cell_m` wide.
    pub fn new(capacity: usize, buckets_log2: u32, cell_m: f64) -> Self {
        let buckets = 1usize << buckets_log2;
        Self {
            cell_m,
            mask: buckets - 1,
            start: vec![0; buckets + 1],
            order: Vec::with_capacity(capacity),
            bucket_of: Vec::with_capacity(capacity),
        }
    }

    /// Sorts `points` (at most the capacity; the rest are left out) into the buckets.
    /// Allocation-free.
    pub fn build(&mut self, points: &[Vector2<f64>]) {
        let n = points.len().min(self.order.capacity());
        self.start.fill(0);
        self.bucket_of.clear();
        for p in &points[..n] {
            let (ix, iy) = cell_of(p, self.cell_m);
            let b = bucket(ix, iy, self.mask);
            self.bucket_of.push(b as u32);
            self.start[b + 1] += 1;
        }
        for b in 0..=self.mask {
            self.start[b + 1] += self.start[b];
        }
        // Fill each bucket from its end: `start[b + 1]` counts down to `start[b]`.
        self.order.clear();
        self.order.resize(n, 0);
        for i in (0..n).rev() {
            let b = self.bucket_of[i] as usize;
            self.start[b + 1] -= 1;
            self.order[self.start[b + 1] as usize] = i as u32;
        }
        // Each `start[b + 1]` counted down to bucket b's first index: shift them into place.
        for b in 0..=self.mask {
            self.start[b] = self.start[b + 1];
        }
        self.start[self.mask + 1] = n as u32;
    }

    /// The index and squared distance of the point of `points` (the slice given to
    /// [`Self::build`]) nearest to `query` within `radius_m`. Allocation-free.
    pub fn nearest(&self, points: &[Vector2<f64>], query: &Vector2<f64>, radius_m: f64) -> Option<(usize, f64)> {
        let (cx, cy) = cell_of(query, self.cell_m);
        let reach = (radius_m / self.cell_m).ceil() as i32;
        let mut best: Option<(usize, f64)> = None;
        let mut best_d2 = radius_m * radius_m;
        for dy in -reach..=reach {
            for dx in -reach..=reach {
                let b = bucket(cx + dx, cy + dy, self.mask);
                for &i in &self.order[self.start[b] as usize..self.start[b + 1] as usize] {
                    let d2 = (points[i as usize] - query).norm_squared();
                    if d2 <= best_d2 {
                        best_d2 = d2;
                        best = Some((i as usize, d2));
                    }
                }
            }
        }
        best
    }

    /// Calls `f` once with the index of every point of `points` (the slice given to
    /// [`Self::build`]) within `radius_m` of `query`. Allocation-free; the radius spans at
    /// most [`MAX_REACH`] cells each way (more is clamped).
    pub fn for_each_within(
        &self,
        points: &[Vector2<f64>],
        query: &Vector2<f64>,
        radius_m: f64,
        mut f: impl FnMut(usize),
    ) {
        let (cx, cy) = cell_of(query, self.cell_m);
        let reach = ((radius_m / self.cell_m).ceil() as i32).min(MAX_REACH);
        let r2 = radius_m * radius_m;
        // Two cells may share a bucket: each bucket is looked at once.
        let mut seen = [usize::MAX; ((2 * MAX_REACH + 1) * (2 * MAX_REACH + 1)) as usize];
        let mut n_seen = 0;
        for dy in -reach..=reach {
            for dx in -reach..=reach {
                let b = bucket(cx + dx, cy + dy, self.mask);
                if seen[..n_seen].contains(&b) {
                    continue;
                }
                seen[n_seen] = b;
                n_seen += 1;
                for &i in &self.order[self.start[b] as usize..self.start[b + 1] as usize] {
                    if (points[i as usize] - query).norm_squared() <= r2 {
                        f(i as usize);
                    }
                }
            }
        }
    }
}

/// A set of occupied fine cells (open addressing, preallocated), to keep one point per
/// cell when several scans of the same wall are merged.
#[derive(Debug, Clone)]
pub struct CellSet {
    cell_m: f64,
    slots: Vec<u64>,
    used: usize,
}

const EMPTY: u64 = u64::MAX;

impl CellSet {
    /// Room for `capacity` cells `cell_m` wide (the table is twice that, a power of two).
    pub fn new(capacity: usize, cell_m: f64) -> Self {
        Self { cell_m, slots: vec![EMPTY; (2 * capacity.max(1)).next_power_of_two()], used: 0 }
    }

    /// Forgets every cell.
    pub fn clear(&mut self) {
        self.slots.fill(EMPTY);
        self.used = 0;
    }

    /// True when `p`'s cell was not in the set (it is now). A full set (half its table)
    /// takes nothing more and says false.
    pub fn insert(&mut self, p: &Vector2<f64>) -> bool {
        if 2 * self.used >= self.slots.len() {
            return false;
        }
        let (ix, iy) = cell_of(p, self.cell_m);
        let key = (u64::from(ix as u32) << 32) | u64::from(iy as u32);
        let mask = self.slots.len() - 1;
        let mut s = bucket(ix, iy, mask);
        loop {
            match self.slots[s] {
                EMPTY => {
                    self.slots[s] = key;
                    self.used += 1;
                    return true;
                }
                k if k == key => return false,
                _ => s = (s + 1) & mask,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_finds_what_brute_force_finds() {
        // A pseudo-random cloud, including negative coordinates and a tiny table that
        // collides a lot.
        let mut x = 12345u64;
        let mut next = || {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((x >> 33) as f64 / (1u64 << 31) as f64) * 20.0 - 10.0
        };
        let points: Vec<Vector2<f64>> = (0..2000).map(|_| Vector2::new(next(), next())).collect();
        for log2 in [4, 14] {
            let mut grid = NeighbourGrid::new(points.len(), log2, 0.3);
            grid.build(&points);
            for _ in 0..500 {
                let q = Vector2::new(next(), next());
                for radius in [0.1, 0.3, 0.7] {
                    let brute = points
                        .iter()
                        .enumerate()
                        .map(|(i, p)| (i, (p - q).norm_squared()))
                        .filter(|(_, d2)| *d2 <= radius * radius)
                        .min_by(|a, b| a.1.total_cmp(&b.1));
                    let found = grid.nearest(&points, &q, radius);
                    assert_eq!(found.map(|f| f.1), brute.map(|b| b.1), "{q} r {radius} log2 {log2}");
                }
            }
        }
    }

    #[test]
    fn a_cell_set_keeps_one_point_per_cell_and_refuses_when_full() {
        let mut set = CellSet::new(4, 0.1);
        assert!(set.insert(&Vector2::new(0.01, 0.01)));
        assert!(!set.insert(&Vector2::new(0.09, 0.02)), "same cell");
        assert!(set.insert(&Vector2::new(-0.01, 0.01)), "the cell left of it");
        for k in 0..10 {
            set.insert(&Vector2::new(k as f64, 5.0));
        }
        assert!(!set.insert(&Vector2::new(100.0, 100.0)), "full");
        set.clear();
        assert!(set.insert(&Vector2::new(100.0, 100.0)));
    }
}
