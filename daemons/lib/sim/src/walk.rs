//! A person walking with the device loosely attached to a backpack: along a [`Path`], with
//! stops, the body's bob, sway and surge at step and stride frequency, and the wobble of the
//! device about its mount. Every oscillation is scaled by the walking speed, so a stop is a
//! real stop: position, velocity, acceleration and angular rate exactly zero.

use kestrel_config::{Invalid, check_range};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::body::{BodyState, orientation_zyx};
use crate::jet::{Jet, SMOOTHSTEP5, SMOOTHSTEP5_INTEGRAL};
use crate::path::Path;

/// How the person walks and how the device sits on them (`[sim.scenario.walk]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WalkParams {
    /// Cruising speed, m/s.
    pub speed_m_s: f64,
    /// Time to speed up from standstill to cruising (and to slow down), s.
    pub ramp_s: f64,
    /// Length of one step, m (two steps make a stride).
    pub step_length_m: f64,
    /// Vertical bob amplitude, once per step, m.
    pub bob_m: f64,
    /// Lateral sway amplitude, once per stride, m.
    pub sway_m: f64,
    /// Forward surge amplitude, once per step, m.
    pub surge_m: f64,
    /// Pitch of the device on its mount, rad (positive: the front tilts down, so the scan
    /// plane sweeps floor ahead and ceiling behind and the walk maps in 3D).
    pub mount_pitch_rad: f64,
    /// Roll of the device on its mount, rad.
    pub mount_roll_rad: f64,
    /// Wobble amplitude about the forward axis (stride frequency), rad.
    pub wobble_roll_rad: f64,
    /// Wobble amplitude about the lateral axis (step frequency), rad.
    pub wobble_pitch_rad: f64,
    /// Wobble amplitude about the vertical axis (stride frequency), rad.
    pub wobble_yaw_rad: f64,
    /// Amplitude of the higher harmonics of a loose mount, rad.
    pub wobble_harmonic_rad: f64,
}

impl Default for WalkParams {
    fn default() -> Self {
        Self {
            speed_m_s: 1.2,
            ramp_s: 1.2,
            step_length_m: 0.7,
            bob_m: 0.025,
            sway_m: 0.02,
            surge_m: 0.01,
            mount_pitch_rad: 15f64.to_radians(),
            mount_roll_rad: 0.0,
            wobble_roll_rad: 2.5f64.to_radians(),
            wobble_pitch_rad: 2.0f64.to_radians(),
            wobble_yaw_rad: 1.5f64.to_radians(),
            wobble_harmonic_rad: 0.6f64.to_radians(),
        }
    }
}

impl WalkParams {
    /// The first value out of range, with its key under `sim.scenario.walk`.
    pub fn validate(&self) -> Result<(), Invalid> {
        let k = |name: &str| format!("sim.scenario.walk.{name}");
        check_range(&k("speed_m_s"), self.speed_m_s, 0.1, 5.0)?;
        check_range(&k("ramp_s"), self.ramp_s, 0.1, 10.0)?;
        check_range(&k("step_length_m"), self.step_length_m, 0.2, 2.0)?;
        for (name, v) in [("bob_m", self.bob_m), ("sway_m", self.sway_m), ("surge_m", self.surge_m)] {
            check_range(&k(name), v, 0.0, 0.2)?;
        }
        check_range(&k("mount_pitch_rad"), self.mount_pitch_rad, -1.2, 1.2)?;
        check_range(&k("mount_roll_rad"), self.mount_roll_rad, -1.2, 1.2)?;
        for (name, v) in [
            ("wobble_roll_rad", self.wobble_roll_rad),
            ("wobble_pitch_rad", self.wobble_pitch_rad),
            ("wobble_yaw_rad", self.wobble_yaw_rad),
            ("wobble_harmonic_rad", self.wobble_harmonic_rad),
        ] {
            check_range(&k(name), v, 0.0, 0.5)?;
        }
        Ok(())
    }
}

/// One piece of the schedule.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// Standing at arc length `s` from `t0` to `t1`.
    Still { t0: f64, t1: f64, s: f64 },
    /// Walking from `s0` to `s1` at cruising speed `v`, from `t0` to `t1`.
    Move { t0: f64, t1: f64, s0: f64, s1: f64, v: f64, ramp: f64 },
}

