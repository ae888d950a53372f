//! Orientation from gyro and accelerometer (and optionally magnetometer): the complementary
//! filter of Valenti, Dryanovski and Xiao, "Keeping a good attitude" (Sensors 2015), with the
//! arithmetic of the ROS `imu_complementary_filter` (imu_tools), so that its published
//! orientations are reproduced to floating-point noise.
//!
//! Each step: steady-state gyro-bias estimation, gyro prediction (first order, normalised),
//! an accelerometer delta quaternion from the predicted gravity to the measured one, scaled
//! by the (optionally adaptive) gain with LERP, or SLERP below a threshold, then an optional
//! magnetometer delta quaternion about the world z axis only.
//!
//! Conventions: like ROS, the state is kept as `body_from_world` (Valenti's `^L_G q`); what
//! ROS publishes, and what [`ValentiFilter::world_from_body`] returns, is its conjugate: the
//! sensor's orientation in the z-up world.
//!
//! Gains: ROS's gains are per sample, so their meaning changes with the sample rate (0.01 at
//! 100 Hz is a time constant of about 1 s; at 400 Hz it is 0.25 s). Here a gain is given at a
//! reference rate and turned into the per-sample gain of the actual `dt` with the same decay
//! per second: `gain(dt) = 1 − (1 − gain_ref)^(dt · rate_ref)`. [`GainScaling::PerSample`]
//! uses the gain as given, exactly as ROS does.

use kestrel_config::{Invalid, Validate, positive};
use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// How the configured gains relate to the actual sample interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GainScaling {
    /// The gain is the per-sample gain at `reference_rate_hz`; each step uses the gain with
    /// the same decay per second for its own `dt`.
    ReferenceRate,
    /// The gain is used as given at every sample, whatever the rate (the ROS behaviour).
    PerSample,
}

/// Settings of the Valenti filter. Defaults are ROS's gains, at 100 Hz and scaled by `dt`,
/// except where kestrel knows more than the filter: the estimator tells it when the device
/// moves, and while it moves the accelerometer is not trusted (`moving_gain_factor` 0); the
/// gyro bias is re-estimated at standstills by the integrator, so the filter's own
/// steady-state bias estimation is off (at 400 Hz its per-sample thresholds call the slow
/// roll of a foot in stance "steady" and take it for bias). [`FilterConfig::ros`] is the ROS
/// filter exactly.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FilterConfig {
    /// Accelerometer correction gain (ROS `gain_acc`), per sample at `reference_rate_hz`.
    pub gain_acc: f64,
    /// Magnetometer correction gain (ROS `gain_mag`), per sample at `reference_rate_hz`.
    pub gain_mag: f64,
    /// Steady-state bias update gain (ROS `bias_alpha`), per sample at `reference_rate_hz`.
    pub bias_alpha: f64,
    /// The rate at which the gains above hold, Hz.
    pub reference_rate_hz: f64,
    /// Whether gains are scaled with `dt` or used per sample.
    pub gain_scaling: GainScaling,
    /// Lower the accelerometer gain while `| |a| − g | / g` is large (1 below 0.1, 0 at 0.2).
    pub adaptive_gain: bool,
    /// Estimate the gyro bias while the sensor is in a steady state.
    pub bias_estimation: bool,
    /// Use the magnetometer when a sample carries one.
    pub use_mag: bool,
    /// SLERP instead of LERP when the delta quaternion's scalar is below this (ROS: 0, the
    /// paper: 0.9).
    pub slerp_threshold: f64,
    /// Gravity used for the adaptive gain and the steady-state test, m/s² (ROS: 9.81).
    pub gravity_m_s2: f64,
    /// Factor on both correction gains while the device moves (see
    /// [`ValentiFilter::set_moving`]); 1 is the ROS filter. Beyond Valenti: during strong
    /// motion (a foot swinging) the accelerometer is no gravity reference even when its
    /// magnitude happens to be g, which is all the adaptive gain can see.
    pub moving_gain_factor: f64,
    /// Steady state: `| |a| − g |` at most this, m/s² (ROS: 0.1).
    pub steady_accel_tolerance_m_s2: f64,
    /// Steady state: change of each gyro axis since the last sample at most this, rad/s
    /// (ROS: 0.01).
    pub steady_gyro_delta_rad_s: f64,
    /// Steady state: each gyro axis within this of its bias, rad/s (ROS: 0.2).
    pub steady_gyro_rad_s: f64,
    /// When a standstill begins or ends, filter the samples since the time it is dated to
    /// again, with the gains of the new state (the estimator does this; the detectors
    /// decide after the fact, and until they do the filter ran with the old state's gains:
    /// at a start, the accelerometer at full gain while the device already accelerates).
    pub refilter_transitions: bool,
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            gain_acc: 0.01,
            gain_mag: 0.01,
            bias_alpha: 0.01,
            reference_rate_hz: 100.0,
            gain_scaling: GainScaling::ReferenceRate,
            adaptive_gain: true,
            bias_estimation: false,
            use_mag: false,
            slerp_threshold: 0.0,
            gravity_m_s2: 9.81,
            moving_gain_factor: 0.0,
            steady_accel_tolerance_m_s2: 0.1,
            steady_gyro_delta_rad_s: 0.01,
            steady_gyro_rad_s: 0.2,
            refilter_transitions: true,
        }
    }
}

