//! A multirotor flying an indoor route: it stands on the floor, takes off, hovers, flies
//! straight legs between waypoints (tilting into each acceleration and out of it as a
//! multirotor does, since its thrust is along its body z axis), stops at each corner and yaws
//! to the next leg, turns round at the end and lands. Airborne it never stands still: the
//! position wanders by a few centimetres and the yaw by a fraction of a degree, as a hovering
//! drone's does, and the frame vibrates; only the time on the floor is still.
//!
//! The attitude is the one whose body z axis lies along `a + g` (thrust, drag neglected):
//! the accelerometer reads no horizontal force in body axes except the vibration's. The tilt's
//! rate follows the jerk, so every move is a [`SMOOTHSTEP7`] (zero jerk at both ends) and the
//! trajectory is carried as [`Jet3`]s.

use kestrel_config::{Invalid, check_range};
use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::body::{BodyState, orientation_zyx};
use crate::imu::STANDARD_GRAVITY_M_S2;
use crate::jet::{Jet, Jet3, SMOOTHSTEP7, SMOOTHSTEP7_DERIVATIVE, SMOOTHSTEP7_INTEGRAL};

/// How the drone flies (`[sim.scenario.drone]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DroneParams {
    /// Height of the IMU above the floor when landed, m.
    pub ground_clearance_m: f64,
    /// Flight height above the take-off point, m.
    pub altitude_m: f64,
    /// Time to climb to the flight height (and to land from it), s.
    pub climb_s: f64,
    /// Cruising speed along a leg, m/s.
    pub speed_m_s: f64,
    /// Time to speed up from hover to cruising (and to slow down), s: with the cruising speed
    /// it sets the tilt (1.5 m/s in 1.5 s tilts by up to 12°).
    pub ramp_s: f64,
    /// Hover before and after each leg and each yaw turn, s.
    pub hover_s: f64,
    /// Time of a 90° yaw turn, s (longer turns take proportionally longer).
    pub yaw_turn_s: f64,
    /// Amplitude of the position wander while airborne, m.
    pub wander_m: f64,
    /// Amplitude of the yaw wander while airborne, rad.
    pub wander_yaw_rad: f64,
    /// Amplitude of the frame's vertical vibration while airborne, m/s².
    pub vibration_m_s2: f64,
    /// Frequency of the vibration, Hz (below the IMU's Nyquist frequency, or it aliases as it
    /// would on a real IMU without its low-pass filter).
    pub vibration_hz: f64,
}

impl Default for DroneParams {
    fn default() -> Self {
        Self {
            ground_clearance_m: 0.1,
            altitude_m: 1.2,
            climb_s: 3.0,
            speed_m_s: 1.5,
            ramp_s: 1.5,
            hover_s: 2.0,
            yaw_turn_s: 3.0,
            wander_m: 0.03,
            wander_yaw_rad: 0.5f64.to_radians(),
            vibration_m_s2: 0.3,
            vibration_hz: 47.0,
        }
    }
}

impl DroneParams {
    /// The first value out of range, with its key under `sim.scenario.drone`.
    pub fn validate(&self) -> Result<(), Invalid> {
        let k = |name: &str| format!("sim.scenario.drone.{name}");
        check_range(&k("ground_clearance_m"), self.ground_clearance_m, 0.0, 1.0)?;
        check_range(&k("altitude_m"), self.altitude_m, 0.2, 2.0)?;
        check_range(&k("climb_s"), self.climb_s, 0.5, 30.0)?;
        check_range(&k("speed_m_s"), self.speed_m_s, 0.1, 10.0)?;
        check_range(&k("ramp_s"), self.ramp_s, 0.3, 20.0)?;
        check_range(&k("hover_s"), self.hover_s, 0.0, 60.0)?;
        check_range(&k("yaw_turn_s"), self.yaw_turn_s, 0.5, 30.0)?;
        check_range(&k("wander_m"), self.wander_m, 0.0, 0.2)?;
        check_range(&k("wander_yaw_rad"), self.wander_yaw_rad, 0.0, 0.1)?;
        check_range(&k("vibration_m_s2"), self.vibration_m_s2, 0.0, 10.0)?;
        check_range(&k("vibration_hz"), self.vibration_hz, 1.0, 1000.0)
    }
}

