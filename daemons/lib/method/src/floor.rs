//! The floor under a tilted scan plane, as a measurement of height (issue 15, beyond the
//! paper). A horizontal 2D LiDAR sees no height; a tilted one (the paper's backpack pitches
//! its scanner forward, a multirotor tilts into every acceleration) cuts the floor a few
//! metres ahead, and the height of those points above the floor is the body's.
//!
//! One revolution alone cannot tell the floor from a wall: a tilted plane cuts both in a
//! horizontal line. Over the revolutions of the last [`FloorConfig::window_s`], though, the
//! floor's cut sweeps over an area of one height (the body moves, the tilt swings), while a
//! wall's cut stays on one vertical line in plan view and climbs or sinks as the body
//! approaches it. So a candidate — a band of [`FloorConfig::band_m`] in the current
//! revolution's low points holding [`FloorConfig::min_points`] — is the floor when the recent
//! points at its height (1) spread over an area, not a line (the smaller standard deviation
//! of their plan-view positions at least [`FloorConfig::min_spread_m`]) and (2) are most of
//! the recent points within [`FloorConfig::check_m`] of it (a pair of side walls, cut in two
//! sloping lines, spreads over an area too, but over every height alike). The lowest
//! candidate that passes is the floor.
//!
//! Pure and allocation-free per revolution: the buffers are sized at construction.

use std::collections::VecDeque;

use kestrel_config::{Invalid, Validate, positive};
use nalgebra::{Matrix2, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// Low points of the past window kept at most (older ones go first when it is full).
const RECENT_CAPACITY: usize = 32_768;

/// Settings of the floor measurement. Lengths in m.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FloorConfig {
    /// Whether the floor is measured at all (one storey, a level floor: off for stairs).
    pub enabled: bool,
    /// Points this far below the LiDAR may be the floor.
    pub min_drop_m: f64,
    /// Height band of the floor's points in one revolution: the floor's unevenness, range
    /// noise times the sine of a shallow incidence, the tilt's error times the range.
    pub band_m: f64,
    /// Fewest points in a revolution's band, so that a few stray low returns are none.
    pub min_points: usize,
    /// The revolutions of this long a past decide whether a band is the floor, s.
    pub window_s: f64,
    /// The recent points of the floor's height spread at least this much across (the
    /// smaller standard deviation of their plan-view positions): an area, not a wall's line.
    pub min_spread_m: f64,
    /// The recent points within this of a band's height ...
    pub check_m: f64,
    /// ... are at least this fraction in the band (a floor is flat, side walls are not).
    pub min_share: f64,
    /// 1σ of a revolution's mean floor height as a measurement (the floor's unevenness and
    /// the points' common tilt error; their range noise averages out).
    pub sigma_m: f64,
}

impl Default for FloorConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            min_drop_m: 0.5,
            band_m: 0.06,
            min_points: 10,
            window_s: 1.0,
            min_spread_m: 0.1,
            check_m: 0.3,
            min_share: 0.6,
            sigma_m: 0.03,
        }
    }
}

impl Validate for FloorConfig {
    fn validate(&self) -> Result<(), Invalid> {
        positive(&[
            ("min_drop_m", self.min_drop_m),
            ("band_m", self.band_m),
            ("window_s", self.window_s),
            ("min_spread_m", self.min_spread_m),
            ("check_m", self.check_m),
            ("min_share", self.min_share),
            ("sigma_m", self.sigma_m),
        ])?;
        if self.min_points == 0 {
            return Err(Invalid::new("min_points", "must be at least 1"));
        }
        if self.check_m < self.band_m {
            return Err(Invalid::new("check_m", "must be at least band_m"));
        }
        if self.min_share > 1.0 {
            return Err(Invalid::new("min_share", "must be at most 1"));
        }
        Ok(())
    }
}

/// A revolution's floor: the mean world height of its floor points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Floor {
    /// Mean height of the floor points in the world, m.
    pub height_m: f64,
    /// How many there were.
    pub points: usize,
}

/// Finds the floor in each revolution; see the module documentation.
#[derive(Debug, Clone)]
pub struct FloorDetector {
    config: FloorConfig,
    /// World positions of the low points of the past window, with their revolution's time.
    recent: VecDeque<(u64, Vector3<f64>)>,
    /// World positions of the current revolution's low points.
    current: Vec<Vector3<f64>>,
}