impl FilterConfig {
    /// The ROS `imu_complementary_filter` exactly: per-sample gains, no magnetometer.
    pub fn ros(gain_acc: f64, bias_estimation: bool, adaptive_gain: bool) -> Self {
        Self {
            gain_acc,
            bias_estimation,
            adaptive_gain,
            gain_scaling: GainScaling::PerSample,
            moving_gain_factor: 1.0,
            refilter_transitions: false,
            ..Self::default()
        }
    }
}

impl Validate for FilterConfig {
    /// The first key that is out of range, with the reason.
    fn validate(&self) -> Result<(), Invalid> {
        let unit = |v: f64| (0.0..=1.0).contains(&v);
        if !unit(self.gain_acc) {
            return Err(Invalid::new("gain_acc", "must be in [0, 1]"));
        }
        if !unit(self.gain_mag) {
            return Err(Invalid::new("gain_mag", "must be in [0, 1]"));
        }
        if !unit(self.bias_alpha) {
            return Err(Invalid::new("bias_alpha", "must be in [0, 1]"));
        }
        positive(&[("reference_rate_hz", self.reference_rate_hz)])?;
        if !(0.0..=1.0).contains(&self.moving_gain_factor) {
            return Err(Invalid::new("moving_gain_factor", "must be in [0, 1]"));
        }
        if !(-1.0..=1.0).contains(&self.slerp_threshold) {
            return Err(Invalid::new("slerp_threshold", "must be in [-1, 1]"));
        }
        positive(&[("gravity_m_s2", self.gravity_m_s2)])?;
        for (key, v) in [
            ("steady_accel_tolerance_m_s2", self.steady_accel_tolerance_m_s2),
            ("steady_gyro_delta_rad_s", self.steady_gyro_delta_rad_s),
            ("steady_gyro_rad_s", self.steady_gyro_rad_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Invalid::new(key, "must be a non-negative number"));
            }
        }
        Ok(())
    }
}

/// A quaternion as ROS's filter keeps it: four scalars, `w` first.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Q {
    w: f64,
    x: f64,
    y: f64,
    z: f64,
}

impl Q {
    const IDENTITY: Q = Q { w: 1.0, x: 0.0, y: 0.0, z: 0.0 };

    fn normalized(self) -> Q {
        let n = (self.w * self.w + self.x * self.x + self.y * self.y + self.z * self.z).sqrt();
        Q { w: self.w / n, x: self.x / n, y: self.y / n, z: self.z / n }
    }

    /// Hamilton product `self ⊗ q`.
    fn mul(self, q: Q) -> Q {
        let p = self;
        Q {
            w: p.w * q.w - p.x * q.x - p.y * q.y - p.z * q.z,
            x: p.w * q.x + p.x * q.w + p.y * q.z - p.z * q.y,
            y: p.w * q.y - p.x * q.z + p.y * q.w + p.z * q.x,
            z: p.w * q.z + p.x * q.y - p.y * q.x + p.z * q.w,
        }
    }

    /// Rotates `v` by this quaternion (`q v q*`).
    fn rotate(self, v: [f64; 3]) -> [f64; 3] {
        let Q { w, x, y, z } = self;
        let [a, b, c] = v;
        [
            (w * w + x * x - y * y - z * z) * a + 2.0 * (x * y - w * z) * b + 2.0 * (x * z + w * y) * c,
            2.0 * (x * y + w * z) * a + (w * w - x * x + y * y - z * z) * b + 2.0 * (y * z - w * x) * c,
            2.0 * (x * z - w * y) * a + 2.0 * (y * z + w * x) * b + (w * w - x * x - y * y + z * z) * c,
        ]
    }

