//! A downward rangefinder as a height measurement of the scan-matching correction's filter.
//!
//! A horizontal 2D LiDAR sees nothing of a drone's height, and the IMU's double integral
//! drifts metres within a minute; a single-beam rangefinder pointing down (a TFmini, a
//! VL53L1X: what most indoor multirotors carry) measures it. The beam's hit point in the
//! world is `p + R (o + r d)` (body position `p`, attitude `R`, the sensor at `o` in the
//! body frame pointing along `d`, distance `r`); its height is the floor's, so the
//! residual `floor − height of the hit` is one more measurement of z, the vertical velocity
//! and the accelerometer's z bias ([`Eskf::floor`](crate::eskf::Eskf::floor), the same
//! update as the LiDAR's floor). The floor's height is the mean hit height of the first
//! `floor_samples` valid distances, unless the LiDAR found the floor first (one floor, one
//! height, whichever sensor saw it first). A beam hitting a table or a box reads another
//! height: the filter's gate refuses it while its height is known well.

use kestrel_config::{Invalid, Validate, positive};
use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};

/// Where the rangefinder sits and what its distances are worth. Lengths in m.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RangeConfig {
    /// Whether `range/down` samples are used at all.
    pub enabled: bool,
    /// The sensor's position in the body (IMU) frame.
    pub position_m: [f64; 3],
    /// Its beam's direction in the body frame (normalised on use).
    pub direction: [f64; 3],
    /// 1σ of one distance as a height measurement (the sensor's noise and the floor's
    /// unevenness).
    pub sigma_m: f64,
    /// A beam further than this from the vertical is not used (it may hit a wall, and its
    /// height depends on the tilt's error times the distance), rad.
    pub max_tilt_rad: f64,
    /// Valid distances averaged for the floor's height when the LiDAR has not found it.
    pub floor_samples: usize,
}

impl Default for RangeConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            position_m: [0.0; 3],
            direction: [0.0, 0.0, -1.0],
            sigma_m: 0.03,
            max_tilt_rad: 0.5,
            floor_samples: 10,
        }
    }
}

impl Validate for RangeConfig {
    fn validate(&self) -> Result<(), Invalid> {
        positive(&[("sigma_m", self.sigma_m), ("max_tilt_rad", self.max_tilt_rad)])?;
        if !self.position_m.iter().all(|v| v.is_finite()) {
            return Err(Invalid::new("position_m", "must be finite"));
        }
        let d = Vector3::from(self.direction);
        if !(d.norm() > 1e-9 && d.iter().all(|v| v.is_finite())) {
            return Err(Invalid::new("direction", "must be a finite, non-zero vector"));
        }
        if self.floor_samples == 0 {
            return Err(Invalid::new("floor_samples", "must be at least 1"));
        }
        Ok(())
    }
}

impl RangeConfig {
    /// The world height of the point a beam of `distance_m` hits with the body at
    /// `world_from_body`; `None` when the beam is more than `max_tilt_rad` from straight
    /// down.
    pub fn hit_height_m(&self, world_from_body: &Isometry3<f64>, distance_m: f64) -> Option<f64> {
        let d = Vector3::from(self.direction).normalize();
        let down = -(world_from_body.rotation * d).z;
        if down < self.max_tilt_rad.cos() {
            return None;
        }
        let hit = Point3::from(Vector3::from(self.position_m) + d * distance_m);
        Some((world_from_body * hit).z)
    }
}

/// The floor's height from the first valid distances.
#[derive(Debug, Clone, Default)]
pub(crate) struct FloorFromRange {
    sum_m: f64,
    count: usize,
}

impl FloorFromRange {
    /// One more hit height; the floor's height once `needed` were seen.
    pub(crate) fn offer(&mut self, height_m: f64, needed: usize) -> Option<f64> {
        self.sum_m += height_m;
        self.count += 1;
        (self.count >= needed).then(|| self.sum_m / self.count as f64)
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Translation3, UnitQuaternion};

    use super::*;

    #[test]
    fn a_level_body_measures_its_height_and_a_tilted_one_its_slant() {
        let c = RangeConfig { position_m: [0.1, 0.0, -0.05], ..RangeConfig::default() };
        let level = Isometry3::from_parts(Translation3::new(3.0, 4.0, 1.5), UnitQuaternion::identity());
        let h = c.hit_height_m(&level, 1.45).expect("straight down");
        assert!((h - 0.0).abs() < 1e-12, "{h}");
        // Pitched 20°: the beam's slant distance to a floor 1.5 m below is longer.
        let tilt = 20f64.to_radians();
        let pitched =
            Isometry3::from_parts(Translation3::new(0.0, 0.0, 1.5), UnitQuaternion::from_euler_angles(0.0, tilt, 0.0));
        let o = pitched.rotation * Vector3::new(0.1, 0.0, -0.05);
        let slant = (1.5 + o.z) / tilt.cos();
        let h = c.hit_height_m(&pitched, slant).expect("within 0.5 rad");
        assert!(h.abs() < 1e-12, "{h}");
        let far =
            Isometry3::from_parts(Translation3::new(0.0, 0.0, 1.5), UnitQuaternion::from_euler_angles(0.6, 0.0, 0.0));
        assert_eq!(c.hit_height_m(&far, 2.0), None, "0.6 rad from the vertical");
    }

    #[test]
    fn the_floor_is_the_mean_of_the_first_samples() {
        let mut f = FloorFromRange::default();
        assert_eq!(f.offer(0.02, 3), None);
        assert_eq!(f.offer(-0.02, 3), None);
        assert_eq!(f.offer(0.03, 3), Some(0.01));
    }

    #[test]
    fn bad_settings_are_refused() {
        let ok = RangeConfig::default();
        assert!(ok.validate().is_ok());
        assert!(RangeConfig { direction: [0.0; 3], ..ok.clone() }.validate().is_err());
        assert!(RangeConfig { sigma_m: 0.0, ..ok.clone() }.validate().is_err());
        assert!(RangeConfig { floor_samples: 0, ..ok }.validate().is_err());
    }
}
