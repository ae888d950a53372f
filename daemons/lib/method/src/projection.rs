//! Scan points into the world (paper eq. 16–17): each range becomes a point in the LiDAR
//! frame, is moved into the body frame by the configured `body_from_lidar`, and into the
//! world by the body's pose interpolated at that point's own time, since the device moves
//! during a revolution.
//!
//! The paper writes `(r sin jΔα, r cos jΔα, 0)` for its sensor's angle convention; kestrel's
//! [`kestrel_types::LidarScan`] gives each point's angle counter-clockwise from +x, so the
//! point is `(r cos a, r sin a, 0)`.

use kestrel_config::{Invalid, Validate};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Where the LiDAR sits on the body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProjectionConfig {
    /// Position of the LiDAR origin in the body frame, m.
    pub lidar_in_body_m: [f64; 3],
    /// Rotation `body_from_lidar`, Hamilton `[w, x, y, z]` (normalised on use).
    pub body_from_lidar_wxyz: [f64; 4],
    /// Ranges below this are dropped as no return, m.
    pub min_range_m: f64,
    /// Ranges above this are dropped, m.
    pub max_range_m: f64,
}

impl Default for ProjectionConfig {
    fn default() -> Self {
        // The paper's assumption: the LiDAR frame is the body frame.
        Self {
            lidar_in_body_m: [0.0; 3],
            body_from_lidar_wxyz: [1.0, 0.0, 0.0, 0.0],
            min_range_m: 0.0,
            max_range_m: f64::INFINITY,
        }
    }
}

impl ProjectionConfig {
    /// `body_from_lidar` as a rigid transform; `None` when the quaternion is zero or not
    /// finite.
    pub fn body_from_lidar(&self) -> Option<Isometry3<f64>> {
        let [w, x, y, z] = self.body_from_lidar_wxyz;
        let q = Quaternion::new(w, x, y, z);
        let n = q.norm();
        if !(n.is_finite() && n > 0.0 && self.lidar_in_body_m.iter().all(|v| v.is_finite())) {
            return None;
        }
        let t = Translation3::from(Vector3::from(self.lidar_in_body_m));
        Some(Isometry3::from_parts(t, UnitQuaternion::from_quaternion(q)))
    }
}

impl Validate for ProjectionConfig {
    /// The first key that is out of range, with the reason.
    fn validate(&self) -> Result<(), Invalid> {
        if self.body_from_lidar().is_none() {
            return Err(Invalid::new(
                "body_from_lidar_wxyz",
                "must be a finite, non-zero quaternion (and lidar_in_body_m finite)",
            ));
        }
        if !(self.min_range_m >= 0.0) {
            return Err(Invalid::new("min_range_m", "must be a non-negative number"));
        }
        if !(self.max_range_m > self.min_range_m) {
            return Err(Invalid::new("max_range_m", "must be above min_range_m"));
        }
        Ok(())
    }
}

/// A point of angle `angle_rad` (counter-clockwise from +x) and range `range_m` in the LiDAR
/// frame (eq. 16).
pub fn point_in_lidar(angle_rad: f64, range_m: f64) -> Vector3<f64> {
    Vector3::new(range_m * angle_rad.cos(), range_m * angle_rad.sin(), 0.0)
}

/// Eq. 17: the point moved into the world by the body pose and the LiDAR mounting.
pub fn point_in_world(
    world_from_body: &Isometry3<f64>,
    body_from_lidar: &Isometry3<f64>,
    point_in_lidar: &Vector3<f64>,
) -> Vector3<f64> {
    let point_in_body = body_from_lidar.transform_point(&(*point_in_lidar).into());
    world_from_body.transform_point(&point_in_body).coords
}

/// A timed pose that [`interpolate`] can read.
pub trait TimedPose {
    /// Time, ns.
    fn t_ns(&self) -> u64;
    /// Body orientation in the world.
    fn world_from_body(&self) -> UnitQuaternion<f64>;
    /// Body position in the world, m.
    fn position_m(&self) -> Vector3<f64>;
}

