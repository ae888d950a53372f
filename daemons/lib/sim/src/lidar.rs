//! The 2D LiDAR model: a YDLIDAR X2 by default, or an LDROBOT LD06 (`[sim.lidar] model =
//! "ld06"`, the other keys of the section then changing the LD06's figures).
//!
//! A triangulation scanner: a sample every 1/3000 s while the head turns at about 6 Hz
//! (≈ 500 points per revolution, the motor speed varying a little from one revolution to
//! the next), 0.12–8 m. Each sample is a ray cast from where the body is at that sample's own
//! time, so the device moving during a revolution distorts the scan as it does in reality.
//! No return past the range, below the minimum range, on glass, at grazing incidence, or at
//! random (dark spots, speckle). Range noise grows with the square of the range, as
//! triangulation's does, and the range is quantised to the X2's 0.25 mm.
//!
//! The X2 reports each sample's angle before the distance-dependent parallax correction of
//! its triangulation optics, `atan(21.8 (155.3 − d) / (155.3 d))` (d in mm, the YDLIDAR
//! protocol), which its driver applies. The model leaves a fraction of that correction in the
//! published angle (the unit's optics differ from the nominal ones), so angles carry a
//! distance-dependent error and are unevenly spaced, as real X2 scans are.
//!
//! The LD06 is a time-of-flight scanner: 4 500 samples a second at 10 revolutions (0.8°
//! apart), 0.02–12 m, range noise that does not grow with the range (σ 15 mm: its data
//! sheet's ±45 mm taken as 3σ), 1 mm steps, no parallax.
//!
//! Published scans follow `kestrel_types::LidarScan`: counter-clockwise angles from +x in the
//! LiDAR frame, per-point time offsets from the first point, range 0 for no return.

use std::f64::consts::TAU;
use std::sync::Arc;

use kestrel_config::{Invalid, check_range};
use kestrel_types::{LidarScan, clock};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::geometry::Material;
use crate::motion::Motion;
use crate::rng::{Rand, Stream};
use crate::world::World;

/// The scanners the model has figures for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LidarModel {
    /// YDLIDAR X2 (triangulation, 3 000 samples/s at ~6 Hz, 0.12–8 m).
    #[default]
    X2,
    /// LDROBOT LD06 (time of flight, 4 500 samples/s at 10 Hz, 0.02–12 m).
    Ld06,
}

impl LidarModel {
    /// Every model, as `--lidar` takes them.
    pub const ALL: [LidarModel; 2] = [LidarModel::X2, LidarModel::Ld06];

    /// The name in configuration files and on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            LidarModel::X2 => "x2",
            LidarModel::Ld06 => "ld06",
        }
    }

    /// The model's figures.
    pub fn params(self) -> LidarParams {
        match self {
            LidarModel::X2 => LidarParams::ydlidar_x2(),
            LidarModel::Ld06 => LidarParams::ldrobot_ld06(),
        }
    }
}

impl std::fmt::Display for LidarModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for LidarModel {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        LidarModel::ALL
            .into_iter()
            .find(|m| m.as_str() == s)
            .ok_or_else(|| format!("unknown LiDAR model `{s}` (known: x2, ld06)"))
    }
}

/// The scanner's sampling, range and error figures (`[sim.lidar]`): `model`'s, with any key
/// given replacing its figure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(from = "LidarSection")]
pub struct LidarParams {
    /// Whose figures these started from.
    pub model: LidarModel,
    /// Samples per second.
    pub sample_rate_hz: f64,
    /// Head revolutions per second.
    pub rotation_hz: f64,
    /// Relative σ of each revolution's speed around `rotation_hz`.
    pub rotation_jitter: f64,
    /// Shortest range that returns, m.
    pub range_min_m: f64,
    /// Longest range that returns, m.
    pub range_max_m: f64,
    /// Range noise σ at zero range, m.
    pub range_noise_m: f64,
    /// Range noise σ growth with the square of the range, 1/m (σ = a + b r²).
    pub range_noise_per_m2: f64,
    /// Range quantisation, m (0: none).
    pub range_resolution_m: f64,
    /// Angle noise σ, rad.
    pub angle_noise_rad: f64,
    /// Fraction of the parallax correction left in the published angle.
    pub parallax_residual: f64,
    /// Beyond this angle between ray and surface normal nothing returns, rad.
    pub max_incidence_rad: f64,
    /// Probability that a sample returns nothing anyway.
    pub dropout: f64,
    /// Position of the LiDAR origin in the body frame, m (as the estimator's
    /// `projection.lidar_in_body_m`).
    pub lidar_in_body_m: [f64; 3],
    /// Rotation `body_from_lidar`, Hamilton `[w, x, y, z]`, normalised on use (identity: the
    /// paper's assumption that the LiDAR frame is the body frame).
    pub body_from_lidar_wxyz: [f64; 4],
}