/// One piece of the flight.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// On the floor at `at` (the IMU `ground_clearance_m` above it), heading `yaw`.
    Ground { at: Vector2<f64>, yaw: f64 },
    /// Climbing (`up`) or descending between the floor and the flight height.
    Climb { at: Vector2<f64>, yaw: f64, up: bool },
    /// Hovering at `at`.
    Hover { at: Vector2<f64>, yaw: f64 },
    /// Turning from `yaw` by `angle` while hovering.
    Yaw { at: Vector2<f64>, yaw: f64, angle: f64 },
    /// Flying straight from `from` by `length` along `heading` at cruising speed `v`, facing
    /// `yaw`.
    Leg { from: Vector2<f64>, heading: f64, length: f64, v: f64, yaw: f64 },
}

/// A phase and its time span, s.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Piece {
    t0: f64,
    t1: f64,
    phase: Phase,
}

/// Wrap an angle to (−π, π].
fn wrap(a: f64) -> f64 {
    let w = a.rem_euclid(std::f64::consts::TAU);
    if w > std::f64::consts::PI { w - std::f64::consts::TAU } else { w }
}

/// A flight through waypoints.
#[derive(Debug, Clone)]
pub struct DroneMotion {
    params: DroneParams,
    pieces: Vec<Piece>,
}

impl DroneMotion {
    /// Stands on the floor at the first waypoint, facing the first leg, for
    /// `initial_still_s`; takes off; flies each leg facing along it, yawing to the next leg's
    /// heading between legs; turns round at the last waypoint, lands, and stands for
    /// `final_still_s`.
    pub fn new(waypoints: &[Vector2<f64>], params: DroneParams, initial_still_s: f64, final_still_s: f64) -> Self {
        assert!(waypoints.len() >= 2, "a flight needs two waypoints");
        let p = &params;
        let heading_of = |k: usize| {
            let d = waypoints[k + 1] - waypoints[k];
            d.y.atan2(d.x)
        };
        let mut pieces = Vec::new();
        let mut t = 0.0;
        let mut at = waypoints[0];
        let mut yaw = heading_of(0);
        let mut push = |duration: f64, phase: Phase| {
            pieces.push(Piece { t0: t, t1: t + duration, phase });
            t += duration;
        };
        push(initial_still_s, Phase::Ground { at, yaw });
        push(p.climb_s, Phase::Climb { at, yaw, up: true });
        push(p.hover_s, Phase::Hover { at, yaw });
        for k in 0..waypoints.len() - 1 {
            let heading = heading_of(k);
            let turn = wrap(heading - yaw);
            if turn.abs() > 1e-9 {
                let duration = p.yaw_turn_s * (turn.abs() / std::f64::consts::FRAC_PI_2).max(0.5);
                push(duration, Phase::Yaw { at, yaw, angle: turn });
                yaw = heading;
                push(p.hover_s, Phase::Hover { at, yaw });
            }
            let length = (waypoints[k + 1] - waypoints[k]).norm();
            // Long enough to reach cruising speed, or slower for a short leg.
            let v = p.speed_m_s.min(length / p.ramp_s);
            let cruise = (length - v * p.ramp_s) / v;
            let duration = 2.0 * p.ramp_s + cruise.max(0.0);
            push(duration, Phase::Leg { from: at, heading, length, v, yaw });
            at = waypoints[k + 1];
            push(p.hover_s, Phase::Hover { at, yaw });
        }
        let back = std::f64::consts::PI;
        push(2.0 * p.yaw_turn_s, Phase::Yaw { at, yaw, angle: back });
        yaw = wrap(yaw + back);
        push(p.hover_s, Phase::Hover { at, yaw });
        push(p.climb_s, Phase::Climb { at, yaw, up: false });
        push(final_still_s, Phase::Ground { at, yaw });
        Self { params, pieces }
    }

