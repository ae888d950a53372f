//! 2D scan matching (beyond the paper, issue 15): a revolution, deskewed and levelled into
//! the horizontal plane, is registered against a local submap of recent keyframe scans by
//! point-to-line ICP seeded with the IMU's prediction, and gives the body's x, y and yaw
//! with a covariance from the match's Hessian.
//!
//! Why point-to-line ICP and not a correlative search (Cartographer, Hector): the IMU's
//! prediction over one 25 ms revolution is off by millimetres and a fraction of a degree,
//! well inside ICP's basin, so the search a correlative matcher pays for (a window of
//! translations × rotations over a probability grid) buys nothing here, and the
//! point-to-line residual needs no grid resolution to be accurate. Its Gauss-Newton
//! Hessian `Σ J Jᵀ` is the information of the match: along a featureless corridor every
//! normal is across it, the along-axis eigenvalue is near zero, and the covariance says so.
//! Directions with too little information are not moved by the solver (they stay at the
//! prediction, Zhang et al. 2016's solution remapping) and get a large variance.
//!
//! - [`lines`]: each point's line from its neighbours along the scan.
//! - [`grid`]: nearest neighbours from a hashed grid built by counting sort.
//! - [`Reference`] + [`align_oriented`]: one registration of a scan against reference
//!   points, a point paired with its nearest reference point when their lines agree.
//! - [`ScanMatcher`]: the submap of recent keyframes, and the per-scan entry point. What
//!   stands where at least three keyframes saw through (each keeps its nearest return per
//!   degree of bearing) has moved in since, a person walking by, and is not matched: with
//!   six people walking the simulated corridor one run in ten diverged (62 m) and the end
//!   drift was 6.5 m on average (seeds 1–10); with the test 0.27 m, and without people
//!   0.28 m on seeds 1–20 (0.29 m before). README: "Where scan matching fails".
//!   A standing surface seen for the first time is not in anything's free space.
//!
//! Nothing allocates after [`ScanMatcher::new`] / [`Reference::new`].

pub mod grid;
pub mod lines;

use kestrel_config::{Invalid, Validate, positive};
use kestrel_types::LIDAR_SCAN_CAPACITY;
use nalgebra::{Isometry2, Matrix3, SymmetricEigen, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use grid::{CellSet, NeighbourGrid};

/// Settings of the scan matcher. Every length is in metres, every angle in radians.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScanMatchConfig {
    /// Points nearer to the body than this are ignored (the carrier, the operator), m.
    pub min_range_m: f64,
    /// Points farther than this are ignored (a 0.25° beam is 13 cm wide at 30 m), m.
    pub max_range_m: f64,
    /// Points more than this above or below the LiDAR in the world are not matched, m: a
    /// tilted scan plane reaches the floor or the ceiling, whose cut moves with the body and
    /// would hold it back (a backpack's 17° forward pitch meets a floor 1.5 m down 5 m ahead).
    /// Below, once the estimator knows the floor's height, the limit is 0.15 m above the
    /// floor instead (the estimator's scan-matching path).
    pub max_height_offset_m: f64,
    /// A scan is thinned along the beam order to one point per this spacing, m.
    pub point_spacing_m: f64,
    /// Neighbours within this distance define a point's line, m.
    pub line_radius_m: f64,
    /// Correspondences are searched this far in the first iteration, m.
    pub max_correspondence_m: f64,
    /// ... shrinking by half each iteration down to this, m.
    pub min_correspondence_m: f64,
    /// Residuals beyond this are down-weighted (Huber), m.
    pub huber_m: f64,
    /// Gauss-Newton iterations at most.
    pub max_iterations: usize,
    /// A match needs at least this fraction of the thinned scan paired.
    pub min_matched_fraction: f64,
    /// Keyframes in the submap.
    pub submap_keyframes: usize,
    /// A scan becomes a keyframe when the body moved this far since the last one, m ...
    pub keyframe_distance_m: f64,
    /// ... or turned this much, rad.
    pub keyframe_yaw_rad: f64,
    /// The merged submap keeps one point per square cell this wide, m.
    pub submap_cell_m: f64,
    /// Standard deviations added to the match's own (it cannot know the submap's error,
    /// and the residuals of one scan are correlated): x and y in m, yaw in rad.
    pub floor_sigma: [f64; 3],
    /// Points on horizontal surfaces cut by a tilted scan plane are not matched (their cut
    /// moves with the body; [`crate::horizontal`]). Used by the estimator's scan-matching
    /// path, which knows the points' heights.
    pub exclude_horizontal: bool,
    /// A scan point is left out of the match when at least this many keyframes of the
    /// submap saw through its place (something there now moved in: a person walking by);
    /// 0 turns the test off.
    pub moved_in_keyframes: usize,
    /// ... saw through it by more than this, m, in its direction and the two degrees on
    /// either side: above the range noise of the nearest of those returns, below the depth
    /// of a door's recess, whose step to the flush wall above its lintel a pitched plane
    /// cuts a fixed distance behind the body (see the default's comment).
    pub moved_in_margin_m: f64,
}

