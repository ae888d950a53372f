//! The estimator's `correction = "scan-matching"` path (issue 15): the IMU drives the
//! [`Eskf`], each revolution is deskewed with the filter's own trajectory, levelled with its
//! tilt, matched against the submap ([`ScanMatcher`]) and fused; the standstill detector's
//! verdict is a zero-velocity update of the same filter. A filter does not revise its past,
//! so every sample is final when it is made: `pose/corrected` is the filtered trajectory,
//! and each scan's points are placed as soon as the trajectory covers them.
//!
//! Levelling: a point is moved into the world with the pose at its own time (tilt included)
//! and then expressed in the horizontal frame at the body's latest position and yaw. A
//! tilted scan plane therefore cuts walls at another height, which is harmless for vertical
//! walls, but it sees the floor or the ceiling as a "wall" when it tilts far enough (a
//! drone's 20° at 5 m range reaches 1.8 m up or down), and those points match nothing.
//!
//! Those below the LiDAR go to the [`FloorDetector`]: where a revolution cuts the floor,
//! the mean height of its floor points is a measurement of the filter's z ([`Eskf::floor`]).
//! The floor's height is the first one seen, and stays: one storey, level (a floor found at
//! another height, a step, a table top, is refused by the filter's gate while its height is
//! known well). A horizontal scan plane sees no floor: z then stays the IMU's.

use kestrel_types::{LIDAR_SCAN_CAPACITY, LidarScan, RangeSample};
use nalgebra::{Isometry2, Isometry3, Translation3, UnitQuaternion, Vector2, Vector3};

use crate::eskf::{self, Eskf, EskfConfig, EskfState};
use crate::floor::{FloorConfig, FloorDetector};
use crate::horizontal::{HorizontalCuts, Sweep};
use crate::integrator::TrajectorySample;
use crate::projection::{self, ProjectionConfig};
use crate::rangefinder::{FloorFromRange, RangeConfig};
use crate::scan_match::{Match, ScanMatchConfig, ScanMatcher};

/// Filtered samples held for deskewing and placing scans: a few seconds at any IMU rate.
const HISTORY: usize = 8192;
/// Samples kept when the history is trimmed: more than a revolution and the input stage's
/// wait for the IMU at 1 kHz.
const KEEP: usize = 2048;
/// Consecutive scans without an accepted match after which the submap starts over at the
/// filter's pose (the device left it, or it was built wrong).
const MAX_FAILURES: u32 = 20;
/// A standstill's zero-velocity update applies to samples whose specific force is within
/// this of gravity and whose rate is below [`ZUPT_MAX_RATE_RAD_S`]: the LiDAR decides a
/// start late, and the samples of a walk's first step must not be held at zero.
const ZUPT_MAX_ACCEL_DEV_M_S2: f64 = 0.5;
/// See [`ZUPT_MAX_ACCEL_DEV_M_S2`], rad/s.
const ZUPT_MAX_RATE_RAD_S: f64 = 0.3;
/// Once the floor's height is known, points down to this above it are matched, m, however
/// far below the LiDAR (instead of `max_height_offset_m` below it): the walls a pitched
/// plane cuts low, far ahead, are what holds a corridor's length. The floor's band in one
/// revolution (6 cm) and a 1° tilt error at 5 m (9 cm) keep the floor itself out.
const FLOOR_CLEARANCE_M: f64 = 0.15;

/// Counters of the scan-matching path.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MatchStats {
    /// Matches fused.
    pub fused: u64,
    /// Matches the filter refused (too far from its prediction).
    pub refused: u64,
    /// Of those, refusals that followed another scan that was not fused either, after
    /// which the filter widened its horizontal states (`refusal_inflation_per_s`).
    pub widened: u64,
    /// Scans that did not match (too few pairs).
    pub failed: u64,
    /// Fused matches with a direction the scan could not fix (a corridor).
    pub degenerate: u64,
    /// Times the submap started over.
    pub resets: u64,
    /// Points left out of matching as cuts of horizontal surfaces.
    pub horizontal: u64,
    /// Points left out of matching because they stood where the submap's keyframes had
    /// seen through (people walking by; `ScanMatcher::moved_in`).
    pub moved_in: u64,
    /// Revolutions whose floor height was fused.
    pub floors: u64,
    /// Revolutions whose floor the filter refused (another height than the floor's).
    pub floors_refused: u64,
    /// Rangefinder distances fused as heights.
    pub ranges: u64,
    /// Rangefinder distances the filter refused (a table, a box: another height).
    pub ranges_refused: u64,
    /// Rangefinder distances not used: invalid, the beam too far from the vertical, no
    /// filter yet, or the rangefinder off.
    pub ranges_skipped: u64,
}

