//! A downward single-beam rangefinder (`[sim.rangefinder]`): what most indoor multirotors
//! carry for their height, here a Benewake TFmini Plus by its data sheet: 100 Hz, 0.1–12 m,
//! ±5 cm below 6 m (taken as 2σ: σ 2.5 cm), 1 cm steps, a 3.6° beam. Each distance is a ray
//! cast from where the body is at the sample's time along the sensor's axis, so a tilt
//! lengthens it and a table under the drone shortens it, as they do a real one. Below the
//! minimum range (a landed drone whose sensor sits close to the floor) or past the maximum
//! the sample is published invalid, as the sensor reports it. The drone scenario carries
//! one by default, the walking scenarios none.

use std::sync::Arc;

use kestrel_config::{Invalid, check_range};
use kestrel_types::{RangeFlags, RangeSample, clock};
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::motion::Motion;
use crate::rng::{Rand, Stream};
use crate::world::World;

/// The rangefinder's mounting, sampling and error figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RangefinderParams {
    /// Whether the device carries one; unset: the drone scenario does, the others do not.
    pub enabled: Option<bool>,
    /// Distances per second.
    pub rate_hz: f64,
    /// Shortest distance measured, m.
    pub min_m: f64,
    /// Longest distance measured, m.
    pub max_m: f64,
    /// Distance noise σ, m.
    pub noise_m: f64,
    /// Distance quantisation, m (0: none).
    pub resolution_m: f64,
    /// Full beam angle, rad (reported; the model casts the beam's axis).
    pub field_of_view_rad: f64,
    /// Position in the body (IMU) frame, m (as the estimator's `[estimator.range] position_m`).
    pub position_m: [f64; 3],
    /// The beam's direction in the body frame (normalised on use).
    pub direction: [f64; 3],
}

impl Default for RangefinderParams {
    fn default() -> Self {
        Self {
            enabled: None,
            rate_hz: 100.0,
            min_m: 0.1,
            max_m: 12.0,
            noise_m: 0.025,
            resolution_m: 0.01,
            field_of_view_rad: 3.6f64.to_radians(),
            position_m: [0.0; 3],
            direction: [0.0, 0.0, -1.0],
        }
    }
}

impl RangefinderParams {
    /// The first value out of range, with its key under `sim.rangefinder`.
    pub fn validate(&self) -> Result<(), Invalid> {
        check_range("sim.rangefinder.rate_hz", self.rate_hz, 1.0, 10_000.0)?;
        check_range("sim.rangefinder.max_m", self.max_m, 0.1, 1000.0)?;
        check_range("sim.rangefinder.min_m", self.min_m, 0.0, self.max_m)?;
        check_range("sim.rangefinder.noise_m", self.noise_m, 0.0, 1.0)?;
        check_range("sim.rangefinder.resolution_m", self.resolution_m, 0.0, 0.1)?;
        check_range("sim.rangefinder.field_of_view_rad", self.field_of_view_rad, 0.0, 1.0)?;
        let d = Vector3::from(self.direction);
        if d.norm().is_nan() || d.norm() <= 1e-9 || !self.position_m.iter().all(|v| v.is_finite()) {
            return Err(Invalid::new("sim.rangefinder.direction", "must be a non-zero vector (and position_m finite)"));
        }
        Ok(())
    }
}

/// The rangefinder's samples from the start, one at a time, allocation-free.
#[derive(Debug, Clone)]
pub struct RangeStream {
    motion: Arc<Motion>,
    world: Arc<World>,
    params: RangefinderParams,
    rand: Rand,
    base_stamp_ns: u64,
    k: u64,
}

impl RangeStream {
    /// The samples of `params`' sensor on `motion` in `world`, scenario time 0 at
    /// `base_stamp_ns`.
    pub fn new(
        motion: Arc<Motion>,
        world: Arc<World>,
        params: RangefinderParams,
        seed: u64,
        base_stamp_ns: u64,
    ) -> Self {
        Self { motion, world, params, rand: Rand::new(seed, Stream::RangeNoise), base_stamp_ns, k: 0 }
    }

    /// Scenario time of the next sample, s.
    pub fn next_time_s(&self) -> f64 {
        self.k as f64 / self.params.rate_hz
    }