    fn conjugate(self) -> Q {
        Q { w: self.w, x: -self.x, y: -self.y, z: -self.z }
    }
}

fn normalize3(v: [f64; 3]) -> Option<[f64; 3]> {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    (n > 0.0 && n.is_finite()).then(|| [v[0] / n, v[1] / n, v[2] / n])
}

/// `body_from_world` with zero yaw from a unit accelerometer reading (ROS `getMeasurement`).
fn from_accel(a: [f64; 3]) -> Q {
    let [ax, ay, az] = a;
    if az >= 0.0 {
        let w = ((az + 1.0) * 0.5).sqrt();
        Q { w, x: -ay / (2.0 * w), y: ax / (2.0 * w), z: 0.0 }
    } else {
        let x = ((1.0 - az) * 0.5).sqrt();
        Q { w: -ay / (2.0 * x), x, y: 0.0, z: ax / (2.0 * x) }
    }
}

/// The rotation about z that takes the horizontal part of `l` onto +x (ROS magnetometer
/// quaternion); identity when `l` has no horizontal part.
fn heading_delta(l: [f64; 3]) -> Q {
    let gamma = l[0] * l[0] + l[1] * l[1];
    if gamma <= 0.0 {
        return Q::IDENTITY;
    }
    let beta = (gamma + l[0] * gamma.sqrt()).sqrt();
    if beta <= 0.0 {
        // Field points exactly along −x: half a turn.
        return Q { w: 0.0, x: 0.0, y: 0.0, z: 1.0 };
    }
    Q { w: beta / (2.0 * gamma).sqrt(), x: 0.0, y: 0.0, z: l[1] / (2.0_f64.sqrt() * beta) }
}

/// Scales a delta quaternion towards identity by `gain` (ROS `scaleQuaternion`).
fn scale_delta(gain: f64, dq: Q, slerp_threshold: f64) -> Q {
    let scaled = if dq.w < slerp_threshold {
        let angle = dq.w.clamp(-1.0, 1.0).acos();
        let s = angle.sin();
        if s.abs() < 1e-12 {
            dq
        } else {
            let a = (angle * (1.0 - gain)).sin() / s;
            let b = (angle * gain).sin() / s;
            Q { w: a + b * dq.w, x: b * dq.x, y: b * dq.y, z: b * dq.z }
        }
    } else {
        Q { w: (1.0 - gain) + gain * dq.w, x: gain * dq.x, y: gain * dq.y, z: gain * dq.z }
    };
    scaled.normalized()
}

/// The per-sample gain for a step of `dt` seconds.
fn step_gain(config: &FilterConfig, gain: f64, dt_s: f64) -> f64 {
    match config.gain_scaling {
        GainScaling::PerSample => gain,
        GainScaling::ReferenceRate => 1.0 - (1.0 - gain).powf(dt_s * config.reference_rate_hz),
    }
}

/// The Valenti complementary filter. Allocation-free; one call per IMU sample.
#[derive(Debug, Clone)]
pub struct ValentiFilter {
    config: FilterConfig,
    body_from_world: Q,
    initialized: bool,
    steady_state: bool,
    gyro_prev_rad_s: [f64; 3],
    gyro_bias_rad_s: [f64; 3],
    moving: bool,
}

impl ValentiFilter {
    /// A filter that initialises itself from the first accelerometer reading.
    pub fn new(config: FilterConfig) -> Self {
        Self {
            config,
            body_from_world: Q::IDENTITY,
            initialized: false,
            steady_state: false,
            gyro_prev_rad_s: [0.0; 3],
            gyro_bias_rad_s: [0.0; 3],
            moving: false,
        }
    }

    /// Tells the filter whether the device moves now (from a standstill detector); while it
    /// does, the correction gains are scaled by `moving_gain_factor`.
    pub fn set_moving(&mut self, moving: bool) {
        self.moving = moving;
    }

    fn gain_factor(&self) -> f64 {
        if self.moving { self.config.moving_gain_factor } else { 1.0 }
    }

    /// The settings in use.
    pub fn config(&self) -> &FilterConfig {
        &self.config
    }

