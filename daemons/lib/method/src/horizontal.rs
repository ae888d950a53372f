//! Horizontal surfaces cut by a tilted scan plane, found so that scan matching can leave
//! them out (issue 15). A plane pitched forward cuts a table, shelf or cabinet top in a line
//! a fixed distance ahead of the body: the line moves with the body, so matched against the
//! submap it holds the body back (the simulated corridor's scan matching slid 2.5 m back
//! past a 1.1 m cabinet whose top a 15° plane cuts 1.5 m ahead). A wall's cut does not move.
//!
//! Over the revolutions of the last [`WINDOW_S`] the cuts of a horizontal top sweep over it,
//! so a point's neighbours (within [`RADIUS_M`], earlier revolutions, ten a second at most,
//! thinned) lie on a flat,
//! horizontal patch; a wall's lie on a vertical patch (a tilted plane cuts it at other
//! heights as the body moves) or on a line (a level plane, or a body at rest): the smallest
//! spread of the neighbourhood's covariance is then not vertical, or the patch is not two-
//! dimensional, and the point is kept. Only points more than [`MIN_OFFSET_M`] above or below
//! the LiDAR are looked at: a level scan plane cuts no horizontal surface, and costs nothing.
//!
//! Pure and allocation-free per revolution: buffers are sized at construction.

use std::collections::VecDeque;

use nalgebra::{Matrix3, SymmetricEigen, Vector2, Vector3};

use crate::scan_match::grid::NeighbourGrid;

/// The revolutions of this long a past are the neighbourhoods, s.
pub const WINDOW_S: f64 = 1.0;
/// Neighbours are the earlier points within this, m: more than a revolution's walk (0.2 m
/// at 1.2 m/s and 6 Hz), so that the cut of the revolution before is among them.
pub const RADIUS_M: f64 = 0.3;
/// Points nearer than this to the LiDAR's height are not looked at, m.
pub const MIN_OFFSET_M: f64 = 0.1;
/// Fewest neighbours for a verdict.
const MIN_NEIGHBOURS: usize = 8;
/// A patch is two-dimensional when its second spread (standard deviation) is this, m ...
const MIN_SPREAD_M: f64 = 0.05;
/// ... flat when its smallest is at most this, m ...
const MAX_FLATNESS_M: f64 = 0.015;
/// ... and horizontal when its normal is within this of the vertical, rad (25°).
const MAX_NORMAL_TILT_RAD: f64 = 0.436;
/// A revolution's points become neighbours only this long after the last that did, s: ten
/// a second at most, whatever the LiDAR's rate (a 40 Hz LiDAR's revolutions 3 cm apart add
/// cost, not information).
const STORE_INTERVAL_S: f64 = 0.1;
/// ... and thinned along the beams to one per this spacing, m.
const STORE_SPACING_M: f64 = 0.03;
/// Earlier points held at most.
const RECENT_CAPACITY: usize = 16_384;

/// Finds the points of a revolution that lie on horizontal surfaces; see the module
/// documentation.
#[derive(Debug, Clone)]
pub struct HorizontalCuts {
    recent: VecDeque<(u64, Vector3<f64>)>,
    /// When a revolution's points were last kept.
    stored_ns: Option<u64>,
    /// `recent` changed since the grid was built.
    dirty: bool,
    xy: Vec<Vector2<f64>>,
    z: Vec<f64>,
    grid: NeighbourGrid,
}

impl Default for HorizontalCuts {
    fn default() -> Self {
        Self {
            recent: VecDeque::with_capacity(RECENT_CAPACITY),
            stored_ns: None,
            dirty: false,
            xy: Vec::with_capacity(RECENT_CAPACITY),
            z: Vec::with_capacity(RECENT_CAPACITY),
            grid: NeighbourGrid::new(RECENT_CAPACITY, 15, RADIUS_M),
        }
    }
}

impl HorizontalCuts {
    /// Marks in `horizontal` (one flag per point, cleared first) which of the revolution's
    /// world `points`, ending at `t_ns` with the LiDAR `lidar_z_m` high, lie on a horizontal
    /// surface; then keeps the looked-at points as neighbours for the next revolutions.
    /// `horizontal` must have room for `points` (no allocation then).
    pub fn classify(&mut self, t_ns: u64, lidar_z_m: f64, points: &[Vector3<f64>], horizontal: &mut Vec<bool>) {
        let horizon = t_ns.saturating_sub((WINDOW_S * 1e9) as u64);
        while self.recent.front().is_some_and(|&(t, _)| t < horizon) {
            self.recent.pop_front();
            self.dirty = true;
        }
        if self.dirty {
            self.xy.clear();
            self.z.clear();
            for (_, w) in &self.recent {
                self.xy.push(w.xy());
                self.z.push(w.z);
            }
            self.grid.build(&self.xy);
            self.dirty = false;
        }
        horizontal.clear();
        // A point within STORE_SPACING_M of the last one looked at (the beams are in order)
        // takes its verdict.
        let mut last: Option<(Vector3<f64>, bool)> = None;
        for p in points {
            let verdict = match last {
                _ if (p.z - lidar_z_m).abs() <= MIN_OFFSET_M => false,
                Some((l, v)) if (p - l).norm() < STORE_SPACING_M => v,
                _ => {
                    let v = self.on_horizontal_patch(p);
                    last = Some((*p, v));
                    v
                }
            };
            horizontal.push(verdict);
        }
        if self.stored_ns.is_some_and(|s| t_ns < s + (STORE_INTERVAL_S * 1e9) as u64) {
            return;
        }
        self.stored_ns = Some(t_ns);
        self.dirty = true;
        let mut last: Option<Vector3<f64>> = None;
        for p in points.iter().filter(|p| (p.z - lidar_z_m).abs() > MIN_OFFSET_M) {
            if last.is_some_and(|l| (p - l).norm() < STORE_SPACING_M) {
                continue;
            }
            last = Some(*p);
            if self.recent.len() == self.recent.capacity() {
                self.recent.pop_front();
            }
            self.recent.push_back((t_ns, *p));
        }
    }