impl Phase {
    fn t0(&self) -> f64 {
        match *self {
            Phase::Still { t0, .. } | Phase::Move { t0, .. } => t0,
        }
    }
    fn t1(&self) -> f64 {
        match *self {
            Phase::Still { t1, .. } | Phase::Move { t1, .. } => t1,
        }
    }
}

/// A walk along a path with stops.
#[derive(Debug, Clone)]
pub struct WalkMotion {
    path: Path,
    params: WalkParams,
    phases: Vec<Phase>,
}

/// Where to stop along the path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stop {
    /// Arc length along the path, m.
    pub at_m: f64,
    /// How long, s.
    pub duration_s: f64,
}

impl WalkMotion {
    /// Stands still for `initial_still_s`, walks the path stopping at each of `stops`
    /// (increasing arc lengths inside the path), and stands still for `final_still_s` at its end.
    pub fn new(path: Path, params: WalkParams, initial_still_s: f64, stops: &[Stop], final_still_s: f64) -> Self {
        let mut phases = Vec::new();
        let mut t = 0.0;
        let mut s = 0.0;
        phases.push(Phase::Still { t0: t, t1: initial_still_s, s });
        t = initial_still_s;
        let ends =
            stops.iter().map(|st| (st.at_m, st.duration_s)).chain(std::iter::once((path.length(), final_still_s)));
        for (s1, hold) in ends {
            let distance = s1 - s;
            if distance <= 1e-9 {
                phases.push(Phase::Still { t0: t, t1: t + hold, s });
                t += hold;
                continue;
            }
            // Long enough to reach cruising speed, or slower for a short leg (then the
            // speed-up and slow-down meet in the middle).
            let ramp = params.ramp_s;
            let v = params.speed_m_s.min(distance / ramp);
            let cruise = (distance - v * ramp) / v;
            let t1 = t + 2.0 * ramp + cruise.max(0.0);
            phases.push(Phase::Move { t0: t, t1, s0: s, s1, v, ramp });
            phases.push(Phase::Still { t0: t1, t1: t1 + hold, s: s1 });
            t = t1 + hold;
            s = s1;
        }
        Self { path, params, phases }
    }

    /// Length of the walk including the still periods, s.
    pub fn duration_s(&self) -> f64 {
        self.phases.last().map_or(0.0, Phase::t1)
    }

    /// The still periods, `[start, end]`, s.
    pub fn still_intervals(&self) -> Vec<[f64; 2]> {
        self.phases
            .iter()
            .filter_map(|p| match *p {
                Phase::Still { t0, t1, .. } if t1 > t0 => Some([t0, t1]),
                _ => None,
            })
            .collect()
    }

    /// Arc length along the path and the gait envelope (0 at rest, 1 at cruising speed).
    fn progress(&self, t: f64) -> (Jet, Jet) {
        let i = self.phases.partition_point(|p| p.t0() <= t).saturating_sub(1);
        match self.phases[i] {
            Phase::Still { s, .. } => (Jet::constant(s), Jet::constant(0.0)),
            Phase::Move { t0, t1, s0, s1, v, ramp } => {
                let k = v / self.params.speed_m_s;
                if t < t0 + ramp {
                    let tau = Jet::new((t - t0) / ramp, 1.0 / ramp, 0.0);
                    (tau.poly(&SMOOTHSTEP5_INTEGRAL).scale(v * ramp).offset(s0), tau.poly(&SMOOTHSTEP5).scale(k))
                } else if t > t1 - ramp {
                    let tau = Jet::new((t1 - t) / ramp, -1.0 / ramp, 0.0);
                    (tau.poly(&SMOOTHSTEP5_INTEGRAL).scale(-v * ramp).offset(s1), tau.poly(&SMOOTHSTEP5).scale(k))
                } else {
                    (Jet::new(s0 + 0.5 * v * ramp + v * (t - t0 - ramp), v, 0.0), Jet::constant(k))
                }
            }
        }
    }