impl FloorDetector {
    /// A detector for revolutions of at most `points_per_revolution` returns.
    pub fn new(config: FloorConfig, points_per_revolution: usize) -> Self {
        Self {
            config,
            recent: VecDeque::with_capacity(RECENT_CAPACITY),
            current: Vec::with_capacity(points_per_revolution),
        }
    }

    /// The settings.
    pub fn config(&self) -> &FloorConfig {
        &self.config
    }

    /// Starts a revolution.
    pub fn begin(&mut self) {
        self.current.clear();
    }

    /// One point of the revolution at `world`, the LiDAR being `lidar_z_m` high (world
    /// frame). Points not far enough below the LiDAR are ignored.
    pub fn offer(&mut self, world: &Vector3<f64>, lidar_z_m: f64) {
        if world.z < lidar_z_m - self.config.min_drop_m && self.current.len() < self.current.capacity() {
            self.current.push(*world);
        }
    }

    /// Ends the revolution at `t_ns`: its floor, if it sees one. Its low points join the
    /// recent ones either way.
    pub fn finish(&mut self, t_ns: u64) -> Option<Floor> {
        self.current.sort_unstable_by(|a, b| a.z.total_cmp(&b.z));
        let horizon = t_ns.saturating_sub((self.config.window_s * 1e9) as u64);
        while self.recent.front().is_some_and(|&(t, _)| t < horizon) {
            self.recent.pop_front();
        }
        let found = self.lowest_floor();
        for low in &self.current {
            if self.recent.len() == self.recent.capacity() {
                self.recent.pop_front();
            }
            self.recent.push_back((t_ns, *low));
        }
        found
    }

    /// The lowest band of the current revolution that the recent points show to be floor.
    fn lowest_floor(&self) -> Option<Floor> {
        let (c, low) = (&self.config, &self.current);
        let mut start = 0;
        while start < low.len() {
            let top = low[start].z + c.band_m;
            let end = start + low[start..].partition_point(|p| p.z <= top);
            if end - start < c.min_points {
                start += 1;
                continue;
            }
            let band = &low[start..end];
            let height = band.iter().map(|p| p.z).sum::<f64>() / band.len() as f64;
            if self.is_floor(height) {
                return Some(Floor { height_m: height, points: band.len() });
            }
            start = end;
        }
        None
    }

