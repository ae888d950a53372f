//! The state of the simulated body at one instant, and the kinematics the motions build it
//! with.
//!
//! The body frame is the IMU's (orthogonalised accelerometer) frame, which the paper also
//! takes as the LiDAR frame. The world is z-up with gravity `[0, 0, −g]`.

use nalgebra::{UnitQuaternion, Vector3};

use crate::jet::Jet;

/// Everything the sensor models need from the trajectory at time `t_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyState {
    /// Scenario time, s.
    pub t_s: f64,
    /// Position of the body origin in the world, m.
    pub position_m: Vector3<f64>,
    /// Velocity in the world, m/s.
    pub velocity_m_s: Vector3<f64>,
    /// Kinematic acceleration in the world (gravity not included), m/s².
    pub accel_m_s2: Vector3<f64>,
    /// Orientation: turns body-frame vectors into the world frame.
    pub world_from_body: UnitQuaternion<f64>,
    /// Angular velocity of the body relative to the world, in body axes, rad/s.
    pub rate_body_rad_s: Vector3<f64>,
}

impl BodyState {
    /// What an ideal accelerometer reads: specific force in body axes, `Rᵀ (a − g)` with
    /// `g = [0, 0, −gravity]` (so it reads `+gravity` upwards at rest).
    pub fn specific_force_body(&self, gravity_m_s2: f64) -> Vector3<f64> {
        let g = Vector3::new(0.0, 0.0, -gravity_m_s2);
        self.world_from_body.inverse_transform_vector(&(self.accel_m_s2 - g))
    }
}

/// Orientation `Rz(yaw) Ry(pitch) Rx(roll)` and its body-frame angular velocity from the
/// Euler angles as jets.
pub(crate) fn orientation_zyx(yaw: Jet, pitch: Jet, roll: Jet) -> (UnitQuaternion<f64>, Vector3<f64>) {
    let q = UnitQuaternion::from_euler_angles(roll.v, pitch.v, yaw.v);
    let (sp, cp) = pitch.v.sin_cos();
    let (sr, cr) = roll.v.sin_cos();
    // ω_body = Rxᵀ (Ryᵀ (0, 0, ψ') + (0, θ', 0)) + (φ', 0, 0).
    let rate = Vector3::new(roll.d1 - yaw.d1 * sp, pitch.d1 * cr + yaw.d1 * cp * sr, -pitch.d1 * sr + yaw.d1 * cp * cr);
    (q, rate)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zyx_rate_matches_the_derivative_of_the_orientation() {
        let angles = |t: f64| {
            (
                Jet::new(0.3 + 0.5 * t, 0.5, 0.0),
                Jet::new(0.2 * (2.0 * t).sin(), 0.4 * (2.0 * t).cos(), 0.0),
                Jet::new(-0.1 + 0.3 * t * t, 0.6 * t, 0.6),
            )
        };
        let t = 0.8;
        let (y, p, r) = angles(t);
        let (q, rate) = orientation_zyx(y, p, r);
        let h = 1e-6;
        let (y2, p2, r2) = angles(t + h);
        let (q2, _) = orientation_zyx(y2, p2, r2);
        // q(t + h) = q(t) exp(ω h / 2) in body axes.
        let numeric = (q.inverse() * q2).scaled_axis() / h;
        assert!((numeric - rate).norm() < 1e-5, "{numeric} vs {rate}");
    }

    #[test]
    fn specific_force_at_rest_is_gravity_up_in_body_axes() {
        let s = BodyState {
            t_s: 0.0,
            position_m: Vector3::zeros(),
            velocity_m_s: Vector3::zeros(),
            accel_m_s2: Vector3::zeros(),
            world_from_body: UnitQuaternion::from_euler_angles(0.0, std::f64::consts::FRAC_PI_2, 0.0),
            rate_body_rad_s: Vector3::zeros(),
        };
        // Pitched 90° nose down: body x points down, so world up is body −x.
        let f = s.specific_force_body(9.8);
        assert!((f - Vector3::new(-9.8, 0.0, 0.0)).norm() < 1e-12, "{f}");
    }
}
