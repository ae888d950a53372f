//! The error-state Kalman filter of the scan-matching correction (beyond the paper, issue
//! 15): the IMU propagates a nominal state (position, velocity, orientation, accelerometer
//! and gyro biases), a 15-state error covariance follows it, and measurements correct it:
//!
//! - a scan match: the body's x, y and yaw in the world plane, with the match's covariance
//!   ([`crate::scan_match::Match`]), gated by its Mahalanobis distance;
//! - the paper's standstill as a zero-velocity update (ZUPT), refused while the IMU says
//!   the body already accelerates;
//! - the tilt of the Valenti filter (roll and pitch, yaw ignored), at rest: a horizontal
//!   2D LiDAR sees neither roll nor pitch nor z, so those stay the IMU's, as the issue asks
//!   (while moving, the matches' positions observe roll and pitch through the velocity);
//! - the floor, where a tilted scan plane reaches it ([`crate::floor`]): the mean height of
//!   the scan's floor points against the floor's height, which observes z.
//!
//! Formulation as in Solà 2017 (Quaternion kinematics for the error-state Kalman filter),
//! with the attitude error in the world frame: `world_from_body = Exp(δθ) ⊗ q̂`, so a yaw
//! error is `δθ_z` whatever the tilt. Noise densities are per √Hz, so the filter is the same
//! at any IMU rate. Nothing allocates: every matrix is fixed-size on the stack.

use kestrel_config::{Invalid, Validate, positive};
use nalgebra::{Matrix3, SMatrix, SVector, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// χ² quantile (1 degree of freedom, 99.9 %) beyond which a floor height is refused.
const FLOOR_GATE: f64 = 10.83;

/// Error-state size: δp, δv, δθ, δb_a, δb_g.
pub const N: usize = 15;
type Cov = SMatrix<f64, N, N>;
const P: usize = 0;
const V: usize = 3;
const TH: usize = 6;
const BA: usize = 9;
const BG: usize = 12;

/// Noise and update settings of the filter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EskfConfig {
    /// Accelerometer white noise, m/s²/√Hz (the calibration's `[noise]` raises it when larger).
    pub accel_noise_m_s2_sqrt_hz: f64,
    /// Gyro white noise, rad/s/√Hz (likewise).
    pub gyro_noise_rad_s_sqrt_hz: f64,
    /// Accelerometer bias random walk, m/s³/√Hz.
    pub accel_bias_walk_m_s3_sqrt_hz: f64,
    /// Gyro bias random walk, rad/s²/√Hz.
    pub gyro_bias_walk_rad_s2_sqrt_hz: f64,
    /// Initial accelerometer bias uncertainty (1σ), m/s².
    pub initial_accel_bias_m_s2: f64,
    /// Initial gyro bias uncertainty (1σ), rad/s.
    pub initial_gyro_bias_rad_s: f64,
    /// 1σ of the Valenti filter's roll and pitch as a measurement, rad (fused at rest only,
    /// see `estimator::scan_matching`).
    pub tilt_sigma_rad: f64,
    /// The tilt is fused at most this often, s (its errors are correlated from sample to
    /// sample; fusing it at the IMU's rate would trust it too much).
    pub tilt_interval_s: f64,
    /// 1σ of the zero velocity at a standstill, m/s.
    pub zupt_sigma_m_s: f64,
    /// A scan match whose squared Mahalanobis distance from the prediction exceeds this is
    /// refused (χ² with 3 degrees of freedom: 16.3 is the 99.9 % quantile), and so is a
    /// zero-velocity update whose recent velocity change exceeds it.
    pub match_gate: f64,
    /// How much the horizontal states' variance grows per second while the filter keeps
    /// refusing matches (from the second scan in a row that was not fused; 1: never). A run
    /// of refusals means the filter and the LiDAR disagree beyond what both claim, and the
    /// side that is wrong is as often the filter (taught a wrong velocity, tilt or gyro bias
    /// by matches people dragged) as the matches; widened, it lets the matches decide again.
    pub refusal_inflation_per_s: f64,
}

