//! The covariance sent with each pose, and the quality made of it.
//!
//! kestrel's live pose is dead-reckoned since the last standstill: each standstill removes
//! the velocity drift, re-estimates the biases and re-anchors the autopilot's EKF
//! (`reset_counter`). So the uncertainty is small at a standstill and grows with the time
//! `t` since the motion began, by the standard strapdown error growth of the IMU's noise
//! figures (per axis, white noise `N` and bias instability `B` of gyro `g` and
//! accelerometer `a`, gravity `g0`):
//!
//! | | variance added after `t` s |
//! | --- | --- |
//! | angle | `N_g² t + (B_g t)²` |
//! | velocity | `N_a² t + (B_a t)² + g0² (N_g² t³/3 + (B_g t²/2)²)` |
//! | position | `N_a² t³/3 + (B_a t²/2)² + g0² (N_g² t⁵/20 + (B_g t³/6)²)` |
//!
//! each on top of the configured floor. The tilt error that gravity turns into acceleration
//! error is the dominant term after a few seconds, and the accelerometer's correction of
//! the tilt (which the Valenti filter makes, at low gain while moving) is left out: the
//! figures are an upper bound. The vertical axis gets the same as the horizontal ones.
//!
//! What this does not describe: the error the corrections themselves leave (drift removal
//! makes the velocity right at the stop, not the position between) accumulates over the
//! phases, and is not in the covariance; `reset_counter` tells the EKF to take the
//! corrected position as it is.

use kestrel_method::noise::NoiseModel;

use crate::config::{NoiseConfig, UncertaintyConfig};

/// Standard gravity, m/s².
const G0: f64 = 9.80665;

/// Variances of one pose, in the order of MAVLink's covariance diagonals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Variances {
    /// x, y, z of the position, m².
    pub position_m2: [f64; 3],
    /// Roll, pitch, yaw, rad².
    pub attitude_rad2: [f64; 3],
    /// Velocity along x, y, z, (m/s)².
    pub velocity_m2_s2: [f64; 3],
    /// Roll, pitch, yaw rates, (rad/s)².
    pub rate_rad2_s2: [f64; 3],
}

impl Variances {
    /// The 21 elements of the upper triangle of the 6×6 pose covariance (x, y, z, roll,
    /// pitch, yaw), row-major: the diagonal is at 0, 6, 11, 15, 18, 20.
    pub fn pose_covariance(&self) -> [f32; 21] {
        urt6(self.position_m2, self.attitude_rad2)
    }

    /// The same for velocity and angular rate.
    pub fn velocity_covariance(&self) -> [f32; 21] {
        urt6(self.velocity_m2_s2, self.rate_rad2_s2)
    }

    /// The 3×3 velocity covariance, row-major (`VISION_SPEED_ESTIMATE`).
    pub fn velocity_covariance_3x3(&self) -> [f32; 9] {
        let mut c = [0.0f32; 9];
        for i in 0..3 {
            c[4 * i] = self.velocity_m2_s2[i] as f32;
        }
        c
    }

    /// The largest position standard deviation, m.
    pub fn position_sigma_m(&self) -> f64 {
        self.position_m2.iter().copied().fold(0.0, f64::max).sqrt()
    }
}

/// Index of the diagonal elements in a row-major upper triangle of a 6×6 matrix.
pub const URT6_DIAGONAL: [usize; 6] = [0, 6, 11, 15, 18, 20];

fn urt6(first: [f64; 3], second: [f64; 3]) -> [f32; 21] {
    let mut c = [0.0f32; 21];
    for (i, v) in first.iter().chain(&second).enumerate() {
        c[URT6_DIAGONAL[i]] = *v as f32;
    }
    c
}

/// The noise figures in use, one number for the three axes each.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Figures {
    gyro_white: f64,
    gyro_bias: f64,
    accel_white: f64,
    accel_bias: f64,
}

impl Figures {
    /// The configured figures, each replaced by the calibration's (the RMS over its axes)
    /// where the calibration has it.
    pub fn new(configured: &NoiseConfig, calibration: Option<&NoiseModel>) -> Self {
        let rms = |v: Option<[f64; 3]>, default: f64| {
            v.map_or(default, |v| (v.iter().map(|x| x * x).sum::<f64>() / 3.0).sqrt())
        };
        let c = calibration.cloned().unwrap_or_default();
        Self {
            gyro_white: rms(c.gyro_white_rad_s_sqrt_hz, configured.gyro_white_rad_s_sqrt_hz),
            gyro_bias: rms(c.gyro_bias_instability_rad_s, configured.gyro_bias_instability_rad_s),
            accel_white: rms(c.accel_white_m_s2_sqrt_hz, configured.accel_white_m_s2_sqrt_hz),
            accel_bias: rms(c.accel_bias_instability_m_s2, configured.accel_bias_instability_m_s2),
        }
    }
}

/// The model: floors, figures and the divergence limit.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    figures: Figures,
    floors: UncertaintyConfig,
}

