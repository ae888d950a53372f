//! The one place kestrel's frames become MAVLink's.
//!
//! - kestrel's world `W` is z-up. Its filter puts magnetic north on +x when it has a
//!   magnetometer (the heading at start when not), so y points west: NWU. [`WorldFrame`]
//!   also takes ENU, for a world that is.
//! - kestrel's body `B` is the IMU's own frame; `vehicle_from_imu` turns it into the
//!   vehicle's FRD body frame `V` (x forward, y right, z down), and the lever arm
//!   `imu_in_vehicle_m` (in `V`) moves the pose from the IMU to the vehicle origin.
//! - MAVLink's local frame `L` (`MAV_FRAME_LOCAL_FRD` as ArduPilot wants it, NED-aligned
//!   as the EKF treats it): x north (or the start heading), y east, z down. `local_from_world`
//!   is a fixed rotation: for NWU the half turn about x, for ENU x↔y and z flipped.
//!
//! What goes out: the vehicle origin's position in `L`, the orientation `local_from_vehicle`
//! (`ODOMETRY.q`, which ArduPilot and PX4 both read as body→local), the velocity in `V`
//! (`ODOMETRY.vx..vz`, which ArduPilot rotates back with `q`) and the angular rate in `V`
//! (positive z = yaw to the right, positive x = roll to the right).

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::Deserialize;

/// kestrel's world-frame convention.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WorldFrame {
    /// x north (or the start heading), y west (left), z up: kestrel's filter.
    #[default]
    Nwu,
    /// x east, y north, z up.
    Enu,
}

impl WorldFrame {
    /// The rotation taking world vectors into MAVLink's NED-aligned local frame.
    pub fn local_from_world(self) -> UnitQuaternion<f64> {
        let h = std::f64::consts::FRAC_1_SQRT_2;
        match self {
            // diag(1, -1, -1): a half turn about x.
            WorldFrame::Nwu => UnitQuaternion::new_unchecked(Quaternion::new(0.0, 1.0, 0.0, 0.0)),
            // (x, y, z)_NED = (y, x, -z)_ENU: a half turn about the x = y diagonal.
            WorldFrame::Enu => UnitQuaternion::new_unchecked(Quaternion::new(0.0, h, h, 0.0)),
        }
    }
}

/// The pose of the vehicle as MAVLink wants it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehiclePose {
    /// Vehicle origin in the local frame (north/forward, east/right, down), m.
    pub position_local_m: Vector3<f64>,
    /// Orientation: turns vehicle-FRD vectors into the local frame.
    pub local_from_vehicle: UnitQuaternion<f64>,
    /// Velocity of the vehicle origin, in the vehicle's FRD frame, m/s.
    pub velocity_vehicle_m_s: Vector3<f64>,
    /// Angular rate in the vehicle's FRD frame (roll, pitch, yaw rates), rad/s.
    pub rate_vehicle_rad_s: Vector3<f64>,
}

impl VehiclePose {
    /// The velocity in the local frame (what `VISION_SPEED_ESTIMATE` carries), m/s.
    pub fn velocity_local_m_s(&self) -> Vector3<f64> {
        self.local_from_vehicle * self.velocity_vehicle_m_s
    }

    /// Roll, pitch, yaw of `local_from_vehicle` (aerospace Z-Y-X order), rad.
    pub fn roll_pitch_yaw(&self) -> (f64, f64, f64) {
        self.local_from_vehicle.euler_angles()
    }
}

/// The mounting and the world convention, fixed at start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frames {
    local_from_world: UnitQuaternion<f64>,
    vehicle_from_imu: UnitQuaternion<f64>,
    imu_in_vehicle_m: Vector3<f64>,
}

impl Frames {
    /// `vehicle_from_imu_wxyz` is normalised; `None` when it is zero or not finite.
    pub fn new(world: WorldFrame, vehicle_from_imu_wxyz: [f64; 4], imu_in_vehicle_m: [f64; 3]) -> Option<Self> {
        let [w, x, y, z] = vehicle_from_imu_wxyz;
        let q = Quaternion::new(w, x, y, z);
        let n = q.norm();
        if !(n.is_finite() && n > 1e-9 && imu_in_vehicle_m.iter().all(|v| v.is_finite())) {
            return None;
        }
        Some(Self {
            local_from_world: world.local_from_world(),
            vehicle_from_imu: UnitQuaternion::from_quaternion(q),
            imu_in_vehicle_m: Vector3::from(imu_in_vehicle_m),
        })
    }