    /// Stamp of the next sample, ns.
    pub fn next_stamp_ns(&self) -> u64 {
        self.base_stamp_ns + clock::s_to_ns(self.next_time_s())
    }
}

impl Iterator for RangeStream {
    type Item = RangeSample;

    fn next(&mut self) -> Option<RangeSample> {
        let t = self.next_time_s();
        if t > self.motion.duration_s() {
            return None;
        }
        let seq = self.k;
        self.k += 1;
        let p = &self.params;
        let s = self.motion.state(t);
        let origin = Point3::from(s.position_m + s.world_from_body * Vector3::from(p.position_m));
        let dir = s.world_from_body * Vector3::from(p.direction).normalize();
        let noise = p.noise_m * self.rand.normal();
        let mut sample =
            RangeSample::new(self.base_stamp_ns + clock::s_to_ns(t), seq, 0.0, p.min_m as f32, p.max_m as f32);
        sample.field_of_view_rad = p.field_of_view_rad as f32;
        sample.flags = 0;
        if let Some(hit) = self.world.cast_at(&origin, &dir, p.max_m, t) {
            let mut d = hit.distance_m + noise;
            if p.resolution_m > 0.0 {
                d = (d / p.resolution_m).round() * p.resolution_m;
            }
            sample.distance_m = d as f32;
            if d >= p.min_m && d <= p.max_m {
                sample.flags = RangeFlags::VALID;
            }
        }
        Some(sample)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{Scenario, ScenarioName};
    use crate::simulation::{SimConfig, Simulation};

    fn exact() -> RangefinderParams {
        RangefinderParams { noise_m: 0.0, resolution_m: 0.0, ..RangefinderParams::default() }
    }

    #[test]
    fn the_drone_measures_its_height_over_the_floor_and_the_walks_carry_none() {
        let drone = Scenario::new(ScenarioName::Drone);
        let config = SimConfig { rangefinder: exact(), ..SimConfig::default() };
        let sim = Simulation::new(drone.clone(), config.clone());
        let floor_z = drone.motion.state(0.0).position_m.z - 0.1;
        let mut valid = 0;
        for s in sim.rangefinder().expect("the drone carries one") {
            let t = (s.stamp_ns - config.base_stamp_ns) as f64 * 1e-9;
            let state = drone.motion.state(t);
            let down = (state.world_from_body * Vector3::z()).z;
            // The beam's slant to the floor: the height over the tilt's cosine.
            let expected = (state.position_m.z - floor_z) / down;
            if s.is_valid() {
                valid += 1;
                assert!((f64::from(s.distance_m) - expected).abs() < 1e-4, "{s:?} at {t} s, {expected}");
            } else {
                assert!(expected < 0.1 + 1e-6, "invalid at {expected} m ({t} s)");
            }
        }
        assert!(valid > 5000, "{valid}");
        let walk = Simulation::new(Scenario::new(ScenarioName::Corridor), SimConfig::default());
        assert!(walk.rangefinder().is_none());
        let on = SimConfig {
            rangefinder: RangefinderParams { enabled: Some(true), ..RangefinderParams::default() },
            ..SimConfig::default()
        };
        assert!(Simulation::new(Scenario::new(ScenarioName::Corridor), on).rangefinder().is_some());
    }

    #[test]
    fn noise_is_seeded_and_quantised() {
        let drone = Scenario::new(ScenarioName::Drone);
        let sim = |seed| Simulation::new(drone.clone(), SimConfig { seed, ..SimConfig::default() });
        let a: Vec<f32> = sim(3).rangefinder().expect("on").map(|s| s.distance_m).collect();
        let b: Vec<f32> = sim(3).rangefinder().expect("on").map(|s| s.distance_m).collect();
        let c: Vec<f32> = sim(4).rangefinder().expect("on").map(|s| s.distance_m).collect();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert!(a.iter().all(|d| ((f64::from(*d) * 100.0) - (f64::from(*d) * 100.0).round()).abs() < 1e-3));
        assert!(RangefinderParams { min_m: 20.0, ..RangefinderParams::default() }.validate().is_err());
        assert!(RangefinderParams { direction: [0.0; 3], ..RangefinderParams::default() }.validate().is_err());
    }
}