    /// Length of the flight including the time on the floor, s.
    pub fn duration_s(&self) -> f64 {
        self.pieces.last().map_or(0.0, |p| p.t1)
    }

    /// The still periods (on the floor before take-off and after landing), `[start, end]`, s.
    pub fn still_intervals(&self) -> Vec<[f64; 2]> {
        self.pieces
            .iter()
            .filter(|p| matches!(p.phase, Phase::Ground { .. }) && p.t1 > p.t0)
            .map(|p| [p.t0, p.t1])
            .collect()
    }

    /// The times in the air (from the start of the take-off to the end of the landing), s.
    pub fn airborne_interval(&self) -> [f64; 2] {
        let mut climbs = self.pieces.iter().filter(|p| matches!(p.phase, Phase::Climb { .. }));
        let take_off = climbs.clone().next().map_or(0.0, |p| p.t0);
        [take_off, climbs.next_back().map_or(0.0, |p| p.t1)]
    }

    /// x, y, z, yaw of the flight plan without wander, and the airborne envelope (0 on the
    /// floor, 1 in the air, a smoothstep between).
    fn plan(&self, t: f64) -> ([Jet3; 4], Jet3) {
        let i = self.pieces.partition_point(|p| p.t0 <= t).saturating_sub(1);
        let Piece { t0, t1, phase } = self.pieces[i];
        let p = &self.params;
        let still = |at: Vector2<f64>, z: f64, yaw: f64| {
            [Jet3::constant(at.x), Jet3::constant(at.y), Jet3::constant(z), Jet3::constant(yaw)]
        };
        let tau = |t0: f64, t1: f64| Jet::new((t - t0) / (t1 - t0), 1.0 / (t1 - t0), 0.0);
        match phase {
            Phase::Ground { at, yaw } => (still(at, 0.0, yaw), Jet3::constant(0.0)),
            Phase::Hover { at, yaw } => (still(at, p.altitude_m, yaw), Jet3::constant(1.0)),
            Phase::Climb { at, yaw, up } => {
                let s = Jet3::poly(tau(t0, t1), &SMOOTHSTEP7, &SMOOTHSTEP7_DERIVATIVE);
                let lift = if up { s } else { s.scale(-1.0).offset(1.0) };
                let [x, y, _, yaw] = still(at, 0.0, yaw);
                ([x, y, lift.scale(p.altitude_m), yaw], lift)
            }
            Phase::Yaw { at, yaw, angle } => {
                let turned = Jet3::poly(tau(t0, t1), &SMOOTHSTEP7, &SMOOTHSTEP7_DERIVATIVE).scale(angle).offset(yaw);
                let [x, y, z, _] = still(at, p.altitude_m, yaw);
                ([x, y, z, turned], Jet3::constant(1.0))
            }
            Phase::Leg { from, heading, length, v, yaw } => {
                let ramp = p.ramp_s.min(0.5 * (t1 - t0));
                // Distance along the leg: speed v·S7 up, cruise, v·S7 down.
                let s = if t < t0 + ramp {
                    Jet3::poly(tau(t0, t0 + ramp), &SMOOTHSTEP7_INTEGRAL, &SMOOTHSTEP7).scale(v * ramp)
                } else if t > t1 - ramp {
                    let back = Jet::new((t1 - t) / ramp, -1.0 / ramp, 0.0);
                    Jet3::poly(back, &SMOOTHSTEP7_INTEGRAL, &SMOOTHSTEP7).scale(-v * ramp).offset(length)
                } else {
                    Jet3 { value: Jet::new(0.5 * v * ramp + v * (t - t0 - ramp), v, 0.0), rate: Jet::constant(v) }
                };
                let (sh, ch) = heading.sin_cos();
                let x = s.scale(ch).offset(from.x);
                let y = s.scale(sh).offset(from.y);
                ([x, y, Jet3::constant(p.altitude_m), Jet3::constant(yaw)], Jet3::constant(1.0))
            }
        }
    }