    /// True once the first sample has set the orientation.
    pub fn is_initialized(&self) -> bool {
        self.initialized
    }

    /// True when the last step found the sensor in a steady state (bias estimation only).
    pub fn steady_state(&self) -> bool {
        self.steady_state
    }

    /// The gyro bias being removed, rad/s.
    pub fn gyro_bias_rad_s(&self) -> Vector3<f64> {
        Vector3::from(self.gyro_bias_rad_s)
    }

    /// Replaces the gyro bias (e.g. with one re-estimated at a standstill).
    pub fn set_gyro_bias_rad_s(&mut self, bias: Vector3<f64>) {
        self.gyro_bias_rad_s = [bias.x, bias.y, bias.z];
    }

    /// Puts the filter back into the state it had after a past sample: that sample's output
    /// orientation and its (calibrated) rate, which the steady-state test compares with the
    /// next one. The bias is left as it is. For filtering past samples again once a
    /// detector has dated a change of state into the past.
    pub fn restore(&mut self, world_from_body: &UnitQuaternion<f64>, gyro_rad_s: &Vector3<f64>) {
        let q = world_from_body.quaternion();
        self.body_from_world = Q { w: q.w, x: -q.i, y: -q.j, z: -q.k };
        self.gyro_prev_rad_s = [gyro_rad_s.x, gyro_rad_s.y, gyro_rad_s.z];
        self.initialized = true;
    }

    /// The sensor's orientation in the z-up world (what ROS publishes).
    pub fn world_from_body(&self) -> UnitQuaternion<f64> {
        let q = self.body_from_world.conjugate();
        UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(q.w, q.x, q.y, q.z))
    }

    /// One step. `dt_s` is the time since the previous sample; the first call only
    /// initialises from the accelerometer (and magnetometer), and a step with `dt_s <= 0` or
    /// a zero accelerometer reading changes nothing. Returns the new `world_from_body`.
    pub fn update(
        &mut self,
        gyro_rad_s: &Vector3<f64>,
        accel: &Vector3<f64>,
        mag: Option<&Vector3<f64>>,
        dt_s: f64,
    ) -> UnitQuaternion<f64> {
        let a = [accel.x, accel.y, accel.z];
        let w = [gyro_rad_s.x, gyro_rad_s.y, gyro_rad_s.z];
        let mag = if self.config.use_mag { mag.map(|m| [m.x, m.y, m.z]) } else { None };
        let Some(a_unit) = normalize3(a) else {
            return self.world_from_body();
        };
        if !self.initialized {
            let q_acc = from_accel(a_unit);
            self.body_from_world = match mag {
                Some(m) => {
                    // The field in the zero-yaw intermediate frame, then the yaw that
                    // brings it into the x–z plane.
                    let l = q_acc.rotate_inverse(m);
                    q_acc.mul(heading_delta(l))
                }
                None => q_acc,
            };
            self.initialized = true;
            return self.world_from_body();
        }
        if !(dt_s > 0.0) {
            return self.world_from_body();
        }
        if self.config.bias_estimation && !(self.moving && self.config.moving_gain_factor < 1.0) {
            self.update_bias(a, w, dt_s);
        }
        let q_pred = self.predict(w, dt_s);

        // Measured gravity in the world by the inverse predicted state; the delta quaternion
        // turns it onto +z.
        let g = q_pred.conjugate().rotate(a_unit);
        let dw = ((g[2] + 1.0) * 0.5).sqrt();
        let dq_acc = Q { w: dw, x: -g[1] / (2.0 * dw), y: g[0] / (2.0 * dw), z: 0.0 };
        let mut gain = step_gain(&self.config, self.config.gain_acc, dt_s) * self.gain_factor();
        if self.config.adaptive_gain {
            gain *= self.adaptive_factor(a);
        }
        let mut q = q_pred.mul(scale_delta(gain, dq_acc, self.config.slerp_threshold));

        if let Some(m) = mag {
            let l = q.conjugate().rotate(m);
            let dq_mag = heading_delta(l);
            let gain_mag = step_gain(&self.config, self.config.gain_mag, dt_s) * self.gain_factor();
            q = q.mul(scale_delta(gain_mag, dq_mag, self.config.slerp_threshold));
        }
        self.body_from_world = q.normalized();
        self.world_from_body()
    }

    /// ROS `updateBiases`: low-pass the gyro into the bias while the sensor is steady.
    fn update_bias(&mut self, a: [f64; 3], w: [f64; 3], dt_s: f64) {
        let c = &self.config;
        let norm = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        let steady = (norm - c.gravity_m_s2).abs() <= c.steady_accel_tolerance_m_s2
            && (0..3).all(|i| (w[i] - self.gyro_prev_rad_s[i]).abs() <= c.steady_gyro_delta_rad_s)
            && (0..3).all(|i| (w[i] - self.gyro_bias_rad_s[i]).abs() <= c.steady_gyro_rad_s);
        self.steady_state = steady;
        if steady {
            let alpha = step_gain(c, c.bias_alpha, dt_s);
            for i in 0..3 {
                self.gyro_bias_rad_s[i] += alpha * (w[i] - self.gyro_bias_rad_s[i]);
            }
        }
        self.gyro_prev_rad_s = w;
    }

    /// ROS `getPrediction`: first-order integration of the unbiased rate, normalised.
    fn predict(&self, w: [f64; 3], dt_s: f64) -> Q {
        let [wx, wy, wz] =
            [w[0] - self.gyro_bias_rad_s[0], w[1] - self.gyro_bias_rad_s[1], w[2] - self.gyro_bias_rad_s[2]];
        let q = self.body_from_world;
        let h = 0.5 * dt_s;
        Q {
            w: q.w + h * (wx * q.x + wy * q.y + wz * q.z),
            x: q.x + h * (-wx * q.w - wy * q.z + wz * q.y),
            y: q.y + h * (wx * q.z - wy * q.w - wz * q.x),
            z: q.z + h * (-wx * q.y + wy * q.x - wz * q.w),
        }
        .normalized()
    }

    /// ROS `getAdaptiveGain` factor: 1 below 10 % gravity error, 0 above 20 %, linear between.
    fn adaptive_factor(&self, a: [f64; 3]) -> f64 {
        let g = self.config.gravity_m_s2;
        let norm = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        let error = (norm - g).abs() / g;
        const E1: f64 = 0.1;
        const E2: f64 = 0.2;
        if error < E1 {
            1.0
        } else if error < E2 {
            let m = 1.0 / (E1 - E2);
            m * error + (1.0 - m * E1)
        } else {
            0.0
        }
    }
}