impl LidarParams {
    /// The YDLIDAR X2.
    pub fn ydlidar_x2() -> Self {
        Self {
            model: LidarModel::X2,
            sample_rate_hz: 3000.0,
            rotation_hz: 6.0,
            rotation_jitter: 0.01,
            range_min_m: 0.12,
            range_max_m: 8.0,
            range_noise_m: 0.004,
            range_noise_per_m2: 0.0008,
            range_resolution_m: 0.00025,
            angle_noise_rad: 0.05f64.to_radians(),
            parallax_residual: 0.05,
            max_incidence_rad: 82f64.to_radians(),
            dropout: 0.01,
            lidar_in_body_m: [0.0; 3],
            body_from_lidar_wxyz: [1.0, 0.0, 0.0, 0.0],
        }
    }

    /// The LDROBOT LD06.
    pub fn ldrobot_ld06() -> Self {
        Self {
            model: LidarModel::Ld06,
            sample_rate_hz: 4500.0,
            rotation_hz: 10.0,
            rotation_jitter: 0.005,
            range_min_m: 0.02,
            range_max_m: 12.0,
            range_noise_m: 0.015,
            range_noise_per_m2: 0.0,
            range_resolution_m: 0.001,
            angle_noise_rad: 0.05f64.to_radians(),
            parallax_residual: 0.0,
            max_incidence_rad: 80f64.to_radians(),
            dropout: 0.01,
            lidar_in_body_m: [0.0; 3],
            body_from_lidar_wxyz: [1.0, 0.0, 0.0, 0.0],
        }
    }

    /// The mounting as a transform.
    pub fn body_from_lidar(&self) -> Isometry3<f64> {
        let [w, x, y, z] = self.body_from_lidar_wxyz;
        let [px, py, pz] = self.lidar_in_body_m;
        Isometry3::from_parts(
            Translation3::new(px, py, pz),
            UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
        )
    }

    /// The first value out of range, with its key under `sim.lidar`.
    pub fn validate(&self) -> Result<(), Invalid> {
        check_range("sim.lidar.sample_rate_hz", self.sample_rate_hz, 10.0, 1e6)?;
        check_range("sim.lidar.rotation_hz", self.rotation_hz, 0.5, 100.0)?;
        // One revolution must fit a scan.
        if self.sample_rate_hz / self.rotation_hz > 0.9 * kestrel_types::LIDAR_SCAN_CAPACITY as f64 {
            return Err(Invalid::new("sim.lidar.sample_rate_hz", "gives more points per revolution than a scan holds"));
        }
        check_range("sim.lidar.rotation_jitter", self.rotation_jitter, 0.0, 0.2)?;
        check_range("sim.lidar.range_min_m", self.range_min_m, 0.0, self.range_max_m)?;
        check_range("sim.lidar.range_max_m", self.range_max_m, 0.1, 1000.0)?;
        check_range("sim.lidar.range_noise_m", self.range_noise_m, 0.0, 1.0)?;
        check_range("sim.lidar.range_noise_per_m2", self.range_noise_per_m2, 0.0, 1.0)?;
        check_range("sim.lidar.range_resolution_m", self.range_resolution_m, 0.0, 0.1)?;
        check_range("sim.lidar.angle_noise_rad", self.angle_noise_rad, 0.0, 0.1)?;
        check_range("sim.lidar.parallax_residual", self.parallax_residual, -1.0, 1.0)?;
        check_range("sim.lidar.max_incidence_rad", self.max_incidence_rad, 0.0, std::f64::consts::FRAC_PI_2)?;
        check_range("sim.lidar.dropout", self.dropout, 0.0, 1.0)?;
        let q = self.body_from_lidar_wxyz;
        let norm = q.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm.is_nan() || norm <= 1e-6 || !self.lidar_in_body_m.iter().all(|x| x.is_finite()) {
            return Err(Invalid::new(
                "sim.lidar.body_from_lidar_wxyz",
                "must be a non-zero quaternion (and lidar_in_body_m finite)",
            ));
        }
        Ok(())
    }

    /// A perfect scanner with the X2's timing and range limits: no noise, no angle error,
    /// no dropouts, no motor jitter (for checking the ray casting itself).
    pub fn ideal() -> Self {
        Self {
            rotation_jitter: 0.0,
            range_noise_m: 0.0,
            range_noise_per_m2: 0.0,
            range_resolution_m: 0.0,
            angle_noise_rad: 0.0,
            parallax_residual: 0.0,
            max_incidence_rad: std::f64::consts::FRAC_PI_2,
            dropout: 0.0,
            ..Self::ydlidar_x2()
        }
    }
}

impl Default for LidarParams {
    fn default() -> Self {
        Self::ydlidar_x2()
    }
}