impl Default for ScanMatchConfig {
    fn default() -> Self {
        Self {
            min_range_m: 0.3,
            max_range_m: 30.0,
            max_height_offset_m: 1.0,
            point_spacing_m: 0.05,
            line_radius_m: 0.25,
            max_correspondence_m: 0.5,
            min_correspondence_m: 0.15,
            huber_m: 0.05,
            max_iterations: 30,
            min_matched_fraction: 0.3,
            submap_keyframes: 8,
            keyframe_distance_m: 0.3,
            keyframe_yaw_rad: 0.15,
            submap_cell_m: 0.05,
            // The matches' error against the simulator's truth, corridor without stops,
            // seeds 0 and 1 (differences of consecutive matches' errors / √2, at the
            // revolution's end): rms 2.1–2.6 cm in x, 2.2–3.9 cm in y, 0.0028 rad in yaw; the
            // median is 2 mm, so the rms is the slips'. 1 cm and 0.002 rad before.
            floor_sigma: [0.02, 0.02, 0.003],
            exclude_horizontal: true,
            moved_in_keyframes: 3,
            // More than 3σ of the X2's range noise out to 6 m (4 mm + 0.8 mm/m² r²) and of
            // the LD06's (15 mm); less than a door recess's usual 10–15 cm. A plane pitched
            // down ahead climbs behind the body, and crosses a recessed door's lintel a fixed
            // distance back (2.2 m for the simulated walker's 15° and 0.6 m above the LiDAR):
            // there its cut of the side wall steps from the recess to the flush wall above,
            // which stands nearer than where the keyframes, whose plane was lower there, saw
            // the recess. That step moves with the body and held the estimate back, as a cut
            // of a horizontal surface does. 0.3 m (a person's stride) before: corridor without
            // stops 44 → 50 of 50 runs under 1 % (seeds 1–50), 43 → 49 (51–100).
            moved_in_margin_m: 0.1,
        }
    }
}

impl Validate for ScanMatchConfig {
    /// The first key that is out of range, with the reason.
    fn validate(&self) -> Result<(), Invalid> {
        positive(&[
            ("max_range_m", self.max_range_m),
            ("max_height_offset_m", self.max_height_offset_m),
            ("point_spacing_m", self.point_spacing_m),
            ("line_radius_m", self.line_radius_m),
            ("min_correspondence_m", self.min_correspondence_m),
            ("huber_m", self.huber_m),
            ("keyframe_distance_m", self.keyframe_distance_m),
            ("keyframe_yaw_rad", self.keyframe_yaw_rad),
            ("submap_cell_m", self.submap_cell_m),
            ("moved_in_margin_m", self.moved_in_margin_m),
        ])?;
        if !(self.min_range_m >= 0.0 && self.min_range_m < self.max_range_m) {
            return Err(Invalid::new("min_range_m", "must be non-negative and below max_range_m"));
        }
        if !(self.max_correspondence_m >= self.min_correspondence_m && self.max_correspondence_m <= 5.0) {
            return Err(Invalid::new("max_correspondence_m", "must be in [min_correspondence_m, 5]"));
        }
        if !(1..=1000).contains(&self.max_iterations) {
            return Err(Invalid::new("max_iterations", "must be between 1 and 1000"));
        }
        if !(self.min_matched_fraction > 0.0 && self.min_matched_fraction <= 1.0) {
            return Err(Invalid::new("min_matched_fraction", "must be in (0, 1]"));
        }
        if !(1..=64).contains(&self.submap_keyframes) {
            return Err(Invalid::new("submap_keyframes", "must be between 1 and 64"));
        }
        if !self.floor_sigma.iter().all(|s| s.is_finite() && *s > 0.0) {
            return Err(Invalid::new("floor_sigma", "must be three positive numbers"));
        }
        Ok(())
    }
}

