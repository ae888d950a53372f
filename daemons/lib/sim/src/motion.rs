//! The kinds of motion the scenarios use: a human walk ([`crate::walk`]), a multirotor's
//! flight ([`crate::drone`]) and a sensor held still in many orientations ([`crate::poses`]).

use crate::body::BodyState;
use crate::drone::DroneMotion;
use crate::poses::PosesMotion;
use crate::walk::WalkMotion;

/// A motion the scenarios are made of.
#[derive(Debug, Clone)]
pub enum Motion {
    /// Walking along a path with stops.
    Walk(WalkMotion),
    /// Flying from waypoint to waypoint.
    Flight(DroneMotion),
    /// Held still in a sequence of orientations.
    Poses(PosesMotion),
}

impl Motion {
    /// The body state at `t_s` (clamped to the motion's time span).
    pub fn state(&self, t_s: f64) -> BodyState {
        let t = t_s.clamp(0.0, self.duration_s());
        match self {
            Motion::Walk(w) => w.state(t),
            Motion::Flight(d) => d.state(t),
            Motion::Poses(p) => p.state(t),
        }
    }

    /// Length of the motion, s.
    pub fn duration_s(&self) -> f64 {
        match self {
            Motion::Walk(w) => w.duration_s(),
            Motion::Flight(d) => d.duration_s(),
            Motion::Poses(p) => p.duration_s(),
        }
    }

    /// The times at which the body is at rest, as `[start, end]` intervals, s.
    pub fn still_intervals(&self) -> Vec<[f64; 2]> {
        match self {
            Motion::Walk(w) => w.still_intervals(),
            Motion::Flight(d) => d.still_intervals(),
            Motion::Poses(p) => p.still_intervals(),
        }
    }
}