impl Q {
    /// Rotates `v` by the inverse of this quaternion (`q* v q`).
    fn rotate_inverse(self, v: [f64; 3]) -> [f64; 3] {
        self.conjugate().rotate(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn angle_deg(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
        a.angle_to(b).to_degrees()
    }

    #[test]
    fn first_sample_levels_the_sensor_from_gravity() {
        let mut f = ValentiFilter::new(FilterConfig::default());
        // Tilted 30° about x: gravity reads in +y and +z.
        let tilt = UnitQuaternion::from_euler_angles(30f64.to_radians(), 0.0, 0.0);
        let a_body = tilt.inverse() * Vector3::new(0.0, 0.0, 9.81);
        let q = f.update(&Vector3::zeros(), &a_body, None, 0.0);
        assert!(angle_deg(&q, &tilt) < 1e-9, "{q:?}");
        // World gravity from the body reading points up.
        let up = q * a_body;
        assert!((up.normalize() - Vector3::z()).norm() < 1e-12);
    }

    #[test]
    fn upside_down_start_uses_the_other_branch() {
        let mut f = ValentiFilter::new(FilterConfig::default());
        let a_body = Vector3::new(0.3, -0.2, -9.8);
        let q = f.update(&Vector3::zeros(), &a_body, None, 0.0);
        assert!(((q * a_body).normalize() - Vector3::z()).norm() < 1e-12);
    }

    #[test]
    fn pure_rotation_about_z_is_followed_by_the_gyro() {
        let mut f = ValentiFilter::new(FilterConfig { bias_estimation: false, ..FilterConfig::default() });
        let g = Vector3::new(0.0, 0.0, 9.81);
        f.update(&Vector3::zeros(), &g, None, 0.0);
        let rate = Vector3::new(0.0, 0.0, 1.0);
        let mut q = UnitQuaternion::identity();
        for _ in 0..1000 {
            q = f.update(&rate, &g, None, 0.001);
        }
        let yaw = q.euler_angles().2;
        assert!((yaw - 1.0).abs() < 1e-3, "yaw {yaw}");
    }

    #[test]
    fn reference_rate_gain_is_rate_independent() {
        // A tilt error decays the same way in one second at 100 Hz and at 400 Hz.
        let run = |rate_hz: f64| {
            let mut f = ValentiFilter::new(FilterConfig {
                bias_estimation: false,
                adaptive_gain: false,
                ..FilterConfig::default()
            });
            f.update(&Vector3::zeros(), &Vector3::new(0.0, 0.0, 9.81), None, 0.0);
            let tilted = UnitQuaternion::from_euler_angles(0.2, 0.0, 0.0).inverse() * Vector3::new(0.0, 0.0, 9.81);
            let n = rate_hz as usize;
            let mut q = UnitQuaternion::identity();
            for _ in 0..n {
                q = f.update(&Vector3::zeros(), &tilted, None, 1.0 / rate_hz);
            }
            q.euler_angles().0
        };
        let (a, b) = (run(100.0), run(400.0));
        assert!((a - b).abs() < 2e-3, "{a} vs {b}");
        assert!(a > 0.05 && a < 0.19, "{a}");
    }

    #[test]
    fn steady_bias_estimation_converges_to_the_constant_rate() {
        let mut f = ValentiFilter::new(FilterConfig::ros(0.01, true, true));
        let g = Vector3::new(0.0, 0.0, 9.81);
        let bias = Vector3::new(0.01, -0.02, 0.005);
        for _ in 0..2000 {
            f.update(&bias, &g, None, 0.01);
        }
        assert!(f.steady_state());
        assert!((f.gyro_bias_rad_s() - bias).norm() < 1e-6);
    }

    #[test]
    fn magnetometer_sets_heading_to_north() {
        let mut f = ValentiFilter::new(FilterConfig { use_mag: true, ..FilterConfig::default() });
        // Level sensor yawed by 40°: the field (north = world +x, dipping down) reads rotated.
        let yaw = UnitQuaternion::from_euler_angles(0.0, 0.0, 40f64.to_radians());
        let m_world = Vector3::new(20.0, 0.0, -40.0);
        let m_body = yaw.inverse() * m_world;
        let q = f.update(&Vector3::zeros(), &Vector3::new(0.0, 0.0, 9.81), Some(&m_body), 0.0);
        assert!(angle_deg(&q, &yaw) < 1e-9, "{:?}", q.euler_angles());
        // And the correction pulls a heading error back.
        let mut q = q;
        let off = UnitQuaternion::from_euler_angles(0.0, 0.0, 60f64.to_radians());
        let m_off = off.inverse() * m_world;
        for _ in 0..3000 {
            q = f.update(&Vector3::zeros(), &Vector3::new(0.0, 0.0, 9.81), Some(&m_off), 0.01);
        }
        assert!(angle_deg(&q, &off) < 0.5, "{:?}", q.euler_angles());
    }

    #[test]
    fn a_restored_filter_goes_on_as_the_original_did() {
        let mut f = ValentiFilter::new(FilterConfig::ros(0.02, true, true));
        let step = |f: &mut ValentiFilter, k: usize| {
            let t = k as f64 * 0.01;
            let gyro = Vector3::new(0.3 * t.sin(), 0.1, -0.2 * t.cos());
            let accel = Vector3::new(0.5 * t.cos(), 0.3, 9.7);
            (f.update(&gyro, &accel, None, if k == 0 { 0.0 } else { 0.01 }), gyro)
        };
        let mut at_50 = None;
        let mut original = Vec::new();
        for k in 0..100 {
            let (q, gyro) = step(&mut f, k);
            if k == 50 {
                at_50 = Some((q, gyro, f.gyro_bias_rad_s()));
            }
            original.push(q);
        }
        let (q, gyro, bias) = at_50.expect("stepped");
        let mut g = ValentiFilter::new(f.config().clone());
        g.set_gyro_bias_rad_s(bias);
        g.restore(&q, &gyro);
        for k in 51..100 {
            assert!(angle_deg(&step(&mut g, k).0, &original[k]) < 1e-9, "sample {k}");
        }
    }

    #[test]
    fn invalid_gain_is_named() {
        let c = FilterConfig { gain_acc: 1.5, ..FilterConfig::default() };
        assert_eq!(c.validate().map_err(|e| e.key), Err("gain_acc".to_string()));
        assert_eq!(FilterConfig::default().validate(), Ok(()));
    }
}