/// `[sim.lidar]` as written: a model and the figures that replace its own.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct LidarSection {
    model: LidarModel,
    sample_rate_hz: Option<f64>,
    rotation_hz: Option<f64>,
    rotation_jitter: Option<f64>,
    range_min_m: Option<f64>,
    range_max_m: Option<f64>,
    range_noise_m: Option<f64>,
    range_noise_per_m2: Option<f64>,
    range_resolution_m: Option<f64>,
    angle_noise_rad: Option<f64>,
    parallax_residual: Option<f64>,
    max_incidence_rad: Option<f64>,
    dropout: Option<f64>,
    lidar_in_body_m: Option<[f64; 3]>,
    body_from_lidar_wxyz: Option<[f64; 4]>,
}

impl From<LidarSection> for LidarParams {
    fn from(s: LidarSection) -> Self {
        let d = s.model.params();
        Self {
            model: s.model,
            sample_rate_hz: s.sample_rate_hz.unwrap_or(d.sample_rate_hz),
            rotation_hz: s.rotation_hz.unwrap_or(d.rotation_hz),
            rotation_jitter: s.rotation_jitter.unwrap_or(d.rotation_jitter),
            range_min_m: s.range_min_m.unwrap_or(d.range_min_m),
            range_max_m: s.range_max_m.unwrap_or(d.range_max_m),
            range_noise_m: s.range_noise_m.unwrap_or(d.range_noise_m),
            range_noise_per_m2: s.range_noise_per_m2.unwrap_or(d.range_noise_per_m2),
            range_resolution_m: s.range_resolution_m.unwrap_or(d.range_resolution_m),
            angle_noise_rad: s.angle_noise_rad.unwrap_or(d.angle_noise_rad),
            parallax_residual: s.parallax_residual.unwrap_or(d.parallax_residual),
            max_incidence_rad: s.max_incidence_rad.unwrap_or(d.max_incidence_rad),
            dropout: s.dropout.unwrap_or(d.dropout),
            lidar_in_body_m: s.lidar_in_body_m.unwrap_or(d.lidar_in_body_m),
            body_from_lidar_wxyz: s.body_from_lidar_wxyz.unwrap_or(d.body_from_lidar_wxyz),
        }
    }
}

/// The X2's parallax correction for a range, rad.
pub fn x2_parallax_correction_rad(range_m: f64) -> f64 {
    let d_mm = range_m * 1000.0;
    (21.8 * (155.3 - d_mm) / (155.3 * d_mm)).atan()
}

/// The scanner's revolutions, one at a time, in time order.
#[derive(Debug, Clone)]
pub struct LidarStream {
    motion: Arc<Motion>,
    world: Arc<World>,
    params: LidarParams,
    body_from_lidar: Isometry3<f64>,
    rand: Rand,
    base_stamp_ns: u64,
    sample: u64,
    head_rad: f64,
    rev_rate_hz: f64,
    seq: u64,
}

impl LidarStream {
    /// Scans of `world` from a body following `motion`, noise from `seed`, scenario time 0
    /// stamped `base_stamp_ns`. The head starts at angle 0 at time 0.
    pub fn new(motion: Arc<Motion>, world: Arc<World>, params: LidarParams, seed: u64, base_stamp_ns: u64) -> Self {
        let mut rand = Rand::new(seed, Stream::LidarNoise);
        let rev_rate_hz = params.rotation_hz * (1.0 + params.rotation_jitter * rand.normal());
        let body_from_lidar = params.body_from_lidar();
        Self {
            motion,
            world,
            params,
            body_from_lidar,
            rand,
            base_stamp_ns,
            sample: 0,
            head_rad: 0.0,
            rev_rate_hz,
            seq: 0,
        }
    }

    fn sample_time_s(&self, sample: u64) -> f64 {
        sample as f64 / self.params.sample_rate_hz
    }

    /// Scenario time at which the scan being built now will be complete (its last point), s:
    /// an estimate for pacing a live run.
    pub fn next_scan_end_s(&self) -> f64 {
        let left = (TAU - self.head_rad) / (TAU * self.rev_rate_hz);
        self.sample_time_s(self.sample) + left
    }

    /// Stamp the next revolution will carry (its first point), ns.
    pub fn next_scan_stamp_ns(&self) -> u64 {
        self.base_stamp_ns + clock::s_to_ns(self.sample_time_s(self.sample))
    }