/// The state of the path. See the module documentation.
#[derive(Debug, Clone)]
pub(super) struct ScanMatching {
    eskf: Option<Eskf>,
    eskf_config: EskfConfig,
    noise: Option<(f64, f64)>,
    gravity_m_s2: f64,
    matcher: ScanMatcher,
    history: Vec<TrajectorySample>,
    /// `history[..emitted]` went to the sink.
    emitted: usize,
    levelled: Vec<Vector2<f64>>,
    /// World positions of `levelled`'s points (kept only for `exclude_horizontal`), and
    /// which lie on horizontal surfaces.
    window: Vec<Vector3<f64>>,
    horizontal: Vec<bool>,
    cuts: HorizontalCuts,
    exclude_horizontal: bool,
    /// The floor finder, unless `[estimator.floor] enabled = false`.
    floor: Option<FloorDetector>,
    /// The floor's height in the world, once seen, m.
    floor_m: Option<f64>,
    /// The rangefinder, unless `[estimator.range] enabled = false`.
    range: Option<RangeConfig>,
    range_floor: FloorFromRange,
    min_range_m: f64,
    max_range_m: f64,
    max_height_offset_m: f64,
    last_tilt_ns: Option<u64>,
    /// The previous revolution's stamp, ns.
    last_scan_ns: Option<u64>,
    failures: u32,
    stats: MatchStats,
    last_match: Option<Match>,
}

/// `eskf` with its noise raised to the calibration's measured densities `(accel, gyro)`, if
/// known.
fn with_noise(noise: Option<(f64, f64)>, mut eskf: Eskf) -> Eskf {
    if let Some((a, g)) = noise {
        eskf.raise_noise(a, g);
    }
    eskf
}

impl ScanMatching {
    pub(super) fn new(
        eskf_config: &EskfConfig,
        match_config: &ScanMatchConfig,
        projection: &ProjectionConfig,
        floor: &FloorConfig,
        range: &RangeConfig,
        gravity_m_s2: f64,
        noise: Option<(f64, f64)>,
    ) -> Self {
        Self {
            eskf: None,
            eskf_config: eskf_config.clone(),
            noise,
            gravity_m_s2,
            matcher: ScanMatcher::new(match_config.clone()),
            history: Vec::with_capacity(HISTORY),
            emitted: 0,
            levelled: Vec::with_capacity(LIDAR_SCAN_CAPACITY),
            window: Vec::with_capacity(LIDAR_SCAN_CAPACITY),
            horizontal: Vec::with_capacity(LIDAR_SCAN_CAPACITY),
            cuts: HorizontalCuts::default(),
            exclude_horizontal: match_config.exclude_horizontal,
            floor: floor.enabled.then(|| FloorDetector::new(floor.clone(), LIDAR_SCAN_CAPACITY)),
            floor_m: None,
            range: range.enabled.then(|| range.clone()),
            range_floor: FloorFromRange::default(),
            min_range_m: projection.min_range_m,
            max_range_m: projection.max_range_m,
            max_height_offset_m: match_config.max_height_offset_m,
            last_tilt_ns: None,
            last_scan_ns: None,
            failures: 0,
            stats: MatchStats::default(),
            last_match: None,
        }
    }

    pub(super) fn stats(&self) -> MatchStats {
        self.stats
    }

    pub(super) fn last_match(&self) -> Option<&Match> {
        self.last_match.as_ref()
    }

    /// True when the next sample needs the history trimmed first (emit, then [`Self::trim`]).
    pub(super) fn is_full(&self) -> bool {
        self.history.len() == self.history.capacity()
    }

    /// The samples not yet given to the sink.
    pub(super) fn pending(&self) -> &[TrajectorySample] {
        &self.history[self.emitted..]
    }

    /// Every held sample (the trajectory the scans are placed with).
    pub(super) fn history(&self) -> &[TrajectorySample] {
        &self.history
    }

    pub(super) fn mark_emitted(&mut self) {
        self.emitted = self.history.len();
    }

    /// Forgets the oldest emitted samples, keeping [`KEEP`]. Allocation-free.
    pub(super) fn trim(&mut self) {
        let drop = self.emitted.min(self.history.len().saturating_sub(KEEP));
        if drop > 0 {
            self.history.drain(..drop);
            self.emitted -= drop;
        }
    }