/// One registration's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Match {
    /// The scan's frame in the reference's (the submap's: the world's horizontal plane).
    pub reference_from_scan: Isometry2<f64>,
    /// Covariance of (x, y, yaw), m² and rad²: the Hessian's inverse times the residual
    /// variance in the directions the scan fixes, 1 (m² or rad²) in those it does not, plus
    /// [`ScanMatchConfig::floor_sigma`]².
    pub covariance: Matrix3<f64>,
    /// Thinned scan points that found a line within the final correspondence distance.
    pub matched: usize,
    /// Thinned scan points offered.
    pub points: usize,
    /// RMS of the point-to-line residuals of the matched points, m.
    pub rms_m: f64,
    /// Gauss-Newton iterations run.
    pub iterations: usize,
    /// Directions (eigenvectors of the Hessian) the scan could not fix and the solver left
    /// at the seed: 0 in a room, 1 in a featureless corridor.
    pub degenerate_directions: usize,
}

/// Reference points with their line normals, in a neighbour grid.
#[derive(Debug, Clone)]
pub struct Reference {
    points: Vec<Vector2<f64>>,
    normals: Vec<Vector2<f64>>,
    grid: NeighbourGrid,
}

impl Reference {
    /// Room for `capacity` points, bucketed in cells as wide as the largest correspondence
    /// distance of `config` allows to search cheaply.
    pub fn new(capacity: usize, config: &ScanMatchConfig) -> Self {
        // 2^16 buckets: hash collisions stay rare up to tens of thousands of points.
        let cell_m = 0.5 * config.max_correspondence_m.max(config.min_correspondence_m);
        Self {
            points: Vec::with_capacity(capacity),
            normals: Vec::with_capacity(capacity),
            grid: NeighbourGrid::new(capacity, 16, cell_m),
        }
    }

    /// Empties it (call [`Self::build`] after pushing the new points).
    pub fn clear(&mut self) {
        self.points.clear();
        self.normals.clear();
    }

    /// Adds a point with its unit line normal; false when full.
    pub fn push(&mut self, point: Vector2<f64>, normal: Vector2<f64>) -> bool {
        if self.points.len() == self.points.capacity() {
            return false;
        }
        self.points.push(point);
        self.normals.push(normal);
        true
    }

    /// Points held.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when no point is held.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Makes the pushed points searchable.
    pub fn build(&mut self) {
        self.grid.build(&self.points);
    }

    /// The reference made of one scan: `points` (in beam order) thinned and their lines
    /// found, as the matcher does with each scan. For tests and tools that register two
    /// scans; allocates.
    pub fn of_scan(points: &[Vector2<f64>], config: &ScanMatchConfig) -> Self {
        let mut thinned = Vec::with_capacity(points.len());
        let mut normals = Vec::with_capacity(points.len());
        thin(points, config, &mut thinned);
        line_normals(&thinned, config, &mut normals);
        let mut r = Self::new(thinned.len(), config);
        for (p, n) in thinned.iter().zip(&normals) {
            if let Some(n) = n {
                r.push(*p, *n);
            }
        }
        r.build();
        r
    }
}

/// Beams either side of a point that may define its line (after thinning).
const LINE_HALF_WINDOW: usize = 8;

/// A direction of the Hessian with less than this fraction of its largest eigenvalue is
/// not fixed by the scan. Yaw is scaled by [`YAW_LENGTH_M`] first, so the units compare.
const DEGENERATE_FRACTION: f64 = 1e-3;

/// Length that turns yaw into metres for comparing the Hessian's directions: a yaw error
/// moves a point at this range by this much per radian.
const YAW_LENGTH_M: f64 = 1.0;