    /// Passes over the next revolution without measuring it: the same random numbers are
    /// drawn as [`Self::next_scan`] draws, so the revolutions after it are the ones a full
    /// run makes, but no ray is cast. A sensor switched on mid-run (a restarted simulated
    /// LiDAR) catches up to now this way instead of tracing every revolution it missed.
    /// False when the scenario ends first.
    pub fn skip_scan(&mut self) -> bool {
        let duration = self.motion.duration_s();
        let step_rad = TAU * self.rev_rate_hz / self.params.sample_rate_hz;
        loop {
            if self.sample_time_s(self.sample) > duration {
                return false;
            }
            // `measure` draws these three for every sample.
            let _ = (self.rand.normal(), self.rand.normal(), self.rand.uniform());
            if self.advance(step_rad) {
                break;
            }
        }
        self.seq += 1;
        true
    }

    /// The head turns on to the next sample; true when that completes the revolution (and
    /// the next one's rate is drawn).
    fn advance(&mut self, step_rad: f64) -> bool {
        self.sample += 1;
        self.head_rad += step_rad;
        if self.head_rad < TAU {
            return false;
        }
        self.head_rad -= TAU;
        self.rev_rate_hz = self.params.rotation_hz * (1.0 + self.params.rotation_jitter * self.rand.normal());
        true
    }

    /// The range the scanner measures along the unit `dir_world` from `origin`, 0 for no
    /// return, before noise.
    fn true_range(&self, origin: &Point3<f64>, dir_world: &Vector3<f64>, t_s: f64) -> f64 {
        let p = &self.params;
        match self.world.cast_at(origin, dir_world, p.range_max_m, t_s) {
            Some(hit) if hit.material == Material::Opaque => {
                let incidence = hit.normal.dot(dir_world).abs().clamp(0.0, 1.0).acos();
                if hit.distance_m < p.range_min_m || incidence > p.max_incidence_rad { 0.0 } else { hit.distance_m }
            }
            _ => 0.0,
        }
    }

    /// Fills `scan` with the next complete revolution; false when the scenario ends first
    /// (the partial revolution is dropped). Allocates nothing.
    pub fn next_scan(&mut self, scan: &mut LidarScan) -> bool {
        scan.clear();
        let duration = self.motion.duration_s();
        let step_rad = TAU * self.rev_rate_hz / self.params.sample_rate_hz;
        let first = self.sample;
        let first_ns = clock::s_to_ns(self.sample_time_s(first));
        loop {
            let t = self.sample_time_s(self.sample);
            if t > duration {
                return false;
            }
            let state = self.motion.state(t);
            let world_from_lidar =
                nalgebra::Isometry3::from_parts(state.position_m.into(), state.world_from_body) * self.body_from_lidar;
            let bearing = self.head_rad;
            let dir = world_from_lidar.rotation * Vector3::new(bearing.cos(), bearing.sin(), 0.0);
            let origin = Point3::from(world_from_lidar.translation.vector);
            let range = self.true_range(&origin, &dir, t);
            let (range_m, angle) = self.measure(range, bearing);
            let offset_ns = clock::s_to_ns(t).saturating_sub(first_ns);
            scan.push(u32::try_from(offset_ns).unwrap_or(u32::MAX), angle as f32, range_m as f32, 0);
            if self.advance(step_rad) {
                break;
            }
        }
        let n = scan.len();
        scan.seq = self.seq;
        scan.stamp_ns = self.base_stamp_ns + first_ns;
        scan.duration_ns = if n > 0 { u64::from(scan.time_offset_ns[n - 1]) } else { 0 };
        self.seq += 1;
        true
    }

    /// Noise, quantisation, dropouts and the published angle for a true range and bearing.
    fn measure(&mut self, range: f64, bearing: f64) -> (f64, f64) {
        let p = &self.params;
        // Draw every number for every sample, returned or not, so one change in the world
        // does not shift the noise of all later samples.
        let (n_range, n_angle, u_drop) = (self.rand.normal(), self.rand.normal(), self.rand.uniform());
        let mut published = bearing + p.angle_noise_rad * n_angle;
        if range <= 0.0 || u_drop < p.dropout {
            return (0.0, published.rem_euclid(TAU));
        }
        let sigma = p.range_noise_m + p.range_noise_per_m2 * range * range;
        let mut r = range + sigma * n_range;
        if p.range_resolution_m > 0.0 {
            r = (r / p.range_resolution_m).round() * p.range_resolution_m;
        }
        if !(p.range_min_m..=p.range_max_m).contains(&r) {
            return (0.0, published.rem_euclid(TAU));
        }
        published += p.parallax_residual * x2_parallax_correction_rad(r);
        (r, published.rem_euclid(TAU))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parallax_correction_matches_the_protocol_figures() {
        // Zero at 155.3 mm, about −6.8° at 1 m, tending to atan(21.8/155.3) = 7.99° in size.
        assert!(x2_parallax_correction_rad(0.1553).abs() < 1e-12);
        assert!((x2_parallax_correction_rad(1.0).to_degrees() + 6.76).abs() < 0.01);
        assert!(x2_parallax_correction_rad(1000.0).to_degrees() + 7.99 < 0.01);
    }
}
