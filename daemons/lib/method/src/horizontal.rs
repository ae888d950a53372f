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
//! That test needs the trajectory the points were placed with to be right, and it is not
//! while the cut holds the body back: the estimate then stands still, the cuts of the top
//! pile up in one line in the world, and the patch is a line (the simulated corridor's shelf
//! top 1.1 m ahead drew matches 0.7–1.2 m behind the truth, and a door recess's 12 cm
//! lintel behind the body is too narrow a patch to be found at all). So a second test asks
//! what does not depend on the trajectory, only on the motion ([`Sweep`]): a level cut
//! across the direction of travel at the height of earlier revolutions' points at its place.
//! A wall across the travel is cut ever higher or lower as the body moves (by the plane's
//! slope times the travel between two stored revolutions), a horizontal top at the same
//! height wherever the estimate puts it. The test is made only when that climb is more than
//! twice the height band, so that a wall across cannot pass for a top.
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
/// A cut moves with the body when this many earlier points near it lie within
/// [`MAX_FLATNESS_M`] of its height.
const MIN_LEVEL_NEIGHBOURS: usize = MIN_NEIGHBOURS;
/// ... and its line (through the points beside it in the beam order, each within this, m)
/// is across the travel: its normal within 60° of the velocity.
const MAX_LINE_GAP_M: f64 = 0.15;
/// See [`MAX_LINE_GAP_M`]: the cosine of 60°.
const MIN_NORMAL_ALONG_TRAVEL: f64 = 0.5;

/// The body's motion in the horizontal plane, for the test that does not trust the
/// trajectory (module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sweep {
    /// The body's horizontal velocity, m/s.
    pub velocity_m_s: Vector2<f64>,
    /// How fast the scan plane's cut of a wall across the travel climbs or sinks: the
    /// plane's height gradient in the horizontal dotted with the velocity, m/s (0 for a
    /// level plane or a body at rest).
    pub climb_m_s: f64,
}