impl Default for EskfConfig {
    fn default() -> Self {
        Self {
            // A walker's or a drone's vibration is larger than a MEMS datasheet's white noise
            // (0.001–0.003 m/s²/√Hz, 0.0001–0.0003 rad/s/√Hz): an order of magnitude above.
            accel_noise_m_s2_sqrt_hz: 0.02,
            gyro_noise_rad_s_sqrt_hz: 0.002,
            accel_bias_walk_m_s3_sqrt_hz: 0.001,
            gyro_bias_walk_rad_s2_sqrt_hz: 0.0001,
            initial_accel_bias_m_s2: 0.2,
            initial_gyro_bias_rad_s: 0.01,
            tilt_sigma_rad: 0.02,
            tilt_interval_s: 0.1,
            zupt_sigma_m_s: 0.01,
            match_gate: 16.3,
            refusal_inflation_per_s: 10.0,
        }
    }
}

impl Validate for EskfConfig {
    /// The first key that is out of range, with the reason.
    fn validate(&self) -> Result<(), Invalid> {
        positive(&[
            ("accel_noise_m_s2_sqrt_hz", self.accel_noise_m_s2_sqrt_hz),
            ("gyro_noise_rad_s_sqrt_hz", self.gyro_noise_rad_s_sqrt_hz),
            ("accel_bias_walk_m_s3_sqrt_hz", self.accel_bias_walk_m_s3_sqrt_hz),
            ("gyro_bias_walk_rad_s2_sqrt_hz", self.gyro_bias_walk_rad_s2_sqrt_hz),
            ("initial_accel_bias_m_s2", self.initial_accel_bias_m_s2),
            ("initial_gyro_bias_rad_s", self.initial_gyro_bias_rad_s),
            ("tilt_sigma_rad", self.tilt_sigma_rad),
            ("tilt_interval_s", self.tilt_interval_s),
            ("zupt_sigma_m_s", self.zupt_sigma_m_s),
            ("match_gate", self.match_gate),
        ])?;
        if !(self.refusal_inflation_per_s.is_finite() && self.refusal_inflation_per_s >= 1.0) {
            return Err(Invalid::new("refusal_inflation_per_s", "must be a number of at least 1 (1: off)"));
        }
        Ok(())
    }
}

/// Time constant of the filter's recent velocity change (a leaky integral of its world-frame
/// acceleration), s: about the span over which the standstill detectors decide a start late
/// (the IMU's variance window is 0.1 s; the LiDAR's revolutions more), short enough that a
/// walk's first step shows within it.
const RECENT_DV_TIME_CONSTANT_S: f64 = 0.2;

/// Where widening stops, m² of horizontal position variance ((100 m)²): far beyond any
/// match's distance from the prediction, so the gate is open long before, and finite
/// however long the refusals last (a LiDAR that cannot be fused at all).
const MAX_WIDENED_VARIANCE_M2: f64 = 1e4;

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Yaw (about world z) of `q`, rad.
pub fn yaw(q: &UnitQuaternion<f64>) -> f64 {
    q.euler_angles().2
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

/// The filter. See the module documentation.
#[derive(Debug, Clone)]
pub struct Eskf {
    config: EskfConfig,
    gravity: Vector3<f64>,
    position_m: Vector3<f64>,
    velocity_m_s: Vector3<f64>,
    world_from_body: UnitQuaternion<f64>,
    accel_bias_m_s2: Vector3<f64>,
    gyro_bias_rad_s: Vector3<f64>,
    cov: Cov,
    /// The velocity change the IMU made over about the last [`RECENT_DV_TIME_CONSTANT_S`]
    /// (world frame, m/s): see [`Eskf::zero_velocity`].
    recent_dv_m_s: Vector3<f64>,
    /// The last specific force, world frame, m/s².
    specific_force_world_m_s2: Vector3<f64>,
}

/// The filter's nominal state, as a checkpoint carries it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EskfState {
    /// Orientation.
    pub world_from_body: UnitQuaternion<f64>,
    /// Position, m.
    pub position_m: Vector3<f64>,
    /// Velocity, m/s.
    pub velocity_m_s: Vector3<f64>,
    /// Accelerometer bias, body frame, m/s².
    pub accel_bias_m_s2: Vector3<f64>,
    /// Gyro bias, body frame, rad/s.
    pub gyro_bias_rad_s: Vector3<f64>,
}