/// Keeps the points of `scan` (beam order) within the range limits, one per
/// `point_spacing_m` along the scan, in `out` (cleared; allocation-free within capacity).
pub fn thin(scan: &[Vector2<f64>], config: &ScanMatchConfig, out: &mut Vec<Vector2<f64>>) {
    out.clear();
    let spacing2 = config.point_spacing_m * config.point_spacing_m;
    let (lo2, hi2) = (config.min_range_m * config.min_range_m, config.max_range_m * config.max_range_m);
    let mut last: Option<Vector2<f64>> = None;
    for p in scan {
        let r2 = p.norm_squared();
        if !(r2 >= lo2 && r2 <= hi2) || out.len() == out.capacity() {
            continue;
        }
        if last.is_some_and(|l| (p - l).norm_squared() < spacing2) {
            continue;
        }
        out.push(*p);
        last = Some(*p);
    }
}

/// The line normal of each of the thinned points `thinned` (beam order), as the matcher
/// finds them for the submap and for [`align_oriented`]: `None` where no line is. `out` is
/// cleared and filled; allocation-free within its capacity.
pub fn line_normals(thinned: &[Vector2<f64>], config: &ScanMatchConfig, out: &mut Vec<Option<Vector2<f64>>>) {
    lines::normals(thinned, config.line_radius_m, LINE_HALF_WINDOW, out);
}

/// Registers `scan` (points in the scan's frame) against `reference`, starting from
/// `seed` (`reference_from_scan`), each point paired with its nearest reference point
/// ([`align_oriented`] also checks that their lines agree). `None` when too few points pair
/// up. Allocation-free.
pub fn align(
    reference: &Reference,
    scan: &[Vector2<f64>],
    seed: &Isometry2<f64>,
    config: &ScanMatchConfig,
) -> Option<Match> {
    align_oriented(reference, scan, &[], seed, config)
}

/// A scan point's pair is its nearest reference point only when their lines agree within
/// this, in cosine (45°); otherwise the point is left out of that iteration. A tilted plane
/// cuts other surfaces as the body moves: a shelf's side, or the wall beside it, is seen
/// where its front was, and paired with the front's line in the submap it holds the body
/// back (the simulated corridor's shelf: matches 0.2–0.7 m behind the IMU's prediction).
/// Lines of one surface agree within the normals' few degrees of noise. The point is not
/// paired with the nearest agreeing point instead: that is often a parallel surface a door
/// recess away, and the simulated LD06 drone drifted 0.26 m sideways (0.035 m this way).
const MIN_NORMAL_AGREEMENT: f64 = std::f64::consts::FRAC_1_SQRT_2;

/// [`align`] with the scan points' own line normals (`scan_normals[i]` for `scan[i]`, in the
/// scan's frame; empty: none known), which pair only with reference lines that agree
/// (`MIN_NORMAL_AGREEMENT`). Allocation-free.
pub fn align_oriented(
    reference: &Reference,
    scan: &[Vector2<f64>],
    scan_normals: &[Option<Vector2<f64>>],
    seed: &Isometry2<f64>,
    config: &ScanMatchConfig,
) -> Option<Match> {
    let mut pose = Vector3::new(seed.translation.x, seed.translation.y, seed.rotation.angle());
    let mut radius = config.max_correspondence_m;
    let mut iterations = 0;
    let mut degenerate = 0;
    for _ in 0..config.max_iterations {
        iterations += 1;
        let normal = normal_equations(reference, scan, scan_normals, &pose, radius, config.huber_m);
        if (normal.matched as f64) < config.min_matched_fraction * scan.len() as f64 || normal.matched < 3 {
            return None;
        }
        let (step, d) = solve(&normal.hessian, &normal.gradient);
        degenerate = d;
        pose += step;
        let at_finest = radius <= config.min_correspondence_m;
        radius = (0.5 * radius).max(config.min_correspondence_m);
        if at_finest && step.xy().norm() < 1e-4 && step.z.abs() < 1e-5 {
            break;
        }
    }
    let last = normal_equations(reference, scan, scan_normals, &pose, config.min_correspondence_m, config.huber_m);
    if (last.matched as f64) < config.min_matched_fraction * scan.len() as f64 || last.matched < 4 {
        return None;
    }
    let variance = last.weighted_cost / (last.matched - 3) as f64;
    let floor = Vector3::from(config.floor_sigma).map(|s| s * s);
    let covariance = covariance(&last.hessian, variance) + Matrix3::from_diagonal(&floor);
    Some(Match {
        reference_from_scan: Isometry2::new(pose.xy(), pose.z),
        covariance,
        matched: last.matched,
        points: scan.len(),
        rms_m: (last.cost / last.matched as f64).sqrt(),
        iterations,
        degenerate_directions: degenerate,
    })
}