    /// The body state at `t` (s from the start).
    pub fn state(&self, t: f64) -> BodyState {
        let p = &self.params;
        let ([x, y, z, yaw], airborne) = self.plan(t);
        // Wander: two incommensurate periods per axis, only in the air.
        let wander = |amplitude: f64, a: (f64, f64), b: (f64, f64)| {
            let w = |(period, phase): (f64, f64)| Jet3::sin_of_time(t, std::f64::consts::TAU / period, phase);
            (w(a).scale(0.6) + w(b).scale(0.4)).scale(amplitude) * airborne
        };
        let x = x + wander(p.wander_m, (3.7, 0.3), (1.9, 2.1));
        let y = y + wander(p.wander_m, (4.3, 1.2), (2.3, 0.7));
        let z = z + wander(0.5 * p.wander_m, (2.9, 2.6), (1.7, 1.4));
        let yaw = yaw + wander(p.wander_yaw_rad, (3.1, 0.9), (1.3, 2.8));
        // Thrust along body z: z_body ∥ a + g, written in the yawed frame.
        let (sy, cy) = yaw.value.v.sin_cos();
        let w = yaw.value.d1;
        let [ax, ay, az] = [x, y, z].map(|c| c.value.d2);
        let [jx, jy, jz] = [x, y, z].map(|c| c.d3());
        let fx = cy * ax + sy * ay;
        let fy = -sy * ax + cy * ay;
        let fz = az + STANDARD_GRAVITY_M_S2;
        let dfx = cy * jx + sy * jy + w * fy;
        let dfy = -sy * jx + cy * jy - w * fx;
        let h = fx.hypot(fz);
        let dh = (fx * dfx + fz * jz) / h;
        // orientation_zyx reads each angle's value and rate only.
        let pitch = Jet::new(fx.atan2(fz), (dfx * fz - fx * jz) / (h * h), 0.0);
        let roll = Jet::new((-fy).atan2(h), (-dfy * h + fy * dh) / (fy * fy + h * h), 0.0);
        let (world_from_body, rate_body_rad_s) = orientation_zyx(yaw.value, pitch, roll);
        // The frame's vibration: vertical, in the air only, not followed by the attitude.
        let omega = std::f64::consts::TAU * p.vibration_hz;
        let shake = (Jet3::sin_of_time(t, omega, 0.0) * airborne).scale(p.vibration_m_s2 / (omega * omega));
        let z = z + shake;
        BodyState {
            t_s: t,
            position_m: Vector3::new(x.value.v, y.value.v, z.value.v),
            velocity_m_s: Vector3::new(x.value.d1, y.value.d1, z.value.d1),
            accel_m_s2: Vector3::new(x.value.d2, y.value.d2, z.value.d2),
            world_from_body,
            rate_body_rad_s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flight(params: DroneParams) -> DroneMotion {
        let waypoints = [Vector2::new(0.0, 0.0), Vector2::new(10.0, 0.0), Vector2::new(10.0, 6.0)];
        DroneMotion::new(&waypoints, params, 2.0, 2.0)
    }

    #[test]
    fn only_the_time_on_the_floor_is_still() {
        let d = flight(DroneParams::default());
        let stills = d.still_intervals();
        assert_eq!(stills.len(), 2);
        for [a, b] in &stills {
            let first = d.state(*a);
            for k in 0..=10 {
                let s = d.state(a + (b - a) * k as f64 / 10.0);
                assert_eq!(s.velocity_m_s, Vector3::zeros());
                assert_eq!(s.accel_m_s2, Vector3::zeros());
                assert_eq!(s.rate_body_rad_s, Vector3::zeros());
                assert_eq!(s.position_m, first.position_m);
            }
        }
        assert_eq!(d.state(0.0).position_m, Vector3::zeros());
        let end = d.state(d.duration_s()).position_m;
        assert!((end - Vector3::new(10.0, 6.0, 0.0)).norm() < 1e-9, "{end}");
        // Airborne, even in a hover, it moves.
        let [up, down] = d.airborne_interval();
        let n = 400;
        let slowest = (1..n)
            .map(|k| d.state(up + 3.0 + (down - up - 6.0) * k as f64 / n as f64).velocity_m_s.norm())
            .fold(f64::INFINITY, f64::min);
        assert!(slowest > 1e-4, "{slowest}");
    }

    #[test]
    fn derivatives_are_consistent_with_positions_and_orientations() {
        let d = flight(DroneParams::default());
        let h = 1e-5;
        for k in 1..400 {
            let t = d.duration_s() * k as f64 / 400.0;
            let (a, b, c) = (d.state(t - h), d.state(t), d.state(t + h));
            let v = (c.position_m - a.position_m) / (2.0 * h);
            let acc = (c.velocity_m_s - a.velocity_m_s) / (2.0 * h);
            assert!((v - b.velocity_m_s).norm() < 1e-5, "t = {t}: {v} vs {}", b.velocity_m_s);
            assert!((acc - b.accel_m_s2).norm() < 2e-3, "t = {t}: {acc} vs {}", b.accel_m_s2);
            let rate = (a.world_from_body.inverse() * c.world_from_body).scaled_axis() / (2.0 * h);
            assert!((rate - b.rate_body_rad_s).norm() < 1e-5, "t = {t}: {rate} vs {}", b.rate_body_rad_s);
        }
    }

    #[test]
    fn thrust_is_along_body_z_and_the_drone_tilts_into_its_acceleration() {
        let d = flight(DroneParams { vibration_m_s2: 0.0, ..DroneParams::default() });
        let (mut max_tilt, mut max_speed): (f64, f64) = (0.0, 0.0);
        for k in 0..4000 {
            let s = d.state(d.duration_s() * k as f64 / 4000.0);
            let f = s.specific_force_body(STANDARD_GRAVITY_M_S2);
            assert!(f.x.abs() < 1e-9 && f.y.abs() < 1e-9, "t = {}: {f}", s.t_s);
            let up = s.world_from_body * Vector3::z();
            max_tilt = max_tilt.max(up.z.acos());
            max_speed = max_speed.max(s.velocity_m_s.norm());
            // Nose down when speeding up forward: body z leans towards the acceleration.
            if s.accel_m_s2.xy().norm() > 0.5 {
                assert!(up.xy().dot(&s.accel_m_s2.xy()) > 0.0, "t = {}", s.t_s);
            }
        }
        assert!(max_tilt > 8f64.to_radians() && max_tilt < 16f64.to_radians(), "{}", max_tilt.to_degrees());
        assert!(max_speed > 1.45 && max_speed < 1.6, "{max_speed}");
    }

    #[test]
    fn it_faces_each_leg_and_turns_round_at_the_end() {
        let d = flight(DroneParams::default());
        let yaw = |t: f64| d.state(t).world_from_body.euler_angles().2;
        let legs: Vec<(f64, f64, f64)> = d
            .pieces
            .iter()
            .filter_map(|p| match p.phase {
                Phase::Leg { heading, .. } => Some((p.t0, p.t1, heading)),
                _ => None,
            })
            .collect();
        assert_eq!(legs.len(), 2);
        for (t0, t1, heading) in legs {
            assert!(wrap(yaw(0.5 * (t0 + t1)) - heading).abs() < 0.02, "{t0}");
        }
        assert!(wrap(yaw(d.duration_s()) - (std::f64::consts::FRAC_PI_2 + std::f64::consts::PI)).abs() < 1e-9);
    }
}