impl Eskf {
    /// At rest at the origin with orientation `world_from_body` (its yaw defines the world's
    /// x axis), the biases zero with their initial uncertainty.
    pub fn new(config: EskfConfig, gravity_m_s2: f64, world_from_body: UnitQuaternion<f64>) -> Self {
        let mut cov = Cov::zeros();
        let mut diag = |at: usize, sigma: f64| {
            for i in at..at + 3 {
                cov[(i, i)] = sigma * sigma;
            }
        };
        diag(V, 0.01);
        diag(TH, config.tilt_sigma_rad);
        diag(BA, config.initial_accel_bias_m_s2);
        diag(BG, config.initial_gyro_bias_rad_s);
        // The start defines the world's yaw and origin: no uncertainty there.
        cov[(TH + 2, TH + 2)] = 0.0;
        Self {
            config,
            gravity: Vector3::new(0.0, 0.0, -gravity_m_s2),
            position_m: Vector3::zeros(),
            velocity_m_s: Vector3::zeros(),
            world_from_body,
            accel_bias_m_s2: Vector3::zeros(),
            gyro_bias_rad_s: Vector3::zeros(),
            cov,
            recent_dv_m_s: Vector3::zeros(),
            specific_force_world_m_s2: Vector3::new(0.0, 0.0, gravity_m_s2),
        }
    }

    /// Going on from a restarted estimator's checkpoint: this state, with the covariance of a
    /// fresh start (the yaw and position the checkpoint had define them from here on).
    pub fn resumed(config: EskfConfig, gravity_m_s2: f64, state: &EskfState) -> Self {
        let mut e = Self::new(config, gravity_m_s2, state.world_from_body);
        e.position_m = state.position_m;
        e.velocity_m_s = state.velocity_m_s;
        e.accel_bias_m_s2 = state.accel_bias_m_s2;
        e.gyro_bias_rad_s = state.gyro_bias_rad_s;
        e
    }

    /// Position, m.
    pub fn position_m(&self) -> Vector3<f64> {
        self.position_m
    }

    /// Velocity, m/s.
    pub fn velocity_m_s(&self) -> Vector3<f64> {
        self.velocity_m_s
    }

    /// Orientation.
    pub fn world_from_body(&self) -> UnitQuaternion<f64> {
        self.world_from_body
    }

    /// Accelerometer bias, body frame, m/s².
    pub fn accel_bias_m_s2(&self) -> Vector3<f64> {
        self.accel_bias_m_s2
    }

    /// Gyro bias, body frame, rad/s.
    pub fn gyro_bias_rad_s(&self) -> Vector3<f64> {
        self.gyro_bias_rad_s
    }

    /// The error covariance (δp, δv, δθ, δb_a, δb_g).
    pub fn covariance(&self) -> &Cov {
        &self.cov
    }

    /// The settings.
    pub fn config(&self) -> &EskfConfig {
        &self.config
    }

    /// Raises the white-noise densities to a calibration's measured ones where larger.
    pub fn raise_noise(&mut self, accel_m_s2_sqrt_hz: f64, gyro_rad_s_sqrt_hz: f64) {
        let c = &mut self.config;
        c.accel_noise_m_s2_sqrt_hz = c.accel_noise_m_s2_sqrt_hz.max(accel_m_s2_sqrt_hz);
        c.gyro_noise_rad_s_sqrt_hz = c.gyro_noise_rad_s_sqrt_hz.max(gyro_rad_s_sqrt_hz);
    }

    /// One IMU step of `dt_s` with calibrated specific force and rate (body frame).
    pub fn predict(&mut self, accel_m_s2: &Vector3<f64>, gyro_rad_s: &Vector3<f64>, dt_s: f64) {
        if !(dt_s > 0.0) {
            return;
        }
        let r = self.world_from_body.to_rotation_matrix().into_inner();
        let f_world = r * (accel_m_s2 - self.accel_bias_m_s2);
        let a = f_world + self.gravity;
        self.position_m += self.velocity_m_s * dt_s + 0.5 * a * dt_s * dt_s;
        self.velocity_m_s += a * dt_s;
        self.recent_dv_m_s = self.recent_dv_m_s * (-dt_s / RECENT_DV_TIME_CONSTANT_S).exp() + a * dt_s;
        self.specific_force_world_m_s2 = f_world;
        let w = gyro_rad_s - self.gyro_bias_rad_s;
        self.world_from_body *= UnitQuaternion::from_scaled_axis(w * dt_s);

        let mut f = Cov::identity();
        f.fixed_view_mut::<3, 3>(P, V).copy_from(&(Matrix3::identity() * dt_s));
        f.fixed_view_mut::<3, 3>(V, TH).copy_from(&(-skew(&f_world) * dt_s));
        f.fixed_view_mut::<3, 3>(V, BA).copy_from(&(-r * dt_s));
        f.fixed_view_mut::<3, 3>(TH, BG).copy_from(&(-r * dt_s));
        self.cov = f * self.cov * f.transpose();
        let c = &self.config;
        let add = |cov: &mut Cov, at: usize, density: f64| {
            for i in at..at + 3 {
                cov[(i, i)] += density * density * dt_s;
            }
        };
        add(&mut self.cov, V, c.accel_noise_m_s2_sqrt_hz);
        add(&mut self.cov, TH, c.gyro_noise_rad_s_sqrt_hz);
        add(&mut self.cov, BA, c.accel_bias_walk_m_s3_sqrt_hz);
        add(&mut self.cov, BG, c.gyro_bias_walk_rad_s2_sqrt_hz);
    }