struct Normal {
    hessian: Matrix3<f64>,
    gradient: Vector3<f64>,
    matched: usize,
    cost: f64,
    weighted_cost: f64,
}

/// The Gauss-Newton normal equations of the point-to-line residuals
/// `r = n · (R p + t − q)` at `pose` (x, y, yaw).
fn normal_equations(
    reference: &Reference,
    scan: &[Vector2<f64>],
    scan_normals: &[Option<Vector2<f64>>],
    pose: &Vector3<f64>,
    radius: f64,
    huber: f64,
) -> Normal {
    let (s, c) = pose.z.sin_cos();
    let t = pose.xy();
    let turn = |v: &Vector2<f64>| Vector2::new(c * v.x - s * v.y, s * v.x + c * v.y);
    let mut out =
        Normal { hessian: Matrix3::zeros(), gradient: Vector3::zeros(), matched: 0, cost: 0.0, weighted_cost: 0.0 };
    for (i, p) in scan.iter().enumerate() {
        let rotated = turn(p);
        let moved = rotated + t;
        let Some((j, _)) = reference.grid.nearest(&reference.points, &moved, radius) else { continue };
        let n = reference.normals[j];
        if scan_normals.get(i).copied().flatten().is_some_and(|own| n.dot(&turn(&own)).abs() < MIN_NORMAL_AGREEMENT) {
            continue;
        }
        let r = n.dot(&(moved - reference.points[j]));
        // d(R p)/dyaw is R p turned by 90°.
        let jac = Vector3::new(n.x, n.y, n.y * rotated.x - n.x * rotated.y);
        let w = if r.abs() <= huber { 1.0 } else { huber / r.abs() };
        out.hessian += (w * jac) * jac.transpose();
        out.gradient += jac * (w * r);
        out.matched += 1;
        out.cost += r * r;
        out.weighted_cost += w * r * r;
    }
    out
}

fn scaled(h: &Matrix3<f64>) -> Matrix3<f64> {
    let s = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 1.0 / YAW_LENGTH_M));
    s * h * s
}

/// The Gauss-Newton step `−H⁻¹ g` in the directions the Hessian fixes (none in the
/// others), and how many it did not.
fn solve(hessian: &Matrix3<f64>, gradient: &Vector3<f64>) -> (Vector3<f64>, usize) {
    let s = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 1.0 / YAW_LENGTH_M));
    let eig = SymmetricEigen::new(scaled(hessian));
    let largest = eig.eigenvalues.max();
    let g = s * gradient;
    let mut step = Vector3::zeros();
    let mut degenerate = 0;
    for i in 0..3 {
        let (l, v) = (eig.eigenvalues[i], eig.eigenvectors.column(i));
        if !(l > DEGENERATE_FRACTION * largest) {
            degenerate += 1;
            continue;
        }
        step -= v * (v.dot(&g) / l);
    }
    (s * step, degenerate)
}

/// Variance given to a direction the scan does not fix (m², or rad² · [`YAW_LENGTH_M`]²):
/// the match says nothing there, and a filter fusing it keeps its own prediction.
const DEGENERATE_VARIANCE: f64 = 1.0;

/// The covariance `σ² H⁻¹` in the directions the Hessian fixes, [`DEGENERATE_VARIANCE`]
/// in the others.
fn covariance(hessian: &Matrix3<f64>, variance: f64) -> Matrix3<f64> {
    let s = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 1.0 / YAW_LENGTH_M));
    let eig = SymmetricEigen::new(scaled(hessian));
    let largest = eig.eigenvalues.max();
    let mut c = Matrix3::zeros();
    for i in 0..3 {
        let (l, v) = (eig.eigenvalues[i], eig.eigenvectors.column(i));
        let var = if l > DEGENERATE_FRACTION * largest { variance / l } else { DEGENERATE_VARIANCE };
        c += v * v.transpose() * var;
    }
    s * c * s
}