    /// kestrel's pose of the IMU (`world_from_imu`, its position and velocity in the world)
    /// and the IMU's angular rate (in its own frame) as the vehicle's pose for MAVLink.
    pub fn to_vehicle(
        &self,
        world_from_imu: &UnitQuaternion<f64>,
        imu_in_world_m: &Vector3<f64>,
        imu_velocity_world_m_s: &Vector3<f64>,
        imu_rate_rad_s: &Vector3<f64>,
    ) -> VehiclePose {
        let world_from_vehicle = world_from_imu * self.vehicle_from_imu.inverse();
        // The IMU sits at `imu_in_vehicle_m` from the vehicle origin.
        let lever_world = world_from_vehicle * self.imu_in_vehicle_m;
        let origin_world = imu_in_world_m - lever_world;
        let rate_world = world_from_imu * imu_rate_rad_s;
        // A rigid body: v_imu = v_origin + ω × lever.
        let origin_velocity_world = imu_velocity_world_m_s - rate_world.cross(&lever_world);
        VehiclePose {
            position_local_m: self.local_from_world * origin_world,
            local_from_vehicle: self.local_from_world * world_from_vehicle,
            velocity_vehicle_m_s: world_from_vehicle.inverse() * origin_velocity_world,
            rate_vehicle_rad_s: self.vehicle_from_imu * imu_rate_rad_s,
        }
    }

    /// The inverse of [`Frames::to_vehicle`] for position and orientation: where the IMU is
    /// in kestrel's world, and `world_from_imu`, given what the autopilot got.
    pub fn to_world(&self, pose: &VehiclePose) -> (Vector3<f64>, UnitQuaternion<f64>) {
        let world_from_local = self.local_from_world.inverse();
        let world_from_vehicle = world_from_local * pose.local_from_vehicle;
        let origin_world = world_from_local * pose.position_local_m;
        (origin_world + world_from_vehicle * self.imu_in_vehicle_m, world_from_vehicle * self.vehicle_from_imu)
    }
}