    /// The Kalman update with residual `y = z − h(x̂)`, Jacobian `h` and noise `r`; refused
    /// (false) when `y`'s squared Mahalanobis distance exceeds `gate`.
    fn update<const M: usize>(
        &mut self,
        y: &SVector<f64, M>,
        h: &SMatrix<f64, M, N>,
        r: &SMatrix<f64, M, M>,
        gate: f64,
    ) -> bool {
        self.update_only(y, h, r, gate, &[true; N])
    }

    /// [`Self::update`] correcting only the states marked in `corrected`: the others'
    /// errors still count in the residual's expected spread (through `h`), but the
    /// measurement does not move them (a Schmidt, "consider", update; the Joseph form keeps
    /// the covariance right for any gain).
    fn update_only<const M: usize>(
        &mut self,
        y: &SVector<f64, M>,
        h: &SMatrix<f64, M, N>,
        r: &SMatrix<f64, M, M>,
        gate: f64,
        corrected: &[bool; N],
    ) -> bool {
        let s = h * self.cov * h.transpose() + r;
        let Some(s_inv) = s.try_inverse() else { return false };
        if (y.transpose() * s_inv * y)[(0, 0)] > gate {
            return false;
        }
        let mut k = self.cov * h.transpose() * s_inv;
        for (row, &keep) in corrected.iter().enumerate() {
            if !keep {
                k.row_mut(row).fill(0.0);
            }
        }
        let dx = k * y;
        // Joseph form: stays symmetric and positive.
        let i_kh = Cov::identity() - k * h;
        self.cov = i_kh * self.cov * i_kh.transpose() + k * r * k.transpose();
        self.cov = 0.5 * (self.cov + self.cov.transpose());
        self.position_m += dx.fixed_rows::<3>(P);
        self.velocity_m_s += dx.fixed_rows::<3>(V);
        self.world_from_body =
            UnitQuaternion::from_scaled_axis(dx.fixed_rows::<3>(TH).into_owned()) * self.world_from_body;
        self.accel_bias_m_s2 += dx.fixed_rows::<3>(BA);
        self.gyro_bias_rad_s += dx.fixed_rows::<3>(BG);
        true
    }

    /// A standstill: the velocity is zero. Refused (false) when the IMU changed the
    /// velocity over the last `RECENT_DV_TIME_CONSTANT_S` by more than the filter can
    /// explain (χ², 3 degrees of freedom, the match gate's quantile): the detectors decide a
    /// start late, and a gentle start (a drone's, a walker's first step) passes their tests
    /// while it already accelerates; holding it at zero would teach the filter that
    /// acceleration as accelerometer and gyro bias, and its prediction would leave the
    /// matches' gate.
    pub fn zero_velocity(&mut self) -> bool {
        let tau = RECENT_DV_TIME_CONSTANT_S;
        // The leaky integral of white noise of density q has variance q² τ / 2 per axis;
        // what the filter does not know of its own acceleration, δa = −[f]× δθ − R δb_a,
        // is constant over the window and integrates to τ δa. Without that term a filter
        // whose tilt drifted while moving (roll and pitch are fused at rest only) would
        // refuse every standstill and never level again.
        let mut j = SMatrix::<f64, 3, N>::zeros();
        j.fixed_view_mut::<3, 3>(0, TH).copy_from(&(-skew(&self.specific_force_world_m_s2)));
        j.fixed_view_mut::<3, 3>(0, BA).copy_from(&(-self.world_from_body.to_rotation_matrix().into_inner()));
        let white = self.config.accel_noise_m_s2_sqrt_hz.powi(2) * tau / 2.0;
        let cov = Matrix3::identity() * white + j * self.cov * j.transpose() * (tau * tau);
        let Some(info) = cov.try_inverse() else { return false };
        if (self.recent_dv_m_s.transpose() * info * self.recent_dv_m_s)[(0, 0)] > self.config.match_gate {
            return false;
        }
        let mut h = SMatrix::<f64, 3, N>::zeros();
        h.fixed_view_mut::<3, 3>(0, V).copy_from(&Matrix3::identity());
        let r = Matrix3::identity() * self.config.zupt_sigma_m_s.powi(2);
        self.update(&(-self.velocity_m_s), &h, &r, f64::INFINITY)
    }