impl Sweep {
    /// The sweep of a scan plane with unit normal `plane_normal` (world frame) moving at
    /// `velocity_m_s`.
    pub fn of_plane(plane_normal: &Vector3<f64>, velocity_m_s: Vector2<f64>) -> Self {
        // The plane n·x = c has height z = (c − n_x x − n_y y) / n_z.
        let climb_m_s = if plane_normal.z.abs() > 1e-6 {
            (plane_normal.xy() / plane_normal.z).dot(&velocity_m_s).abs()
        } else {
            0.0
        };
        Self { velocity_m_s, climb_m_s }
    }
}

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
    /// world `points` (in beam order), ending at `t_ns` with the LiDAR `lidar_z_m` high and
    /// the body moving as `sweep` says, lie on a horizontal surface; then keeps the
    /// looked-at points as neighbours for the next revolutions. `horizontal` must have room
    /// for `points` (no allocation then).
    pub fn classify(
        &mut self,
        t_ns: u64,
        lidar_z_m: f64,
        sweep: &Sweep,
        points: &[Vector3<f64>],
        horizontal: &mut Vec<bool>,
    ) {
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
        // A wall across the travel is cut this much higher or lower in each stored
        // revolution than in the one before: only then can a cut at an earlier height be told
        // from it.
        let stored_gap_s = self.stored_ns.map_or(0.0, |s| t_ns.saturating_sub(s) as f64 * 1e-9).max(STORE_INTERVAL_S);
        let sweeping = sweep.climb_m_s * stored_gap_s >= 2.0 * MAX_FLATNESS_M;
        // A point within STORE_SPACING_M of the last one looked at (the beams are in order)
        // takes its verdict.
        let mut last: Option<(Vector3<f64>, bool)> = None;
        for (k, p) in points.iter().enumerate() {
            let verdict = match last {
                _ if (p.z - lidar_z_m).abs() <= MIN_OFFSET_M => false,
                Some((l, v)) if (p - l).norm() < STORE_SPACING_M => v,
                _ => {
                    // One search of the neighbourhood serves both tests.
                    let (patch, level) = self.neighbourhood(p);
                    let v = patch
                        || (sweeping && level >= MIN_LEVEL_NEIGHBOURS && across_travel(points, k, &sweep.velocity_m_s));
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

    /// The earlier points within [`RADIUS_M`] of `p`: whether they and `p` lie on a flat
    /// horizontal patch (the first test), and how many are within [`MAX_FLATNESS_M`] of its
    /// height (for the second).
    fn neighbourhood(&self, p: &Vector3<f64>) -> (bool, usize) {
        let (mut n, mut sum, mut sum_sq) = (1usize, *p, p * p.transpose());
        let mut level = 0;
        self.grid.for_each_within(&self.xy, &p.xy(), RADIUS_M, |i| {
            let dz = (self.z[i] - p.z).abs();
            if dz <= RADIUS_M {
                let w = Vector3::new(self.xy[i].x, self.xy[i].y, self.z[i]);
                n += 1;
                sum += w;
                sum_sq += w * w.transpose();
                level += usize::from(dz <= MAX_FLATNESS_M);
            }
        });
        if n < MIN_NEIGHBOURS + 1 {
            return (false, level);
        }
        let mean = sum / n as f64;
        let cov: Matrix3<f64> = sum_sq / n as f64 - mean * mean.transpose();
        let eigen = SymmetricEigen::new(cov);
        let mut order = [0usize, 1, 2];
        order.sort_unstable_by(|&a, &b| eigen.eigenvalues[a].total_cmp(&eigen.eigenvalues[b]));
        let (smallest, second) = (eigen.eigenvalues[order[0]], eigen.eigenvalues[order[1]]);
        let normal = eigen.eigenvectors.column(order[0]);
        let patch = second >= MIN_SPREAD_M.powi(2)
            && smallest <= MAX_FLATNESS_M.powi(2)
            && normal.z.abs() >= MAX_NORMAL_TILT_RAD.cos();
        (patch, level)
    }
}

/// The second test's line (module documentation): `points[k]` and the points beside it in
/// the beam order lie on a line across the travel.
fn across_travel(points: &[Vector3<f64>], k: usize, velocity: &Vector2<f64>) -> bool {
    let p = points[k];
    // The line through the points beside it (one at a line's end).
    let near = |i: Option<usize>| i.and_then(|i| points.get(i)).filter(|q| (*q - p).norm() <= MAX_LINE_GAP_M);
    let (a, b) = (near(k.checked_sub(1)).unwrap_or(&p), near(Some(k + 1)).unwrap_or(&p));
    let along = (b - a).xy();
    if along.norm_squared() < 1e-12 {
        return false;
    }
    let normal = Vector2::new(-along.y, along.x);
    normal.dot(velocity).abs() >= MIN_NORMAL_ALONG_TRAVEL * normal.norm() * velocity.norm()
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
            cuts.classify(u64::from(k) * 100_000_000, 0.0, &Sweep::default(), &points, &mut flags);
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

    /// The 15°-pitched plane's normal and a walk at 1.2 m/s along x.
    fn walking() -> Sweep {
        Sweep::of_plane(&walking_normal(), Vector2::new(1.2, 0.0))
    }

    #[test]
    fn the_sweep_of_a_pitched_plane_is_its_slope_times_the_speed() {
        assert!((walking().climb_m_s - 1.2 * SLOPE).abs() < 1e-12);
        let level = Sweep::of_plane(&Vector3::z(), Vector2::new(1.2, 0.0));
        assert_eq!(level.climb_m_s, 0.0);
        // Walking along the pitch axis, a wall across is cut at one height.
        let sideways = Sweep::of_plane(&walking_normal(), Vector2::new(0.0, 1.2));
        assert!(sideways.climb_m_s.abs() < 1e-12);
    }

    fn walking_normal() -> Vector3<f64> {
        let pitch = 15f64.to_radians();
        Vector3::new(pitch.sin(), 0.0, pitch.cos())
    }

    /// One revolution as the estimate places it when it is held `lag` behind the truth:
    /// the points keep their true heights and shift by `-lag` along x.
    fn held_back(x: f64, lag: f64) -> Vec<Vector3<f64>> {
        revolution(x).into_iter().map(|p| p - Vector3::new(lag, 0.0, 0.0)).collect()
    }

    /// Flags of the top, the wall across and the side wall over the walk of
    /// [`a_top_that_holds_the_estimate_back_is_found_by_its_height_and_a_wall_across_is_not`]
    /// under `sweep`: (top points, top flagged, across flagged, side flagged).
    fn held_back_walk(sweep: &Sweep) -> (usize, usize, usize, usize) {
        let mut cuts = HorizontalCuts::default();
        let mut flags = Vec::with_capacity(1024);
        let mut counts = (0, 0, 0, 0);
        let first_on_top = 2.0 - 0.4 / SLOPE;
        for k in 0..12u32 {
            let x = 0.2 * f64::from(k);
            let points = held_back(x, (x - first_on_top).max(0.0));
            cuts.classify(u64::from(k) * 166_666_667, 0.0, sweep, &points, &mut flags);
            for (p, &h) in points.iter().zip(&flags) {
                if (p.z + 0.4).abs() < 1e-9 && p.y < 0.0 {
                    counts.0 += 1;
                    counts.1 += usize::from(h);
                } else if (p.y - 1.0).abs() < 1e-9 {
                    counts.3 += usize::from(h);
                } else {
                    counts.2 += usize::from(h);
                }
            }
        }
        counts
    }

    #[test]
    fn a_top_that_holds_the_estimate_back_is_found_by_its_height_and_a_wall_across_is_not() {
        // 6 revolutions a second at 1.2 m/s; from the first revolution on the top the
        // estimate stands still (as matches on the top's cut would hold it).
        let (tops, top_flagged, across, side) = held_back_walk(&walking());
        let (_, top_by_patch, across_by_patch, side_by_patch) = held_back_walk(&Sweep::default());
        // The first revolution on the top has no earlier cut at its height; every later one
        // is flagged, though the estimate piles them in one line, which the patch test
        // alone takes for a line.
        assert!(tops >= 60 && top_flagged + 20 >= tops, "{top_flagged} of {tops}");
        assert!(top_by_patch * 2 < tops, "{top_by_patch} of {tops} by the patch alone");
        // The level-cut test adds nothing on the walls (the wall across, held back, sweeps a
        // 15° slope in the estimate's world, which the patch test takes for a top).
        assert_eq!((across, side, side_by_patch), (across_by_patch, 0, 0));
    }

    #[test]
    fn a_level_plane_and_a_body_at_rest_flag_nothing() {
        let mut cuts = HorizontalCuts::default();
        let mut flags = Vec::with_capacity(1024);
        for k in 0..20u32 {
            // Level: a wall along y = 1 at the LiDAR's height, walked along.
            let x = 0.12 * f64::from(k);
            let level: Vec<_> = (0..100).map(|j| Vector3::new(x + 0.03 * f64::from(j), 1.0, 0.001)).collect();
            cuts.classify(u64::from(k) * 100_000_000, 0.0, &Sweep::default(), &level, &mut flags);
            assert!(flags.iter().all(|&h| !h));
        }
        let mut cuts = HorizontalCuts::default();
        for k in 0..20u32 {
            // At rest before the cabinet: the same line again and again.
            let points = revolution(1.5);
            cuts.classify(u64::from(k) * 100_000_000, 0.0, &Sweep::default(), &points, &mut flags);
            assert!(flags.iter().all(|&h| !h), "revolution {k}");
        }
    }
}