    /// One calibrated IMU sample through the filter: prediction, the Valenti tilt at its
    /// interval, the zero-velocity update while `still`. Returns the filtered sample (also
    /// held). The history must not be full.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn push_imu(
        &mut self,
        t_ns: u64,
        imu_seq: u64,
        dt_s: f64,
        valenti: UnitQuaternion<f64>,
        accel: &Vector3<f64>,
        gyro: &Vector3<f64>,
        mag: Option<Vector3<f64>>,
        still: bool,
    ) -> TrajectorySample {
        let eskf = self.eskf.get_or_insert_with(|| {
            with_noise(self.noise, Eskf::new(self.eskf_config.clone(), self.gravity_m_s2, valenti))
        });
        eskf.predict(accel, gyro, dt_s);
        let quiet = (accel.norm() - self.gravity_m_s2).abs() < ZUPT_MAX_ACCEL_DEV_M_S2
            && (gyro - eskf.gyro_bias_rad_s()).norm() < ZUPT_MAX_RATE_RAD_S;
        let at_rest = still && quiet && eskf.zero_velocity();
        // The Valenti tilt is a measurement of gravity's direction only at rest. While the
        // body moves the Valenti filter runs on the gyro alone (`moving_gain_factor`), which
        // the Kalman filter integrates itself, and it keeps whatever error a start's
        // acceleration taught its accelerometer correction (2.5° on the simulated walk's
        // first step, 0.4 m/s² of gravity in the horizontal from then on); the matches'
        // positions observe the tilt while moving (through the velocity).
        let interval_ns = (self.eskf_config.tilt_interval_s * 1e9) as u64;
        if at_rest && self.last_tilt_ns.is_none_or(|last| t_ns >= last + interval_ns) {
            eskf.tilt(&valenti);
            self.last_tilt_ns = Some(t_ns);
        }
        let q = eskf.world_from_body();
        let s = TrajectorySample {
            t_ns,
            imu_seq,
            dt_s,
            world_from_body: q,
            accel_world_m_s2: q * (accel - eskf.accel_bias_m_s2()) - Vector3::new(0.0, 0.0, self.gravity_m_s2),
            accel_body_m_s2: *accel,
            gyro_body_rad_s: *gyro,
            mag_body_ut: mag,
            velocity_m_s: eskf.velocity_m_s(),
            position_m: eskf.position_m(),
            still,
        };
        self.history.push(s);
        s
    }

    /// The latest filtered state as a sample (the last held one, with the corrections that
    /// came after it).
    pub(super) fn latest(&self) -> Option<TrajectorySample> {
        let (eskf, last) = (self.eskf.as_ref()?, self.history.last()?);
        Some(TrajectorySample {
            world_from_body: eskf.world_from_body(),
            velocity_m_s: eskf.velocity_m_s(),
            position_m: eskf.position_m(),
            ..*last
        })
    }

    /// The gyro bias the filter removes, rad/s.
    pub(super) fn gyro_bias_rad_s(&self) -> Vector3<f64> {
        self.eskf.as_ref().map_or_else(Vector3::zeros, Eskf::gyro_bias_rad_s)
    }

    /// The accelerometer bias the filter removes, body frame, m/s².
    pub(super) fn accel_bias_m_s2(&self) -> Vector3<f64> {
        self.eskf.as_ref().map_or_else(Vector3::zeros, Eskf::accel_bias_m_s2)
    }

    /// Goes on from a restarted estimator's state: the filter starts there (the submap
    /// starts over with the next scan). False when the filter already runs.
    pub(super) fn resume(&mut self, state: &EskfState) -> bool {
        if self.eskf.is_some() {
            return false;
        }
        self.eskf = Some(with_noise(self.noise, Eskf::resumed(self.eskf_config.clone(), self.gravity_m_s2, state)));
        true
    }

    /// One rangefinder distance, at the filter's latest state (the input stage hands it in
    /// once the IMU has reached its stamp): a height measurement once the floor's height is
    /// known, else one more sample towards it. Allocation-free.
    pub(super) fn push_range(&mut self, sample: &RangeSample) {
        let (Some(eskf), Some(config)) = (self.eskf.as_mut(), self.range.as_ref()) else {
            self.stats.ranges_skipped += 1;
            return;
        };
        let world_from_body = Isometry3::from_parts(Translation3::from(eskf.position_m()), eskf.world_from_body());
        let height = sample.is_valid().then(|| config.hit_height_m(&world_from_body, f64::from(sample.distance_m)));
        let Some(Some(height)) = height else {
            self.stats.ranges_skipped += 1;
            return;
        };
        let Some(floor_m) = self.floor_m else {
            self.floor_m = self.range_floor.offer(height, config.floor_samples);
            self.stats.ranges_skipped += 1;
            return;
        };
        if eskf.floor(floor_m, height, config.sigma_m) {
            self.stats.ranges += 1;
        } else {
            self.stats.ranges_refused += 1;
        }
    }

    /// One revolution: deskewed and levelled with the held trajectory, matched, fused, and
    /// offered to the submap. Allocation-free.
    pub(super) fn push_scan(&mut self, scan: &LidarScan, body_from_lidar: &Isometry3<f64>) {
        let (Some(eskf), Some(first), Some(last)) = (self.eskf.as_mut(), self.history.first(), self.history.last())
        else {
            return;
        };
        let (t_first, t_last) = (first.t_ns, last.t_ns);
        let (p_ref, yaw_ref) = (eskf.position_m(), eskf::yaw(&eskf.world_from_body()));
        let latest = Isometry3::from_parts(Translation3::from(p_ref), eskf.world_from_body());
        let level_from_world = UnitQuaternion::from_euler_angles(0.0, 0.0, -yaw_ref);
        let world_from_lidar = latest * body_from_lidar;
        let lidar_z = world_from_lidar.translation.vector.z;
        let lowest = self.floor_m.map_or(lidar_z - self.max_height_offset_m, |f| f + FLOOR_CLEARANCE_M);
        self.levelled.clear();
        self.window.clear();
        if let Some(floor) = self.floor.as_mut() {
            floor.begin();
        }
        for (dt, angle_rad, range_m, _) in scan.returns() {
            let (range, t) = (f64::from(range_m), scan.stamp_ns + u64::from(dt));
            if !(range.is_finite() && range >= self.min_range_m && range <= self.max_range_m) || t < t_first {
                continue;
            }
            // A point after the newest sample (within one IMU interval) takes the newest pose.
            let world_from_body = if t >= t_last { Some(latest) } else { projection::interpolate(&self.history, t) };
            let Some(world_from_body) = world_from_body else { continue };
            let in_lidar = projection::point_in_lidar(f64::from(angle_rad), range);
            let w = projection::point_in_world(&world_from_body, body_from_lidar, &in_lidar);
            if let Some(floor) = self.floor.as_mut() {
                floor.offer(&w, lidar_z);
            }
            if w.z - lidar_z > self.max_height_offset_m || w.z < lowest {
                continue;
            }
            let l = level_from_world * (w - p_ref);
            self.levelled.push(Vector2::new(l.x, l.y));
            if self.exclude_horizontal {
                self.window.push(w);
            }
        }
        if self.exclude_horizontal {
            let plane_normal = world_from_lidar.rotation * Vector3::z();
            let sweep = Sweep::of_plane(&plane_normal, eskf.velocity_m_s().xy());
            self.cuts.classify(scan.stamp_ns, lidar_z, &sweep, &self.window, &mut self.horizontal);
            let mut k = 0;
            let flags = &self.horizontal;
            self.levelled.retain(|_| {
                k += 1;
                !flags[k - 1]
            });
            self.stats.horizontal += flags.iter().filter(|&&h| h).count() as u64;
        }
        let predicted = Isometry2::new(p_ref.xy(), yaw_ref);
        let matched = self.matcher.match_scan(&self.levelled, &predicted);
        self.stats.moved_in += self.matcher.moved_in();
        self.last_match = matched;
        let fused = match matched {
            Some(m) => {
                let t = m.reference_from_scan.translation.vector;
                let ok = eskf.planar_pose(t.x, t.y, m.reference_from_scan.rotation.angle(), &m.covariance);
                if ok {
                    self.stats.fused += 1;
                    self.stats.degenerate += u64::from(m.degenerate_directions > 0);
                } else {
                    self.stats.refused += 1;
                    // Refused again: the filter and the LiDAR disagree beyond what both
                    // claim, and the filter may be the one that is wrong (a velocity, tilt
                    // or gyro bias that matches people dragged taught it, which then refuses
                    // every true match while it runs away on the IMU). It widens, by the
                    // time since the last revolution, until the matches decide again. A
                    // single refused slip does not widen it.
                    if self.failures > 0
                        && let Some(last) = self.last_scan_ns
                    {
                        eskf.widen_horizontal(scan.stamp_ns.saturating_sub(last) as f64 * 1e-9);
                        self.stats.widened += 1;
                    }
                }
                ok
            }
            None => {
                self.stats.failed += u64::from(self.matcher.submap_len() > 0);
                false
            }
        };
        if let Some(detector) = self.floor.as_mut()
            && let Some(found) = detector.finish(scan.stamp_ns)
        {
            let floor_m = *self.floor_m.get_or_insert(found.height_m);
            if eskf.floor(floor_m, found.height_m, detector.config().sigma_m) {
                self.stats.floors += 1;
            } else {
                self.stats.floors_refused += 1;
            }
        }
        self.last_scan_ns = Some(scan.stamp_ns);
        let pose = Isometry2::new(eskf.position_m().xy(), eskf::yaw(&eskf.world_from_body()));
        if fused || self.matcher.submap_len() == 0 {
            self.failures = 0;
            self.matcher.insert(&pose);
        } else {
            self.failures += 1;
            if self.failures >= MAX_FAILURES {
                self.failures = 0;
                self.stats.resets += 1;
                self.matcher.reset();
                self.matcher.insert(&pose);
            }
        }
    }
}