    /// The roll and pitch of `measured` (the Valenti filter's orientation; its yaw is
    /// ignored).
    pub fn tilt(&mut self, measured: &UnitQuaternion<f64>) {
        let aligned =
            UnitQuaternion::from_euler_angles(0.0, 0.0, yaw(&self.world_from_body) - yaw(measured)) * measured;
        let e = (aligned * self.world_from_body.inverse()).scaled_axis();
        let mut h = SMatrix::<f64, 2, N>::zeros();
        h[(0, TH)] = 1.0;
        h[(1, TH + 1)] = 1.0;
        let r = SMatrix::<f64, 2, 2>::identity() * self.config.tilt_sigma_rad.powi(2);
        self.update(&SVector::<f64, 2>::new(e.x, e.y), &h, &r, f64::INFINITY);
    }

    /// The floor under a tilted scan: its points, placed in the world with the filter's state,
    /// lie `mean_height_m` high on average where the floor is `floor_m` high; `sigma_m` is the
    /// mean's 1σ. The residual `floor − mean` is `δz`; it corrects only the vertical states
    /// (z, its velocity, the accelerometer's bias along z): the points' common error from the
    /// tilt (1 mrad at 5.5 m: 5.5 mm) is left in `sigma_m`, and a floor measurement moves
    /// neither the horizontal states nor the tilt, which the matches hold. (Letting it move
    /// every state, z-only or with the tilt in its Jacobian, gave the same clouds on the
    /// simulated corridor but larger end drifts on some seeds.) False when gated out (χ², 1
    /// degree of freedom, 99.9 %: another floor, a step, furniture taken for the floor).
    pub fn floor(&mut self, floor_m: f64, mean_height_m: f64, sigma_m: f64) -> bool {
        let mut h = SMatrix::<f64, 1, N>::zeros();
        h[(0, P + 2)] = 1.0;
        let r = SMatrix::<f64, 1, 1>::new(sigma_m.powi(2));
        let mut vertical = [false; N];
        for i in [P + 2, V + 2, BA + 2] {
            vertical[i] = true;
        }
        self.update_only(&SVector::<f64, 1>::new(floor_m - mean_height_m), &h, &r, FLOOR_GATE, &vertical)
    }

    /// Widens the horizontal states after `seconds` of refused matches: the variance of the
    /// horizontal position and velocity, the attitude and the horizontal gyro bias grows by
    /// `refusal_inflation_per_s ^ seconds` (their rows and columns of the covariance scaled
    /// by its square root, so it stays positive and keeps its correlations). These are the
    /// states a planar match observes, directly or through the velocity.
    /// The position's variance stops growing at [`MAX_WIDENED_VARIANCE_M2`].
    pub fn widen_horizontal(&mut self, seconds: f64) {
        let largest = self.cov[(P, P)].max(self.cov[(P + 1, P + 1)]);
        let room = (MAX_WIDENED_VARIANCE_M2 / largest).max(1.0);
        let factor = self.config.refusal_inflation_per_s.powf(seconds.max(0.0)).min(room).sqrt();
        let mut d = SVector::<f64, N>::repeat(1.0);
        for i in [P, P + 1, V, V + 1, TH, TH + 1, TH + 2, BG, BG + 1] {
            d[i] = factor;
        }
        let d = Cov::from_diagonal(&d);
        self.cov = d * self.cov * d;
    }