/// One keyframe of the submap: its thinned points and normals in the world plane, and
/// what it saw through: its origin and, per [`FREE_BINS`]th of a turn, the nearest of its
/// points in that direction (0: none, nothing known there).
#[derive(Debug, Clone)]
struct Keyframe {
    points: Vec<Vector2<f64>>,
    normals: Vec<Vector2<f64>>,
    origin: Vector2<f64>,
    free_m: Vec<f32>,
}

/// Directions of a keyframe's free-space image: a degree each (an X2 revolution has a
/// beam every 0.72°, an LD06's every 0.8°).
const FREE_BINS: usize = 360;

fn free_bin(d: &Vector2<f64>) -> usize {
    let turn = d.y.atan2(d.x).rem_euclid(std::f64::consts::TAU) / std::f64::consts::TAU;
    ((turn * FREE_BINS as f64) as usize).min(FREE_BINS - 1)
}

impl Keyframe {
    /// True when this keyframe saw through world point `w`: its nearest return in that
    /// direction, and in the two degrees on either side, was `margin_m` farther. (With one
    /// degree on either side, the simulated corridor's pillar and cabinet corners passed for
    /// moved in: 1–5 points a run, where keyframes placed a few centimetres apart had rays
    /// grazing past them.)
    fn saw_through(&self, w: &Vector2<f64>, margin_m: f64) -> bool {
        let d = w - self.origin;
        let range = d.norm();
        let b = free_bin(&d);
        // An unknown direction holds 0, never farther than the point.
        [FREE_BINS - 2, FREE_BINS - 1, 0, 1, 2]
            .iter()
            .all(|&o| f64::from(self.free_m[(b + o) % FREE_BINS]) > range + margin_m)
    }
}

/// The local submap and the per-scan matching. See the module documentation.
#[derive(Debug, Clone)]
pub struct ScanMatcher {
    config: ScanMatchConfig,
    keyframes: Vec<Keyframe>,
    /// Index of the newest keyframe, and how many are filled.
    newest: usize,
    filled: usize,
    last_keyframe: Option<Isometry2<f64>>,
    reference: Reference,
    cells: CellSet,
    thinned: Vec<Vector2<f64>>,
    normals: Vec<Option<Vector2<f64>>>,
    moved_in: u64,
    free_m: Vec<f32>,
}

impl ScanMatcher {
    /// Allocates the submap and the scratch.
    pub fn new(config: ScanMatchConfig) -> Self {
        let n = config.submap_keyframes;
        let keyframe = || Keyframe {
            points: Vec::with_capacity(LIDAR_SCAN_CAPACITY),
            normals: Vec::with_capacity(LIDAR_SCAN_CAPACITY),
            origin: Vector2::zeros(),
            free_m: vec![0.0; FREE_BINS],
        };
        Self {
            keyframes: (0..n).map(|_| keyframe()).collect(),
            newest: 0,
            filled: 0,
            last_keyframe: None,
            reference: Reference::new(n * LIDAR_SCAN_CAPACITY, &config),
            cells: CellSet::new(n * LIDAR_SCAN_CAPACITY, config.submap_cell_m),
            thinned: Vec::with_capacity(LIDAR_SCAN_CAPACITY),
            normals: Vec::with_capacity(LIDAR_SCAN_CAPACITY),
            moved_in: 0,
            free_m: vec![0.0; FREE_BINS],
            config,
        }
    }

    /// The configuration in use.
    pub fn config(&self) -> &ScanMatchConfig {
        &self.config
    }

    /// Forgets the submap (after a gap the IMU cannot bridge).
    pub fn reset(&mut self) {
        self.filled = 0;
        self.last_keyframe = None;
        self.reference.clear();
        self.reference.build();
    }

    /// Points in the submap.
    pub fn submap_len(&self) -> usize {
        self.reference.len()
    }