    /// The body state at `t` (s from the start of the walk).
    pub fn state(&self, t: f64) -> BodyState {
        let p = &self.params;
        let (s, envelope) = self.progress(t);
        // Gait phase: one cycle per step, tied to the distance walked.
        let step = s.scale(std::f64::consts::TAU / p.step_length_m);
        let half = step.scale(0.5);
        let osc = |phase: Jet, offset: f64, amplitude: f64| (phase.offset(offset)).sin().scale(amplitude) * envelope;
        let surge = osc(step, 0.4, p.surge_m);
        let on_path = self.path.at(s + surge);
        let sway = osc(half, 0.0, p.sway_m);
        let heading = on_path.heading;
        // Sway is sideways: along the left normal (−sin h, cos h) of the direction of travel.
        let x = on_path.x - heading.sin() * sway;
        let y = on_path.y + heading.cos() * sway;
        let z = osc(step, std::f64::consts::FRAC_PI_2, p.bob_m);
        let yaw = heading + osc(half, 0.7, p.wobble_yaw_rad) + osc(step.scale(1.5), 2.2, p.wobble_harmonic_rad);
        let pitch = osc(step, 1.9, p.wobble_pitch_rad).offset(p.mount_pitch_rad)
            + osc(step.scale(2.0), 0.3, p.wobble_harmonic_rad);
        let roll = osc(half, 2.6, p.wobble_roll_rad).offset(p.mount_roll_rad)
            + osc(step.scale(1.5), 1.1, p.wobble_harmonic_rad);
        let (world_from_body, rate_body_rad_s) = orientation_zyx(yaw, pitch, roll);
        BodyState {
            t_s: t,
            position_m: Vector3::new(x.v, y.v, z.v),
            velocity_m_s: Vector3::new(x.d1, y.d1, z.d1),
            accel_m_s2: Vector3::new(x.d2, y.d2, z.d2),
            world_from_body,
            rate_body_rad_s,
        }
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector2;

    use super::*;

    fn walk() -> WalkMotion {
        let path =
            Path::rounded_polyline(&[Vector2::new(0.0, 0.0), Vector2::new(8.0, 0.0), Vector2::new(8.0, 6.0)], 1.0);
        let stops = [Stop { at_m: 4.0, duration_s: 3.0 }, Stop { at_m: 9.0, duration_s: 2.0 }];
        WalkMotion::new(path, WalkParams::default(), 2.0, &stops, 2.0)
    }

    #[test]
    fn stops_are_exactly_still() {
        let w = walk();
        let stills = w.still_intervals();
        assert_eq!(stills.len(), 4);
        for [a, b] in stills {
            let first = w.state(a);
            for k in 0..=20 {
                let s = w.state(a + (b - a) * k as f64 / 20.0);
                assert_eq!(s.velocity_m_s, Vector3::zeros(), "t = {}", s.t_s);
                assert_eq!(s.accel_m_s2, Vector3::zeros());
                assert_eq!(s.rate_body_rad_s, Vector3::zeros());
                assert_eq!(s.position_m, first.position_m);
            }
        }
        let end = w.state(w.duration_s());
        assert!((end.position_m - Vector3::new(8.0, 6.0, 0.0)).norm() < 1e-9, "{}", end.position_m);
    }

    #[test]
    fn derivatives_are_consistent_with_positions() {
        let w = walk();
        let h = 1e-5;
        for k in 1..200 {
            let t = w.duration_s() * k as f64 / 200.0;
            let (a, b, c) = (w.state(t - h), w.state(t), w.state(t + h));
            let v = (c.position_m - a.position_m) / (2.0 * h);
            let acc = (c.velocity_m_s - a.velocity_m_s) / (2.0 * h);
            assert!((v - b.velocity_m_s).norm() < 1e-5, "t = {t}: {v} vs {}", b.velocity_m_s);
            assert!((acc - b.accel_m_s2).norm() < 1e-3, "t = {t}: {acc} vs {}", b.accel_m_s2);
        }
    }

    #[test]
    fn walking_moves_like_a_person() {
        let w = walk();
        let (mut max_speed, mut max_z, mut max_rate): (f64, f64, f64) = (0.0, 0.0, 0.0);
        let n = 5000;
        for k in 0..n {
            let s = w.state(w.duration_s() * k as f64 / n as f64);
            max_speed = max_speed.max(s.velocity_m_s.norm());
            max_z = max_z.max(s.position_m.z.abs());
            max_rate = max_rate.max(s.rate_body_rad_s.norm());
        }
        assert!(max_speed > 1.1 && max_speed < 1.6, "{max_speed}");
        assert!(max_z > 0.02 && max_z <= 0.025 + 1e-12, "{max_z}");
        assert!(max_rate > 0.1 && max_rate < 3.0, "{max_rate}");
    }
}