    /// A scan match: the body at `(x, y)` m with yaw `yaw` rad in the world plane, with
    /// covariance `covariance` (x, y, yaw). False when gated out.
    pub fn planar_pose(&mut self, x: f64, y: f64, yaw_rad: f64, covariance: &Matrix3<f64>) -> bool {
        let residual =
            Vector3::new(x - self.position_m.x, y - self.position_m.y, wrap(yaw_rad - yaw(&self.world_from_body)));
        let mut h = SMatrix::<f64, 3, N>::zeros();
        h[(0, P)] = 1.0;
        h[(1, P + 1)] = 1.0;
        h[(2, TH + 2)] = 1.0;
        self.update(&residual, &h, covariance, self.config.match_gate)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    const G: f64 = 9.80665;

    /// 2 s at 200 Hz of a device accelerating along its x axis at `a` m/s², with an
    /// accelerometer bias of `bias` on x.
    fn run(eskf: &mut Eskf, a: f64, bias: f64, seconds: f64, mut each: impl FnMut(&mut Eskf, usize)) {
        let dt = 0.005;
        for k in 0..(seconds / dt) as usize {
            eskf.predict(&Vector3::new(a + bias, 0.0, G), &Vector3::zeros(), dt);
            each(eskf, k);
        }
    }

    #[test]
    fn a_filter_taught_a_wrong_velocity_takes_true_matches_again_once_widened() {
        // At rest, but the filter was told (by matches a person dragged, say) that it moves
        // back at 1 m/s, and is sure of it. The true matches at 6 Hz say it stands at the
        // origin. Without widening the gate refuses every one of them while the prediction
        // runs away; widened by 10 per second from the second refusal on (as the estimator
        // does) it takes them again within two seconds and comes back.
        let cov = Matrix3::from_diagonal(&Vector3::new(4e-4, 4e-4, 9e-6));
        let (mut end, mut worst) = ([0.0; 2], [0.0; 2]);
        for (k, rate) in [1.0, 10.0].into_iter().enumerate() {
            let config = EskfConfig { refusal_inflation_per_s: rate, ..EskfConfig::default() };
            let mut e = Eskf::new(config, G, UnitQuaternion::identity());
            run(&mut e, 0.0, 0.0, 5.0, |e, k| {
                assert!(e.zero_velocity());
                if k % 33 == 0 {
                    assert!(e.planar_pose(0.0, 0.0, 0.0, &cov));
                }
            });
            e.velocity_m_s = Vector3::new(-1.0, 0.0, 0.0);
            let (mut refused_in_a_row, mut first_accepted, mut e_worst) = (0, None, 0.0_f64);
            for scan in 0..60 {
                run(&mut e, 0.0, 0.0, 1.0 / 6.0, |_, _| {});
                e_worst = e_worst.max(e.position_m().x.abs());
                if e.planar_pose(0.0, 0.0, 0.0, &cov) {
                    refused_in_a_row = 0;
                    first_accepted.get_or_insert(scan);
                } else {
                    refused_in_a_row += 1;
                    if refused_in_a_row > 1 {
                        e.widen_horizontal(1.0 / 6.0);
                    }
                }
            }
            end[k] = e.position_m().x;
            if rate == 1.0 {
                // Its covariance grows by the IMU's noise alone: seconds.
                assert!(first_accepted.is_none_or(|s| s > 30), "first taken at scan {first_accepted:?}");
            } else {
                assert!(first_accepted.is_some_and(|s| s < 12), "first taken at scan {first_accepted:?}");
            }
            worst[k] = e_worst;
        }
        // 8.9 / 3.5 m at the farthest, 1.8 / 0.006 m at the end, when written.
        assert!(worst[0] > 8.0 && worst[1] < 4.0, "farthest from the truth: {worst:?} m (end {end:?})");
        assert!(end[0].abs() > 1.0 && end[1].abs() < 0.05, "end {end:?} m");
    }

    #[test]
    fn widening_scales_the_horizontal_states_and_keeps_their_correlations() {
        let mut e = Eskf::new(EskfConfig::default(), G, UnitQuaternion::identity());
        run(&mut e, 0.5, 0.0, 2.0, |_, _| {});
        let before = *e.covariance();
        e.widen_horizontal(2.0);
        let after = e.covariance();
        // 10 per second for 2 s: the variances ×100; a correlation coefficient stays.
        assert!((after[(P, P)] / before[(P, P)] - 100.0).abs() < 1e-9);
        assert!((after[(V + 1, V + 1)] / before[(V + 1, V + 1)] - 100.0).abs() < 1e-9);
        assert!((after[(P, V)] / before[(P, V)] - 100.0).abs() < 1e-9);
        assert_eq!(after[(P + 2, P + 2)], before[(P + 2, P + 2)], "z is the floor's, not the matches'");
        assert_eq!(after[(BA, BA)], before[(BA, BA)]);
        assert!((after[(P, BA)] / before[(P, BA)] - 10.0).abs() < 1e-9);
        assert!(after.symmetric_eigenvalues().min() > 0.0);
        // Refused for ever: it stops at (100 m)² and stays finite.
        for _ in 0..1000 {
            e.widen_horizontal(1.0);
        }
        let c = e.covariance();
        assert!(c[(P, P)] <= 1.0001e4 && c.iter().all(|v| v.is_finite()), "{}", c[(P, P)]);
    }

    #[test]
    fn integrates_a_known_motion_exactly() {
        let mut e = Eskf::new(EskfConfig::default(), G, UnitQuaternion::identity());
        run(&mut e, 1.0, 0.0, 2.0, |_, _| {});
        assert!((e.position_m() - Vector3::new(2.0, 0.0, 0.0)).norm() < 1e-9, "{}", e.position_m());
        assert!((e.velocity_m_s() - Vector3::new(2.0, 0.0, 0.0)).norm() < 1e-9);
    }

    #[test]
    fn standstills_hold_the_velocity_at_zero_and_explain_a_biased_accelerometer() {
        let mut e = Eskf::new(EskfConfig::default(), G, UnitQuaternion::identity());
        let mut refused = 0;
        run(&mut e, 0.0, 0.05, 10.0, |e, _| refused += usize::from(!e.zero_velocity()));
        assert_eq!(refused, 0);
        assert!(e.velocity_m_s().norm() < 1e-3);
        // At rest a horizontal accelerometer bias cannot be told from a tilt (both move the
        // measured gravity): the filter splits 0.05 m/s² between them by their priors, and
        // together they explain it.
        let pitch = e.world_from_body().euler_angles().1;
        let explained = e.accel_bias_m_s2().x - G * pitch.sin();
        assert!((explained - 0.05).abs() < 0.002, "bias {} pitch {pitch}", e.accel_bias_m_s2());
        assert!(e.accel_bias_m_s2().x > 0.01, "{}", e.accel_bias_m_s2());
    }

    #[test]
    fn position_fixes_correct_the_drift_of_a_biased_accelerometer() {
        // Moving at constant speed 1 m/s along x with an accelerometer biased by 0.1 m/s²:
        // 20 s of dead reckoning would be 20 m off. Matches at 40 Hz with 1 cm keep it.
        let mut e = Eskf::new(EskfConfig::default(), G, UnitQuaternion::identity());
        e.velocity_m_s = Vector3::new(1.0, 0.0, 0.0);
        let cov = Matrix3::from_diagonal(&Vector3::new(1e-4, 1e-4, 1e-6));
        let mut worst: f64 = 0.0;
        run(&mut e, 0.0, 0.1, 20.0, |e, k| {
            if k % 5 == 0 {
                let t = (k + 1) as f64 * 0.005;
                assert!(e.planar_pose(t, 0.0, 0.0, &cov), "step {k}: gated out");
                worst = worst.max((e.position_m().x - t).abs());
            }
        });
        assert!(worst < 0.05, "{worst}");
        assert!((e.velocity_m_s().x - 1.0).abs() < 0.02, "{}", e.velocity_m_s());
    }

    #[test]
    fn an_uncalibrated_accelerometer_at_rest_is_still_held_at_zero_velocity() {
        // 0.3 m/s² of bias (an uncalibrated MEMS part) looks like an acceleration to the
        // refusal of a zero-velocity update, but the updates explain it within a few samples.
        let mut e = Eskf::new(EskfConfig::default(), G, UnitQuaternion::identity());
        let mut refused = 0;
        run(&mut e, 0.0, 0.3, 5.0, |e, _| refused += usize::from(!e.zero_velocity()));
        assert_eq!(refused, 0);
        assert!(e.velocity_m_s().norm() < 1e-3, "{}", e.velocity_m_s());
    }

    #[test]
    fn a_gentle_start_is_not_held_at_zero_velocity() {
        // The standstill detectors decide a start late: zero-velocity updates asked for while
        // the body already accelerates at 0.5 m/s² (a walker's first step, a drone's
        // take-off; the accelerometer's magnitude changes by 0.013 m/s²) are refused within a
        // fraction of a second, before they teach the filter that acceleration as a bias.
        // At rest as in the estimator: zero velocity at every sample, the tilt at 10 Hz.
        let mut e = Eskf::new(EskfConfig::default(), G, UnitQuaternion::identity());
        run(&mut e, 0.0, 0.0, 5.0, |e, k| {
            assert!(e.zero_velocity());
            if k % 20 == 0 {
                e.tilt(&UnitQuaternion::identity());
            }
        });
        let mut first_refused = None;
        run(&mut e, 0.5, 0.0, 1.0, |e, k| {
            if !e.zero_velocity() && first_refused.is_none() {
                first_refused = Some(k);
            }
        });
        let k = first_refused.expect("every update was applied");
        assert!(k < 40, "first refused after {k} samples");
        assert!(e.accel_bias_m_s2().norm() < 0.02, "{}", e.accel_bias_m_s2());
        // 0.5 m/s after 1 s; held at zero it would be 0.
        assert!((e.velocity_m_s().x - 0.5).abs() < 0.075, "{}", e.velocity_m_s());
    }

    #[test]
    fn the_floor_corrects_only_the_vertical_states_and_a_step_is_gated_out() {
        // The filter thinks it is 0.3 m higher than it is, 0.2 m east, and pitched 1°.
        let mut eskf = Eskf::new(EskfConfig::default(), G, UnitQuaternion::identity());
        eskf.position_m = Vector3::new(0.2, 0.0, 0.3);
        eskf.world_from_body = UnitQuaternion::from_euler_angles(0.0, 1f64.to_radians(), 0.0);
        eskf.cov[(P + 2, P + 2)] = 0.5f64.powi(2);
        // Height correlated with x and the pitch, as motion would make it.
        eskf.cov[(P, P + 2)] = 0.01;
        eskf.cov[(P + 2, P)] = 0.01;
        eskf.cov[(TH + 1, P + 2)] = 1e-4;
        eskf.cov[(P + 2, TH + 1)] = 1e-4;
        let (before_q, floor) = (eskf.world_from_body, -1.5);
        for _ in 0..20 {
            // The floor's points, placed with this state, seem 0.3 m higher than the floor.
            assert!(eskf.floor(floor, floor + eskf.position_m.z, 0.03));
        }
        assert!(eskf.position_m.z.abs() < 0.02, "{}", eskf.position_m.z);
        assert_eq!(eskf.position_m.xy(), Vector2::new(0.2, 0.0), "x and y are the matches'");
        assert_eq!(eskf.world_from_body, before_q, "the tilt is the matches' and the IMU's");
        assert!(eskf.cov[(P + 2, P + 2)].sqrt() < 0.01);
        // A step 0.5 m up is not this floor.
        assert!(!eskf.floor(floor, floor + 0.5 + eskf.position_m.z, 0.03));
    }

    #[test]
    fn a_match_far_from_the_prediction_is_gated_out() {
        let mut e = Eskf::new(EskfConfig::default(), G, UnitQuaternion::identity());
        let cov = Matrix3::from_diagonal(&Vector3::new(1e-4, 1e-4, 1e-6));
        assert!(!e.planar_pose(5.0, 0.0, 0.0, &cov));
        assert_eq!(e.position_m(), Vector3::zeros());
        assert!(e.planar_pose(0.001, 0.0, 0.0, &cov));
    }

    #[test]
    fn a_yaw_measurement_corrects_yaw_and_the_tilt_stays() {
        let tilted = UnitQuaternion::from_euler_angles(0.1, -0.05, 0.3);
        let mut e = Eskf::new(EskfConfig::default(), G, tilted);
        // Yaw uncertain for the test (the start fixes it otherwise).
        e.cov[(TH + 2, TH + 2)] = 0.1;
        let cov = Matrix3::from_diagonal(&Vector3::new(1e-4, 1e-4, 1e-8));
        assert!(e.planar_pose(0.0, 0.0, 0.35, &cov));
        let (roll, pitch, yaw) = e.world_from_body().euler_angles();
        assert!(
            (yaw - 0.35).abs() < 1e-3 && (roll - 0.1).abs() < 2e-3 && (pitch + 0.05).abs() < 2e-3,
            "{roll} {pitch} {yaw}"
        );
        // The Valenti tilt pulls roll and pitch, not yaw.
        for _ in 0..50 {
            e.tilt(&UnitQuaternion::from_euler_angles(0.12, -0.05, 1.0));
        }
        let (roll, _, yaw2) = e.world_from_body().euler_angles();
        assert!((roll - 0.12).abs() < 2e-3 && (yaw2 - yaw).abs() < 2e-3, "{roll} {yaw2}");
    }
}