impl Model {
    /// A model of `figures` on top of the configured floors.
    pub fn new(figures: Figures, floors: &UncertaintyConfig) -> Self {
        Self { figures, floors: floors.clone_floors() }
    }

    /// The variances `t_s` seconds after the motion began (0 at a standstill).
    pub fn at(&self, t_s: f64) -> Variances {
        let t = t_s.max(0.0);
        let Figures { gyro_white: ng, gyro_bias: bg, accel_white: na, accel_bias: ba } = self.figures;
        let f = &self.floors;
        let angle = ng * ng * t + (bg * t).powi(2);
        let velocity =
            na * na * t + (ba * t).powi(2) + G0 * G0 * (ng * ng * t.powi(3) / 3.0 + (bg * t * t / 2.0).powi(2));
        let position = na * na * t.powi(3) / 3.0
            + (ba * t * t / 2.0).powi(2)
            + G0 * G0 * (ng * ng * t.powi(5) / 20.0 + (bg * t.powi(3) / 6.0).powi(2));
        let p = f.position_sigma_m.powi(2) + position;
        let v = f.velocity_sigma_m_s.powi(2) + velocity;
        let tilt = f.tilt_sigma_rad.powi(2) + angle;
        let yaw = f.yaw_sigma_rad.powi(2) + angle;
        let r = f.rate_sigma_rad_s.powi(2) + ng * ng;
        Variances {
            position_m2: [p; 3],
            attitude_rad2: [tilt, tilt, yaw],
            velocity_m2_s2: [v; 3],
            rate_rad2_s2: [r; 3],
        }
    }

    /// MAVLink's `quality` for these variances: 100 at the floor, falling linearly to 1 at
    /// `max_position_sigma_m`; −1 (failed) beyond it.
    pub fn quality(&self, v: &Variances) -> i8 {
        let sigma = v.position_sigma_m();
        let (lo, hi) = (self.floors.position_sigma_m, self.floors.max_position_sigma_m);
        if !sigma.is_finite() || sigma > hi {
            return -1;
        }
        let q = 100.0 - 99.0 * ((sigma - lo) / (hi - lo)).clamp(0.0, 1.0);
        q.round() as i8
    }
}

impl UncertaintyConfig {
    fn clone_floors(&self) -> UncertaintyConfig {
        UncertaintyConfig { calibration: String::new(), ..self.clone() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> Model {
        Model::new(Figures::new(&NoiseConfig::default(), None), &UncertaintyConfig::default())
    }

    #[test]
    fn at_a_standstill_the_variances_are_the_floors_and_the_quality_is_full() {
        let m = model();
        let v = m.at(0.0);
        let f = UncertaintyConfig::default();
        assert!((v.position_m2[0] - f.position_sigma_m.powi(2)).abs() < 1e-15);
        assert!((v.attitude_rad2[2] - f.yaw_sigma_rad.powi(2)).abs() < 1e-15);
        assert_eq!(m.quality(&v), 100);
    }

    #[test]
    fn the_uncertainty_grows_with_time_and_the_quality_falls_until_it_fails() {
        let m = model();
        let mut last = m.at(0.0);
        let mut last_q = m.quality(&last);
        for t in [0.5, 1.0, 2.0, 5.0, 10.0, 20.0] {
            let v = m.at(t);
            assert!(v.position_m2[0] > last.position_m2[0] && v.velocity_m2_s2[0] > last.velocity_m2_s2[0], "{t}");
            assert!(v.attitude_rad2[2] > last.attitude_rad2[2], "{t}");
            let q = m.quality(&v);
            assert!(q <= last_q, "{t}: {q} after {last_q}");
            (last, last_q) = (v, q);
        }
        // Minutes of dead reckoning: diverged.
        assert_eq!(m.quality(&m.at(600.0)), -1);
    }

    #[test]
    fn the_covariance_arrays_carry_the_variances_on_the_diagonal_only() {
        let v = model().at(3.0);
        let c = v.pose_covariance();
        for (i, x) in c.iter().enumerate() {
            assert_eq!(*x != 0.0, URT6_DIAGONAL.contains(&i), "element {i}");
        }
        assert_eq!(c[0], v.position_m2[0] as f32);
        assert_eq!(c[20], v.attitude_rad2[2] as f32);
        assert_eq!(v.velocity_covariance()[11], v.velocity_m2_s2[2] as f32);
        assert_eq!(v.velocity_covariance_3x3()[8], v.velocity_m2_s2[2] as f32);
    }

    #[test]
    fn the_calibration_figures_replace_the_configured_ones() {
        let cal = NoiseModel { accel_white_m_s2_sqrt_hz: Some([3e-3, 4e-3, 5e-3]), ..NoiseModel::default() };
        let f = Figures::new(&NoiseConfig::default(), Some(&cal));
        assert!((f.accel_white - (50e-6f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!(f.gyro_white, NoiseConfig::default().gyro_white_rad_s_sqrt_hz);
    }
}