    /// Takes one scan (points in the levelled body frame at the scan's reference time, in
    /// beam order) and registers it against the submap, seeded with `predicted`
    /// (`world_from_body` in the plane). `None` before the first keyframe or when the
    /// match fails. Call [`Self::insert`] with the fused pose afterwards. Allocation-free.
    pub fn match_scan(&mut self, scan: &[Vector2<f64>], predicted: &Isometry2<f64>) -> Option<Match> {
        thin(scan, &self.config, &mut self.thinned);
        line_normals(&self.thinned, &self.config, &mut self.normals);
        self.moved_in = 0;
        if self.config.moved_in_keyframes > 0 {
            // What this scan sees through, from every point (those left out below too: a
            // person hides what is behind them), for the keyframe it may become.
            self.free_m.fill(0.0);
            for p in scan {
                let d = predicted.rotation * p;
                let (b, r) = (free_bin(&d), d.norm() as f32);
                let free = &mut self.free_m[b];
                if *free == 0.0 || r < *free {
                    *free = r;
                }
            }
        }
        if self.reference.is_empty() {
            return None;
        }
        self.leave_out_moved_in(predicted);
        align_oriented(&self.reference, &self.thinned, &self.normals, predicted, &self.config)
    }

    /// Points moved in since the last scans: what stands where at least
    /// `moved_in_keyframes` keyframes saw through (a person walking by, a door swung in) is
    /// not matched, nor kept in a keyframe. A standing surface seen for the first time is
    /// never in free space; nor is anything a keyframe did not see past. Counted in
    /// [`Self::moved_in`]. Allocation-free.
    fn leave_out_moved_in(&mut self, predicted: &Isometry2<f64>) {
        let need = self.config.moved_in_keyframes;
        if need == 0 || self.filled < need {
            return;
        }
        let k = self.keyframes.len();
        let (keyframes, newest, filled) = (&self.keyframes, self.newest, self.filled);
        let margin = self.config.moved_in_margin_m;
        let mut kept = 0;
        for i in 0..self.thinned.len() {
            let w = (predicted * nalgebra::Point2::from(self.thinned[i])).coords;
            let seen_through =
                (0..filled).filter(|age| keyframes[(newest + k - age) % k].saw_through(&w, margin)).take(need).count();
            if seen_through < need {
                self.thinned[kept] = self.thinned[i];
                self.normals[kept] = self.normals[i];
                kept += 1;
            }
        }
        self.moved_in = (self.thinned.len() - kept) as u64;
        self.thinned.truncate(kept);
        self.normals.truncate(kept);
    }

    /// Points of the last scan left out as moved in ([`Self::match_scan`]).
    pub fn moved_in(&self) -> u64 {
        self.moved_in
    }

    /// Makes the scan last given to [`Self::match_scan`] a keyframe at `world_from_body`
    /// when the body moved or turned enough since the last one (or there is none yet), and
    /// rebuilds the submap. True when it did. Allocation-free.
    pub fn insert(&mut self, world_from_body: &Isometry2<f64>) -> bool {
        if let Some(last) = self.last_keyframe {
            let delta = last.inverse() * world_from_body;
            if delta.translation.vector.norm() < self.config.keyframe_distance_m
                && delta.rotation.angle().abs() < self.config.keyframe_yaw_rad
            {
                return false;
            }
        }
        let slot = if self.filled == 0 { 0 } else { (self.newest + 1) % self.keyframes.len() };
        let kf = &mut self.keyframes[slot];
        kf.points.clear();
        kf.normals.clear();
        kf.origin = world_from_body.translation.vector;
        kf.free_m.copy_from_slice(&self.free_m);
        for (p, n) in self.thinned.iter().zip(&self.normals) {
            if let Some(n) = n {
                kf.points.push((world_from_body * nalgebra::Point2::from(*p)).coords);
                kf.normals.push(world_from_body.rotation * n);
            }
        }
        self.newest = slot;
        self.filled = (self.filled + 1).min(self.keyframes.len());
        self.last_keyframe = Some(*world_from_body);
        self.rebuild();
        true
    }

    /// The submap from the keyframes, newest first, one point per fine cell.
    fn rebuild(&mut self) {
        self.reference.clear();
        self.cells.clear();
        let k = self.keyframes.len();
        for age in 0..self.filled {
            let kf = &self.keyframes[(self.newest + k - age) % k];
            for (p, n) in kf.points.iter().zip(&kf.normals) {
                if self.cells.insert(p) {
                    self.reference.push(*p, *n);
                }
            }
        }
        self.reference.build();
    }
}

#[cfg(test)]
mod tests;