/// The body rate that turns `from` into `to` in `dt_s` (in the body frame of both):
/// `to = from · exp(ω dt)`.
pub fn body_rate(from: &UnitQuaternion<f64>, to: &UnitQuaternion<f64>, dt_s: f64) -> Vector3<f64> {
    if dt_s <= 0.0 {
        return Vector3::zeros();
    }
    (from.inverse() * to).scaled_axis() / dt_s
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    const EPS: f64 = 1e-12;

    /// kestrel's defaults: NWU world, IMU mounted x forward / z up, no lever arm.
    fn default_frames() -> Frames {
        Frames::new(WorldFrame::Nwu, [0.0, 1.0, 0.0, 0.0], [0.0; 3]).expect("frames")
    }

    /// The orientation of an upright IMU (x forward, z up) heading `yaw` to the left of
    /// world +x, as kestrel's filter reports it.
    fn upright(yaw_left: f64) -> UnitQuaternion<f64> {
        UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_left)
    }

    fn close(a: &Vector3<f64>, b: [f64; 3]) -> bool {
        (a - Vector3::from(b)).norm() < 1e-9
    }

    fn level_pose(p: [f64; 3], v: [f64; 3]) -> VehiclePose {
        default_frames().to_vehicle(&upright(0.0), &Vector3::from(p), &Vector3::from(v), &Vector3::zeros())
    }

    #[test]
    fn at_rest_facing_north_the_vehicle_is_level_with_zero_yaw() {
        let p = level_pose([0.0; 3], [0.0; 3]);
        assert!(p.local_from_vehicle.angle() < EPS, "{:?}", p.local_from_vehicle);
        // Gravity: down in the world (−z) is +z in NED.
        assert!(close(&(default_frames().local_from_world * Vector3::new(0.0, 0.0, -9.81)), [0.0, 0.0, 9.81]));
    }

    #[test]
    fn a_walk_north_is_plus_x_in_ned_and_forward_in_the_body() {
        // World +x is north.
        let p = level_pose([2.0, 0.0, 0.0], [1.0, 0.0, 0.0]);
        assert!(close(&p.position_local_m, [2.0, 0.0, 0.0]), "{:?}", p.position_local_m);
        assert!(close(&p.velocity_vehicle_m_s, [1.0, 0.0, 0.0]), "{:?}", p.velocity_vehicle_m_s);
        assert!(close(&p.velocity_local_m_s(), [1.0, 0.0, 0.0]));
    }

    #[test]
    fn a_walk_east_is_plus_y_in_ned_and_to_the_right_in_the_body() {
        // East is world −y in NWU.
        let p = level_pose([0.0, -3.0, 0.0], [0.0, -1.0, 0.0]);
        assert!(close(&p.position_local_m, [0.0, 3.0, 0.0]), "{:?}", p.position_local_m);
        assert!(close(&p.velocity_vehicle_m_s, [0.0, 1.0, 0.0]), "{:?}", p.velocity_vehicle_m_s);
    }

    #[test]
    fn climbing_is_minus_z_in_ned_and_up_in_the_body() {
        let p = level_pose([0.0, 0.0, 1.5], [0.0, 0.0, 0.5]);
        assert!(close(&p.position_local_m, [0.0, 0.0, -1.5]), "{:?}", p.position_local_m);
        // Up is −z of the FRD body.
        assert!(close(&p.velocity_vehicle_m_s, [0.0, 0.0, -0.5]), "{:?}", p.velocity_vehicle_m_s);
    }

    #[test]
    fn a_yaw_to_the_right_is_a_positive_yaw_and_a_positive_z_rate() {
        let f = default_frames();
        // Turned 90° to the right (clockwise seen from above): facing east. An upright IMU
        // turning right spins about its own −z.
        let right = upright(-FRAC_PI_2);
        let rate_imu = Vector3::new(0.0, 0.0, -0.3);
        let p = f.to_vehicle(&right, &Vector3::zeros(), &Vector3::zeros(), &rate_imu);
        let (roll, pitch, yaw) = p.roll_pitch_yaw();
        assert!((yaw - FRAC_PI_2).abs() < 1e-9 && roll.abs() < 1e-9 && pitch.abs() < 1e-9, "{roll} {pitch} {yaw}");
        assert!(close(&p.rate_vehicle_rad_s, [0.0, 0.0, 0.3]), "{:?}", p.rate_vehicle_rad_s);
        // Facing east, walking forward is +y (east) in NED.
        let walk = f.to_vehicle(&right, &Vector3::zeros(), &Vector3::new(0.0, -1.0, 0.0), &Vector3::zeros());
        assert!(close(&walk.velocity_vehicle_m_s, [1.0, 0.0, 0.0]), "{:?}", walk.velocity_vehicle_m_s);
        assert!(close(&walk.velocity_local_m_s(), [0.0, 1.0, 0.0]));
    }

    #[test]
    fn a_roll_to_the_right_is_a_positive_roll_and_a_positive_x_rate() {
        let f = default_frames();
        // Right side down: an upright IMU (x forward, y left, z up) turns about its own +x,
        // its left side going up.
        let rolled = UnitQuaternion::from_euler_angles(0.4, 0.0, 0.0);
        let rate_imu = Vector3::new(0.2, 0.0, 0.0);
        let p = f.to_vehicle(&rolled, &Vector3::zeros(), &Vector3::zeros(), &rate_imu);
        let (roll, pitch, yaw) = p.roll_pitch_yaw();
        assert!((roll - 0.4).abs() < 1e-9 && pitch.abs() < 1e-9 && yaw.abs() < 1e-9, "{roll} {pitch} {yaw}");
        assert!(close(&p.rate_vehicle_rad_s, [0.2, 0.0, 0.0]), "{:?}", p.rate_vehicle_rad_s);
        // The right side is down: the vehicle's +y axis points down (+z NED) a little.
        let right_axis = p.local_from_vehicle * Vector3::y();
        assert!(right_axis.z > 0.3, "{right_axis:?}");
    }

    #[test]
    fn nose_up_is_a_positive_pitch_and_a_positive_y_rate() {
        let f = default_frames();
        // Nose up: x turns towards z (up), a negative turn about the IMU's y (left).
        let up = UnitQuaternion::from_euler_angles(0.0, -0.3, 0.0);
        let p = f.to_vehicle(&up, &Vector3::zeros(), &Vector3::zeros(), &Vector3::new(0.0, -0.1, 0.0));
        let (_, pitch, _) = p.roll_pitch_yaw();
        assert!((pitch - 0.3).abs() < 1e-9, "{pitch}");
        assert!(close(&p.rate_vehicle_rad_s, [0.0, 0.1, 0.0]), "{:?}", p.rate_vehicle_rad_s);
    }

    #[test]
    fn an_frd_imu_needs_no_mounting_rotation() {
        // A flight controller's IMU is FRD already: at rest facing north its orientation in
        // NWU is the half turn about x (its z points down).
        let f = Frames::new(WorldFrame::Nwu, [1.0, 0.0, 0.0, 0.0], [0.0; 3]).expect("frames");
        let frd_in_nwu = UnitQuaternion::new_unchecked(Quaternion::new(0.0, 1.0, 0.0, 0.0));
        let p = f.to_vehicle(&frd_in_nwu, &Vector3::zeros(), &Vector3::zeros(), &Vector3::new(0.0, 0.0, 0.3));
        assert!(p.local_from_vehicle.angle() < EPS);
        assert!(close(&p.rate_vehicle_rad_s, [0.0, 0.0, 0.3]));
    }

    #[test]
    fn an_enu_world_maps_east_to_plus_y_and_north_to_plus_x() {
        let f = Frames::new(WorldFrame::Enu, [0.0, 1.0, 0.0, 0.0], [0.0; 3]).expect("frames");
        // An upright IMU facing north in ENU is yawed +90° from east.
        let north = UnitQuaternion::from_euler_angles(0.0, 0.0, FRAC_PI_2);
        let p = f.to_vehicle(&north, &Vector3::new(1.0, 2.0, 3.0), &Vector3::new(0.0, 1.0, 0.0), &Vector3::zeros());
        assert!(close(&p.position_local_m, [2.0, 1.0, -3.0]), "{:?}", p.position_local_m);
        assert!(p.local_from_vehicle.angle() < 1e-9, "facing north: yaw 0");
        assert!(close(&p.velocity_vehicle_m_s, [1.0, 0.0, 0.0]), "{:?}", p.velocity_vehicle_m_s);
    }

    #[test]
    fn the_lever_arm_moves_the_pose_to_the_vehicle_origin() {
        // IMU 0.2 m forward of the origin, 0.1 m above it (−z in FRD).
        let f = Frames::new(WorldFrame::Nwu, [0.0, 1.0, 0.0, 0.0], [0.2, 0.0, -0.1]).expect("frames");
        let p = f.to_vehicle(&upright(0.0), &Vector3::new(5.0, 0.0, 1.0), &Vector3::zeros(), &Vector3::zeros());
        assert!(close(&p.position_local_m, [4.8, 0.0, -0.9]), "{:?}", p.position_local_m);
        // Spinning right at 1 rad/s, the IMU 0.2 m ahead moves right at 0.2 m/s; the origin
        // stands.
        let spin = Vector3::new(0.0, 0.0, -1.0);
        let imu_velocity_world = Vector3::new(0.0, -0.2, 0.0);
        let p = f.to_vehicle(&upright(0.0), &Vector3::zeros(), &imu_velocity_world, &spin);
        assert!(p.velocity_vehicle_m_s.norm() < 1e-9, "{:?}", p.velocity_vehicle_m_s);
    }

    #[test]
    fn converting_back_gives_kestrels_pose() {
        let f = Frames::new(WorldFrame::Nwu, [0.9, 0.1, -0.3, 0.2], [0.1, -0.05, 0.3]).expect("frames");
        let q = UnitQuaternion::from_euler_angles(0.2, -0.4, 2.5);
        let p = Vector3::new(3.0, -4.0, 1.25);
        let v = f.to_vehicle(&q, &p, &Vector3::zeros(), &Vector3::zeros());
        let (p_back, q_back) = f.to_world(&v);
        assert!((p_back - p).norm() < 1e-9 && q_back.angle_to(&q) < 1e-9);
    }

    #[test]
    fn body_rate_recovers_a_constant_rotation() {
        let from = UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3);
        let w = Vector3::new(0.3, -0.2, 0.5);
        let to = from * UnitQuaternion::from_scaled_axis(w * 0.02);
        assert!((body_rate(&from, &to, 0.02) - w).norm() < 1e-9);
        assert_eq!(body_rate(&from, &to, 0.0), Vector3::zeros());
    }

    #[test]
    fn a_zero_mounting_is_refused() {
        assert!(Frames::new(WorldFrame::Nwu, [0.0; 4], [0.0; 3]).is_none());
        assert!(Frames::new(WorldFrame::Nwu, [1.0, 0.0, 0.0, 0.0], [f64::NAN, 0.0, 0.0]).is_none());
    }
}