/// The pose at `t_ns` between the two samples around it: position linear, orientation by
/// SLERP. `None` when `t_ns` is outside `samples` (which must be sorted by time).
pub fn interpolate<P: TimedPose>(samples: &[P], t_ns: u64) -> Option<Isometry3<f64>> {
    let first = samples.first()?;
    let last = samples.last()?;
    if t_ns < first.t_ns() || t_ns > last.t_ns() {
        return None;
    }
    let hi = samples.partition_point(|s| s.t_ns() < t_ns).min(samples.len() - 1);
    let b = &samples[hi];
    if b.t_ns() == t_ns || hi == 0 {
        return Some(isometry(b.world_from_body(), b.position_m()));
    }
    let a = &samples[hi - 1];
    let span = (b.t_ns() - a.t_ns()) as f64;
    let f = (t_ns - a.t_ns()) as f64 / span;
    let q = a.world_from_body().try_slerp(&b.world_from_body(), f, 1e-12).unwrap_or_else(|| a.world_from_body());
    let p = a.position_m().lerp(&b.position_m(), f);
    Some(isometry(q, p))
}

fn isometry(q: UnitQuaternion<f64>, p: Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(p), q)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    struct S(u64, UnitQuaternion<f64>, Vector3<f64>);
    impl TimedPose for S {
        fn t_ns(&self) -> u64 {
            self.0
        }
        fn world_from_body(&self) -> UnitQuaternion<f64> {
            self.1
        }
        fn position_m(&self) -> Vector3<f64> {
            self.2
        }
    }

    #[test]
    fn known_pose_and_ranges_give_known_points() {
        // Body at (1, 2, 3), yawed 90° left; LiDAR 0.1 m ahead of the body, upright.
        let world_from_body =
            isometry(UnitQuaternion::from_euler_angles(0.0, 0.0, FRAC_PI_2), Vector3::new(1.0, 2.0, 3.0));
        let config = ProjectionConfig { lidar_in_body_m: [0.1, 0.0, 0.0], ..ProjectionConfig::default() };
        let body_from_lidar = config.body_from_lidar().expect("valid");
        // 2 m straight ahead of the LiDAR: 2.1 m ahead of the body, which faces world +y.
        let p = point_in_world(&world_from_body, &body_from_lidar, &point_in_lidar(0.0, 2.0));
        assert!((p - Vector3::new(1.0, 4.1, 3.0)).norm() < 1e-12, "{p}");
        // 1 m to the LiDAR's left (angle +90°): world −x of the body.
        let p = point_in_world(&world_from_body, &body_from_lidar, &point_in_lidar(FRAC_PI_2, 1.0));
        assert!((p - Vector3::new(0.0, 2.1, 3.0)).norm() < 1e-12, "{p}");
    }

    #[test]
    fn a_lidar_mounted_upside_down_mirrors_y() {
        let config = ProjectionConfig { body_from_lidar_wxyz: [0.0, 1.0, 0.0, 0.0], ..ProjectionConfig::default() };
        let p = point_in_world(
            &Isometry3::identity(),
            &config.body_from_lidar().expect("valid"),
            &point_in_lidar(FRAC_PI_2, 1.0),
        );
        assert!((p - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12, "{p}");
    }

    #[test]
    fn interpolates_at_each_points_time() {
        let samples = [
            S(1_000, UnitQuaternion::identity(), Vector3::new(0.0, 0.0, 0.0)),
            S(2_000, UnitQuaternion::from_euler_angles(0.0, 0.0, FRAC_PI_2), Vector3::new(1.0, 0.0, 0.0)),
        ];
        let mid = interpolate(&samples, 1_500).expect("inside");
        assert!((mid.translation.vector - Vector3::new(0.5, 0.0, 0.0)).norm() < 1e-12);
        assert!((mid.rotation.euler_angles().2 - FRAC_PI_2 / 2.0).abs() < 1e-12);
        let quarter = interpolate(&samples, 1_250).expect("inside");
        assert!((quarter.translation.vector.x - 0.25).abs() < 1e-12);
        // A point measured at 1.5 µs, 1 m ahead, lands rotated by 45° from the mid position.
        let p = point_in_world(&mid, &Isometry3::identity(), &point_in_lidar(0.0, 1.0));
        let h = 0.5f64.sqrt();
        assert!((p - Vector3::new(0.5 + h, h, 0.0)).norm() < 1e-12, "{p}");
        assert!(interpolate(&samples, 999).is_none());
        assert!(interpolate(&samples, 2_001).is_none());
        assert_eq!(interpolate(&samples, 2_000).expect("end").translation.vector.x, 1.0);
    }

    #[test]
    fn bad_mounting_is_named() {
        let c = ProjectionConfig { body_from_lidar_wxyz: [0.0; 4], ..ProjectionConfig::default() };
        assert_eq!(c.validate().map_err(|e| e.key), Err("body_from_lidar_wxyz".to_string()));
    }
}
