//! The sensor held still in a sequence of orientations, with smooth motions between them:
//! the data an imu_tk-style calibration (Tedaldi et al. 2014) needs. Each motion turns about
//! one fixed axis with a quintic smoothstep angle profile and lifts the sensor a little, so
//! the angular rate and the acceleration are continuous and exactly zero while held.

use nalgebra::{Unit, UnitQuaternion, Vector3};

use crate::body::BodyState;
use crate::jet::{BUMP6, Jet, SMOOTHSTEP5};

/// A held orientation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeldPose {
    /// Orientation while held.
    pub world_from_body: UnitQuaternion<f64>,
    /// How long it is held, s.
    pub hold_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Hold { t0: f64, orientation: UnitQuaternion<f64> },
    Turn { t0: f64, duration: f64, from: UnitQuaternion<f64>, axis_body: Unit<Vector3<f64>>, angle: f64 },
}

impl Phase {
    fn t0(&self) -> f64 {
        match *self {
            Phase::Hold { t0, .. } | Phase::Turn { t0, .. } => t0,
        }
    }
}

/// Held poses joined by turns.
#[derive(Debug, Clone)]
pub struct PosesMotion {
    phases: Vec<Phase>,
    holds: Vec<[f64; 2]>,
    duration_s: f64,
    lift_m: f64,
}

impl PosesMotion {
    /// Holds each pose in turn, turning from one to the next in `turn_s`, lifting the
    /// sensor by `lift_m` during each turn (as a hand would).
    pub fn new(poses: &[HeldPose], turn_s: f64, lift_m: f64) -> Self {
        let mut phases = Vec::new();
        let mut holds = Vec::new();
        let mut t = 0.0;
        for (i, pose) in poses.iter().enumerate() {
            if i > 0 {
                let from = poses[i - 1].world_from_body;
                let delta = from.inverse() * pose.world_from_body;
                let (axis_body, angle) = delta.axis_angle().unwrap_or((Vector3::z_axis(), 0.0));
                phases.push(Phase::Turn { t0: t, duration: turn_s, from, axis_body, angle });
                t += turn_s;
            }
            phases.push(Phase::Hold { t0: t, orientation: pose.world_from_body });
            holds.push([t, t + pose.hold_s]);
            t += pose.hold_s;
        }
        Self { phases, holds, duration_s: t, lift_m }
    }

    /// Total length, s.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// The held periods, `[start, end]`, s.
    pub fn still_intervals(&self) -> Vec<[f64; 2]> {
        self.holds.clone()
    }

    /// The body state at `t`.
    pub fn state(&self, t: f64) -> BodyState {
        let i = self.phases.partition_point(|p| p.t0() <= t).saturating_sub(1);
        match self.phases[i] {
            Phase::Hold { orientation, .. } => BodyState {
                t_s: t,
                position_m: Vector3::zeros(),
                velocity_m_s: Vector3::zeros(),
                accel_m_s2: Vector3::zeros(),
                world_from_body: orientation,
                rate_body_rad_s: Vector3::zeros(),
            },
            Phase::Turn { t0, duration, from, axis_body, angle } => {
                let tau = Jet::new((t - t0) / duration, 1.0 / duration, 0.0);
                let turned = tau.poly(&SMOOTHSTEP5).scale(angle);
                let lift = tau.poly(&BUMP6).scale(self.lift_m);
                // About a fixed body axis, the axis does not move, so ω_body = axis · θ'.
                BodyState {
                    t_s: t,
                    position_m: Vector3::new(0.0, 0.0, lift.v),
                    velocity_m_s: Vector3::new(0.0, 0.0, lift.d1),
                    accel_m_s2: Vector3::new(0.0, 0.0, lift.d2),
                    world_from_body: from * UnitQuaternion::from_axis_angle(&axis_body, turned.v),
                    rate_body_rad_s: axis_body.into_inner() * turned.d1,
                }
            }
        }
    }
}

/// `n` orientations whose "up" directions in body axes spread evenly over the sphere (a
/// Fibonacci lattice) with yaws spread by the golden angle, ordered greedily from upright so
/// each turn is short.
pub fn spread_orientations(n: usize) -> Vec<UnitQuaternion<f64>> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let mut candidates: Vec<UnitQuaternion<f64>> = (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let phi = golden * i as f64;
            let up_in_body = Vector3::new(r * phi.cos(), r * phi.sin(), z);
            // The tilt that brings that body direction to world up, then a yaw about world up.
            let tilt = UnitQuaternion::rotation_between(&up_in_body, &Vector3::z())
                .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI));
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 1.7 * phi) * tilt
        })
        .collect();
    let mut ordered = Vec::with_capacity(n);
    let mut current = UnitQuaternion::identity();
    while !candidates.is_empty() {
        let (best, _) = candidates
            .iter()
            .enumerate()
            .map(|(k, q)| (k, current.angle_to(q)))
            .fold((0, f64::INFINITY), |acc, (k, a)| if a < acc.1 { (k, a) } else { acc });
        current = candidates.remove(best);
        ordered.push(current);
    }
    ordered
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holds_are_still_and_turns_reach_the_next_pose() {
        let qs = spread_orientations(6);
        let poses: Vec<HeldPose> = qs.iter().map(|q| HeldPose { world_from_body: *q, hold_s: 2.0 }).collect();
        let m = PosesMotion::new(&poses, 1.5, 0.1);
        assert!((m.duration_s() - (6.0 * 2.0 + 5.0 * 1.5)).abs() < 1e-12);
        for (k, [a, b]) in m.still_intervals().into_iter().enumerate() {
            for t in [a, 0.5 * (a + b), b - 1e-9] {
                let s = m.state(t);
                assert_eq!(s.rate_body_rad_s, Vector3::zeros());
                assert_eq!(s.position_m, Vector3::zeros());
                assert!(s.world_from_body.angle_to(&qs[k]) < 1e-9, "pose {k} at {t}");
            }
        }
        // The end of each turn is the next pose.
        let s = m.state(2.0 + 1.5 - 1e-9);
        assert!(s.world_from_body.angle_to(&qs[1]) < 1e-6);
    }

    #[test]
    fn turn_rate_matches_orientation_change() {
        let qs = spread_orientations(4);
        let poses: Vec<HeldPose> = qs.iter().map(|q| HeldPose { world_from_body: *q, hold_s: 1.0 }).collect();
        let m = PosesMotion::new(&poses, 2.0, 0.1);
        let h = 1e-6;
        for t in [1.3, 1.9, 2.5, 4.4] {
            let (a, b) = (m.state(t), m.state(t + h));
            let numeric = (a.world_from_body.inverse() * b.world_from_body).scaled_axis() / h;
            assert!((numeric - a.rate_body_rad_s).norm() < 1e-4, "{numeric} vs {}", a.rate_body_rad_s);
        }
    }

    #[test]
    fn orientations_cover_the_sphere() {
        let qs = spread_orientations(24);
        // Up in body axes for each: every axis direction is represented both ways.
        let ups: Vec<Vector3<f64>> = qs.iter().map(|q| q.inverse_transform_vector(&Vector3::z())).collect();
        for axis in [Vector3::x(), Vector3::y(), Vector3::z()] {
            assert!(ups.iter().any(|u| u.dot(&axis) > 0.8));
            assert!(ups.iter().any(|u| u.dot(&axis) < -0.8));
        }
    }
}