    /// Whether the recent and current points at `height` lie on a horizontal area (module
    /// documentation).
    fn is_floor(&self, height: f64) -> bool {
        let c = &self.config;
        let points = self.recent.iter().map(|(_, w)| w).chain(&self.current);
        let (mut near, mut n) = (0usize, 0usize);
        let (mut sum, mut sum_sq) = (Vector2::zeros(), Matrix2::zeros());
        for w in points {
            let dz = (w.z - height).abs();
            if dz > c.check_m {
                continue;
            }
            near += 1;
            if dz <= c.band_m {
                n += 1;
                let xy = w.xy();
                sum += xy;
                sum_sq += xy * xy.transpose();
            }
        }
        if n < c.min_points || (n as f64) < c.min_share * near as f64 {
            return false;
        }
        let mean = sum / n as f64;
        let cov = sum_sq / n as f64 - mean * mean.transpose();
        let smallest = cov.symmetric_eigenvalues().min();
        smallest >= c.min_spread_m.powi(2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIDAR_Z: f64 = 0.0;
    const FLOOR: f64 = -1.5;

    /// A revolution's cut of a 15°-pitched plane: the floor from y = −1.2 to 1.2 m at
    /// `ahead` m, or, where `wall_x` is nearer, the wall there at the plane's height.
    fn revolution(detector: &mut FloorDetector, body_x: f64, ahead: f64, wall_x: Option<f64>) {
        detector.begin();
        for k in 0..60 {
            let y = -1.2 + 0.04 * f64::from(k);
            let w = match wall_x {
                Some(x) if x < body_x + ahead => Vector3::new(x, y, LIDAR_Z - (x - body_x) * 15f64.to_radians().tan()),
                _ => Vector3::new(body_x + ahead, y, FLOOR + 0.002 * f64::from(k % 3)),
            };
            detector.offer(&w, LIDAR_Z);
        }
        // A stray return far below, one above the band.
        detector.offer(&Vector3::new(body_x + 3.0, 0.0, -2.4), LIDAR_Z);
    }

    #[test]
    fn a_walk_over_the_floor_finds_it_and_a_wall_ahead_is_not_taken_for_it() {
        let mut d = FloorDetector::new(FloorConfig::default(), 1024);
        let ahead = 1.5 / 15f64.to_radians().tan();
        // 1.2 m/s, 10 revolutions a second: the first revolution alone is a line.
        revolution(&mut d, 0.0, ahead, None);
        assert_eq!(d.finish(0), None, "one revolution is a line");
        let mut found = 0;
        for k in 1..10u32 {
            revolution(&mut d, 0.12 * f64::from(k), ahead, None);
            if let Some(f) = d.finish(u64::from(k) * 100_000_000) {
                assert!((f.height_m - FLOOR - 0.002).abs() < 1e-3, "{f:?}");
                assert_eq!(f.points, 60);
                found += 1;
            }
        }
        assert!(found >= 7, "{found}");
        // Walking up to an end wall 4 m ahead of the body: the plane cuts it 1.07 m down,
        // rising as the body approaches. Two seconds later no floor band is seen.
        let mut taken = 0;
        for k in 10..40u32 {
            let x = 0.12 * f64::from(k);
            revolution(&mut d, x, ahead, Some(1.2 + 4.0));
            taken += usize::from(d.finish(u64::from(k) * 100_000_000).is_some_and(|f| f.height_m > FLOOR + 0.1));
        }
        assert_eq!(taken, 0, "the wall was taken for the floor");
    }

    #[test]
    fn standing_before_a_wall_the_line_stays_a_line() {
        let mut d = FloorDetector::new(FloorConfig::default(), 1024);
        for k in 0..20u32 {
            revolution(&mut d, 0.0, 10.0, Some(3.0));
            assert_eq!(d.finish(u64::from(k) * 100_000_000), None);
        }
    }

    #[test]
    fn side_walls_cut_in_sloping_lines_are_not_a_floor() {
        // A corridor's two walls at y = ±1.2 cut by a pitched plane: heights fall with the
        // distance ahead; walking on, every height is seen, over an area in plan view.
        let mut d = FloorDetector::new(FloorConfig::default(), 2048);
        let slope = 15f64.to_radians().tan();
        for k in 0..20u32 {
            let body_x = 0.12 * f64::from(k);
            d.begin();
            for j in 0..200 {
                let ahead = 2.0 + 0.02 * f64::from(j);
                for y in [-1.2, 1.2] {
                    d.offer(&Vector3::new(body_x + ahead, y, LIDAR_Z - ahead * slope), LIDAR_Z);
                }
            }
            assert_eq!(d.finish(u64::from(k) * 100_000_000), None, "revolution {k}");
        }
    }

    #[test]
    fn old_revolutions_leave_the_window() {
        let mut d = FloorDetector::new(FloorConfig::default(), 1024);
        let ahead = 5.6;
        for k in 0..5u32 {
            revolution(&mut d, 0.12 * f64::from(k), ahead, None);
            d.finish(u64::from(k) * 100_000_000);
        }
        // 10 s later the body stands: its one line has no recent company.
        revolution(&mut d, 20.0, ahead, None);
        assert_eq!(d.finish(10_000_000_000), None);
    }

    #[test]
    fn bad_settings_are_named() {
        let bad = |c: FloorConfig| c.validate().unwrap_err().to_string();
        assert!(bad(FloorConfig { min_points: 0, ..FloorConfig::default() }).contains("min_points"));
        assert!(bad(FloorConfig { check_m: 0.01, ..FloorConfig::default() }).contains("check_m"));
        assert!(bad(FloorConfig { min_share: 1.5, ..FloorConfig::default() }).contains("min_share"));
        assert!(bad(FloorConfig { sigma_m: f64::NAN, ..FloorConfig::default() }).contains("sigma_m"));
    }
}
