//! The MAVLink messages kestrel-mavlink sends, built from an [`Estimate`] (the `mavlink`
//! crate's ardupilotmega dialect, a superset of common).

use mavlink::dialects::ardupilotmega as apm;
use mavlink::dialects::ardupilotmega::MavMessage;

use crate::tracker::Estimate;

/// `ODOMETRY`: position in `MAV_FRAME_LOCAL_FRD` (20), velocity and rates in
/// `MAV_FRAME_BODY_FRD` (12), the only pair ArduPilot takes (PX4 takes it too).
pub fn odometry(e: &Estimate, time_usec: u64) -> MavMessage {
    let v = &e.vehicle;
    let q = v.local_from_vehicle;
    MavMessage::ODOMETRY(apm::ODOMETRY_DATA {
        time_usec,
        x: v.position_local_m.x as f32,
        y: v.position_local_m.y as f32,
        z: v.position_local_m.z as f32,
        q: [q.w as f32, q.i as f32, q.j as f32, q.k as f32],
        vx: v.velocity_vehicle_m_s.x as f32,
        vy: v.velocity_vehicle_m_s.y as f32,
        vz: v.velocity_vehicle_m_s.z as f32,
        rollspeed: v.rate_vehicle_rad_s.x as f32,
        pitchspeed: v.rate_vehicle_rad_s.y as f32,
        yawspeed: v.rate_vehicle_rad_s.z as f32,
        pose_covariance: e.variances.pose_covariance(),
        velocity_covariance: e.variances.velocity_covariance(),
        frame_id: apm::MavFrame::MAV_FRAME_LOCAL_FRD,
        child_frame_id: apm::MavFrame::MAV_FRAME_BODY_FRD,
        reset_counter: e.reset_counter,
        estimator_type: apm::MavEstimatorType::MAV_ESTIMATOR_TYPE_VIO,
        quality: e.quality,
    })
}

/// `VISION_POSITION_ESTIMATE`: the local position and roll, pitch, yaw (no quality field:
/// an unusable pose is not sent this way).
pub fn vision_position(e: &Estimate, time_usec: u64) -> MavMessage {
    let v = &e.vehicle;
    let (roll, pitch, yaw) = v.roll_pitch_yaw();
    MavMessage::VISION_POSITION_ESTIMATE(apm::VISION_POSITION_ESTIMATE_DATA {
        usec: time_usec,
        x: v.position_local_m.x as f32,
        y: v.position_local_m.y as f32,
        z: v.position_local_m.z as f32,
        roll: roll as f32,
        pitch: pitch as f32,
        yaw: yaw as f32,
        covariance: e.variances.pose_covariance(),
        reset_counter: e.reset_counter,
    })
}

/// `VISION_SPEED_ESTIMATE`: the velocity in the local frame.
pub fn vision_speed(e: &Estimate, time_usec: u64) -> MavMessage {
    let v = e.vehicle.velocity_local_m_s();
    MavMessage::VISION_SPEED_ESTIMATE(apm::VISION_SPEED_ESTIMATE_DATA {
        usec: time_usec,
        x: v.x as f32,
        y: v.y as f32,
        z: v.z as f32,
        covariance: e.variances.velocity_covariance_3x3(),
        reset_counter: e.reset_counter,
    })
}

/// Our `HEARTBEAT`: an onboard controller, no autopilot of its own; `active` while usable
/// poses go out, `standby` otherwise.
pub fn heartbeat(active: bool) -> MavMessage {
    MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: apm::MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: apm::MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: apm::MavModeFlag::empty(),
        system_status: if active { apm::MavState::MAV_STATE_ACTIVE } else { apm::MavState::MAV_STATE_STANDBY },
        mavlink_version: 3,
    })
}

/// `TIMESYNC`: a request (`tc1 = 0`, `ts1` our time) or an answer (`tc1` our time, `ts1`
/// the requester's), ns.
pub fn timesync(tc1: i64, ts1: i64, target_system: u8, target_component: u8) -> MavMessage {
    MavMessage::TIMESYNC(apm::TIMESYNC_DATA { tc1, ts1, target_system, target_component })
}

/// `SET_GPS_GLOBAL_ORIGIN` for `target_system`. MAVLink marks it superseded by the command
/// `MAV_CMD_DO_SET_GLOBAL_ORIGIN` (2025), which older firmware does not know; ArduPilot 4.x
/// and PX4 handle this message.
#[allow(deprecated)]
pub fn gps_origin(
    target_system: u8,
    latitude_deg: f64,
    longitude_deg: f64,
    altitude_m: f64,
    time_usec: u64,
) -> MavMessage {
    MavMessage::SET_GPS_GLOBAL_ORIGIN(apm::SET_GPS_GLOBAL_ORIGIN_DATA {
        latitude: (latitude_deg * 1e7).round() as i32,
        longitude: (longitude_deg * 1e7).round() as i32,
        altitude: (altitude_m * 1e3).round() as i32,
        target_system,
        time_usec,
    })
}