    fn on_horizontal_patch(&self, p: &Vector3<f64>) -> bool {
        let (mut n, mut sum, mut sum_sq) = (1usize, *p, p * p.transpose());
        self.grid.for_each_within(&self.xy, &p.xy(), RADIUS_M, |i| {
            if (self.z[i] - p.z).abs() <= RADIUS_M {
                let w = Vector3::new(self.xy[i].x, self.xy[i].y, self.z[i]);
                n += 1;
                sum += w;
                sum_sq += w * w.transpose();
            }
        });
        if n < MIN_NEIGHBOURS + 1 {
            return false;
        }
        let mean = sum / n as f64;
        let cov: Matrix3<f64> = sum_sq / n as f64 - mean * mean.transpose();
        let eigen = SymmetricEigen::new(cov);
        let mut order = [0usize, 1, 2];
        order.sort_unstable_by(|&a, &b| eigen.eigenvalues[a].total_cmp(&eigen.eigenvalues[b]));
        let (smallest, second) = (eigen.eigenvalues[order[0]], eigen.eigenvalues[order[1]]);
        let normal = eigen.eigenvectors.column(order[0]);
        second >= MIN_SPREAD_M.powi(2)
            && smallest <= MAX_FLATNESS_M.powi(2)
            && normal.z.abs() >= MAX_NORMAL_TILT_RAD.cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SLOPE: f64 = 0.267_949_192_431_122_7; // tan 15°

    /// One revolution of a 15°-pitched plane from a LiDAR at the origin's height and `x`:
    /// a cabinet top 0.4 m below at x ∈ [2, 3] (its cut 1.49 m ahead), a wall along y = 1
    /// (cut in a sloping line) and a wall across at x = 6 (cut in a level line).
    fn revolution(x: f64) -> Vec<Vector3<f64>> {
        let mut points = Vec::new();
        let top = x + 0.4 / SLOPE;
        if (2.0..=3.0).contains(&top) {
            points.extend((0..20).map(|k| Vector3::new(top, -0.8 + 0.02 * f64::from(k), -0.4)));
        }
        points.extend((0..100).map(|k| {
            let ahead = 0.5 + 0.03 * f64::from(k);
            Vector3::new(x + ahead, 1.0, -ahead * SLOPE)
        }));
        points.extend((0..40).map(|k| Vector3::new(6.0, -1.0 + 0.05 * f64::from(k), -(6.0 - x) * SLOPE)));
        points
    }

    #[test]
    fn a_cabinet_top_cut_while_walking_is_horizontal_and_the_walls_are_not() {
        let mut cuts = HorizontalCuts::default();
        let mut flags = Vec::with_capacity(1024);
        let (mut tops, mut top_flagged, mut walls_flagged) = (0, 0, 0);
        // 1.2 m/s, 10 revolutions a second.
        for k in 0..30u32 {
            let x = 0.12 * f64::from(k);
            let points = revolution(x);
            cuts.classify(u64::from(k) * 100_000_000, 0.0, &points, &mut flags);
            for (p, &h) in points.iter().zip(&flags) {
                if (p.z + 0.4).abs() < 1e-9 && p.y < 0.0 {
                    tops += 1;
                    top_flagged += usize::from(h);
                } else {
                    walls_flagged += usize::from(h);
                }
            }
        }
        assert_eq!(walls_flagged, 0);
        // The first revolution that reaches the top is a line; the later ones are flagged.
        assert!(tops >= 100 && top_flagged + 40 >= tops, "{top_flagged} of {tops}");
    }

    #[test]
    fn a_level_plane_and_a_body_at_rest_flag_nothing() {
        let mut cuts = HorizontalCuts::default();
        let mut flags = Vec::with_capacity(1024);
        for k in 0..20u32 {
            // Level: a wall along y = 1 at the LiDAR's height, walked along.
            let x = 0.12 * f64::from(k);
            let level: Vec<_> = (0..100).map(|j| Vector3::new(x + 0.03 * f64::from(j), 1.0, 0.001)).collect();
            cuts.classify(u64::from(k) * 100_000_000, 0.0, &level, &mut flags);
            assert!(flags.iter().all(|&h| !h));
        }
        let mut cuts = HorizontalCuts::default();
        for k in 0..20u32 {
            // At rest before the cabinet: the same line again and again.
            let points = revolution(1.5);
            cuts.classify(u64::from(k) * 100_000_000, 0.0, &points, &mut flags);
            assert!(flags.iter().all(|&h| !h), "revolution {k}");
        }
    }
}
