//! The scenarios: a world and a motion through it.

use std::fmt;
use std::str::FromStr;
use std::sync::Arc;

use kestrel_config::{Invalid, check_range};
use nalgebra::UnitQuaternion;
use serde::{Deserialize, Serialize};

use crate::drone::{DroneMotion, DroneParams};
use crate::motion::Motion;
use crate::path::Path;
use crate::people::People;
use crate::poses::{HeldPose, PosesMotion, spread_orientations};
use crate::walk::{Stop, WalkMotion, WalkParams};
use crate::world::World;
use crate::worlds;

/// The scenarios `kestrel sim` knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ScenarioName {
    /// The paper's experiment: a backpack walk along an L-shaped corridor with a 90° turn
    /// in the middle, stopping 4 times for a few seconds.
    Corridor,
    /// A closed walk round a ring corridor, identical start and end, stopping every 4 m.
    Loop,
    /// A multirotor flying the paper's corridor: take-off, hover, the first leg, a 90° yaw
    /// turn, the second leg, a turn round, landing; never still in the air.
    Drone,
    /// The sensor held still in 24 orientations (after a 40 s still start), for
    /// `kestrel calibrate`.
    StaticPoses,
}

impl ScenarioName {
    /// Every scenario, in the order `--help` lists them.
    pub const ALL: [ScenarioName; 4] =
        [ScenarioName::Corridor, ScenarioName::Loop, ScenarioName::Drone, ScenarioName::StaticPoses];

    /// The name on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            ScenarioName::Corridor => "corridor",
            ScenarioName::Loop => "loop",
            ScenarioName::Drone => "drone",
            ScenarioName::StaticPoses => "static-poses",
        }
    }
}

impl fmt::Display for ScenarioName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A scenario name that is not one of [`ScenarioName::ALL`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown scenario `{0}` (known: corridor, loop, drone, static-poses)")]
pub struct UnknownScenario(pub String);

impl FromStr for ScenarioName {
    type Err = UnknownScenario;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ScenarioName::ALL.into_iter().find(|n| n.as_str() == s).ok_or_else(|| UnknownScenario(s.to_string()))
    }
}

/// Knobs of the scenarios' shape (`[sim.scenario]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScenarioOptions {
    /// How the walker walks (walk scenarios).
    pub walk: WalkParams,
    /// How the drone flies (`drone`).
    pub drone: DroneParams,
    /// Height of the device above the floor while walking, m.
    pub carry_height_m: f64,
    /// Still time at the start of a walk, s.
    pub initial_still_s: f64,
    /// Length of each stop, s (the LiDAR standstill detector needs a few revolutions).
    pub stop_s: f64,
    /// Stops of `corridor`, evenly spread along it (the paper's walk has 4; 0 walks it
    /// without stopping, for the scan-matching correction).
    pub corridor_stops: usize,
    /// People walking the route of `corridor`, `loop` or `drone` back and forth beside its
    /// line (`kestrel_sim::people`); none by default.
    pub people: usize,
    /// Their pace, m/s.
    pub people_speed_m_s: f64,
    /// Still time at the start of `static-poses`, s: at least `kestrel calibrate
    /// --init-static` (30 s by default).
    pub calibration_init_s: f64,
    /// Orientations held in `static-poses`.
    pub calibration_poses: usize,
    /// How long each orientation is held, s.
    pub calibration_hold_s: f64,
    /// How long each turn between orientations takes, s.
    pub calibration_turn_s: f64,
}

impl Default for ScenarioOptions {
    fn default() -> Self {
        Self {
            walk: WalkParams::default(),
            drone: DroneParams::default(),
            carry_height_m: 1.5,
            initial_still_s: 5.0,
            stop_s: 4.0,
            corridor_stops: 4,
            people: 0,
            people_speed_m_s: 1.3,
            calibration_init_s: 40.0,
            calibration_poses: 24,
            calibration_hold_s: 4.0,
            calibration_turn_s: 2.5,
        }
    }
}

impl ScenarioOptions {
    /// The first value out of range, with its key under `sim.scenario`.
    pub fn validate(&self) -> Result<(), Invalid> {
        self.walk.validate()?;
        self.drone.validate()?;
        check_range("sim.scenario.carry_height_m", self.carry_height_m, 0.3, 2.5)?;
        check_range("sim.scenario.initial_still_s", self.initial_still_s, 0.0, 600.0)?;
        check_range("sim.scenario.stop_s", self.stop_s, 0.0, 600.0)?;
        check_range("sim.scenario.corridor_stops", self.corridor_stops, 0, 100)?;
        check_range("sim.scenario.people", self.people, 0, 100)?;
        check_range("sim.scenario.people_speed_m_s", self.people_speed_m_s, 0.1, 3.0)?;
        check_range("sim.scenario.calibration_init_s", self.calibration_init_s, 0.0, 3600.0)?;
        check_range("sim.scenario.calibration_poses", self.calibration_poses, 1, 1000)?;
        check_range("sim.scenario.calibration_hold_s", self.calibration_hold_s, 0.1, 600.0)?;
        check_range("sim.scenario.calibration_turn_s", self.calibration_turn_s, 0.1, 60.0)
    }
}

/// A world and the body's motion through it.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// Which scenario.
    pub name: ScenarioName,
    /// The building.
    pub world: Arc<World>,
    /// The body's trajectory.
    pub motion: Arc<Motion>,
}

impl Scenario {
    /// A scenario with the default options.
    pub fn new(name: ScenarioName) -> Self {
        Self::with_options(name, &ScenarioOptions::default())
    }

    /// A scenario shaped by `options`.
    pub fn with_options(name: ScenarioName, o: &ScenarioOptions) -> Self {
        let people = |route: &Path, floor_z: f64| People::new(o.people, route, o.people_speed_m_s, floor_z);
        let (world, motion) = match name {
            ScenarioName::Corridor => {
                let (mut world, waypoints) = worlds::corridor(o.carry_height_m);
                let path = Path::rounded_polyline(&waypoints, 1.0);
                world.set_people(people(&path, -o.carry_height_m));
                let n = o.corridor_stops;
                let stops: Vec<Stop> = (1..=n)
                    .map(|k| Stop { at_m: path.length() * k as f64 / (n + 1) as f64, duration_s: o.stop_s })
                    .collect();
                let walk = WalkMotion::new(path, o.walk.clone(), o.initial_still_s, &stops, o.initial_still_s);
                (world, Motion::Walk(walk))
            }
            ScenarioName::Loop => {
                let (mut world, waypoints) = worlds::ring(o.carry_height_m);
                let path = Path::rounded_polyline(&waypoints, 1.0);
                world.set_people(people(&path, -o.carry_height_m));
                let spacing = 4.0;
                let count = ((path.length() - 2.0) / spacing).floor() as usize;
                let stops: Vec<Stop> =
                    (1..=count).map(|k| Stop { at_m: spacing * k as f64, duration_s: o.stop_s * 0.75 }).collect();
                let walk = WalkMotion::new(path, o.walk.clone(), o.initial_still_s, &stops, o.initial_still_s);
                (world, Motion::Walk(walk))
            }
            ScenarioName::Drone => {
                let (mut world, waypoints) = worlds::corridor(o.drone.ground_clearance_m);
                world.set_people(people(&Path::rounded_polyline(&waypoints, 1.0), -o.drone.ground_clearance_m));
                let flight = DroneMotion::new(&waypoints, o.drone.clone(), o.initial_still_s, o.initial_still_s);
                (world, Motion::Flight(flight))
            }
            ScenarioName::StaticPoses => {
                let world = worlds::room(1.0);
                let upright = UnitQuaternion::identity();
                let mut poses = vec![HeldPose { world_from_body: upright, hold_s: o.calibration_init_s }];
                poses.extend(
                    spread_orientations(o.calibration_poses)
                        .into_iter()
                        .map(|q| HeldPose { world_from_body: q, hold_s: o.calibration_hold_s }),
                );
                poses.push(HeldPose { world_from_body: upright, hold_s: o.calibration_hold_s });
                (world, Motion::Poses(PosesMotion::new(&poses, o.calibration_turn_s, 0.1)))
            }
        };
        Scenario { name, world: Arc::new(world), motion: Arc::new(motion) }
    }

    /// Length of the scenario, s.
    pub fn duration_s(&self) -> f64 {
        self.motion.duration_s()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Vector3};

    #[test]
    fn names_round_trip() {
        for n in ScenarioName::ALL {
            assert_eq!(n.as_str().parse::<ScenarioName>(), Ok(n));
        }
        assert!("hallway".parse::<ScenarioName>().is_err());
    }

    #[test]
    fn corridor_stops_four_times_and_turns_ninety_degrees() {
        let s = Scenario::new(ScenarioName::Corridor);
        // Start, four stops, end.
        assert_eq!(s.motion.still_intervals().len(), 6);
        let start = s.motion.state(0.0);
        let end = s.motion.state(s.duration_s());
        let yaw = |q: &UnitQuaternion<f64>| q.euler_angles().2;
        assert!((yaw(&end.world_from_body) - yaw(&start.world_from_body) - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        assert!(start.position_m.norm() < 1e-12);
        assert!(s.duration_s() > 50.0 && s.duration_s() < 90.0, "{}", s.duration_s());
    }

    #[test]
    fn people_walk_inside_the_building_and_rays_meet_them() {
        let o = ScenarioOptions { people: 4, ..ScenarioOptions::default() };
        for name in [ScenarioName::Corridor, ScenarioName::Loop, ScenarioName::Drone] {
            let s = Scenario::with_options(name, &o);
            assert_eq!(s.world.people().len(), 4, "{name}");
            for t in [0.0, 10.0, 30.0] {
                for p in s.world.people().positions(t) {
                    // Between the walls: a ray from the person's axis meets a wall farther
                    // than the person's own radius, in every direction.
                    let floor_z =
                        if name == ScenarioName::Drone { -o.drone.ground_clearance_m } else { -o.carry_height_m };
                    let axis = Point3::new(p.x, p.y, floor_z + crate::people::HEIGHT_M - 0.5);
                    let dirs = [Vector3::x(), -Vector3::x(), Vector3::y(), -Vector3::y()];
                    let walls: Vec<f64> = dirs
                        .iter()
                        .map(|d| s.world.cast(&axis, d, 50.0).expect("inside the building").distance_m)
                        .collect();
                    assert!(walls.iter().all(|&w| w > crate::people::RADIUS_M), "{name} at {t} s: {p:?}");
                    // Seen from 1 m away on the side with room, the person is there.
                    let k = (0..4).max_by(|&a, &b| walls[a].total_cmp(&walls[b])).expect("four");
                    let from = axis + dirs[k];
                    let hit = s.world.cast_at(&from, &-dirs[k], 5.0, t).expect("the person");
                    assert!((hit.distance_m - (1.0 - crate::people::RADIUS_M)).abs() < 1e-6, "{name} at {t} s");
                }
            }
        }
        assert!(Scenario::new(ScenarioName::Corridor).world.people().is_empty());
    }

    #[test]
    fn the_corridor_can_be_walked_without_stopping_or_with_any_number_of_stops() {
        let path_end = |stops: usize| {
            let o = ScenarioOptions { corridor_stops: stops, ..ScenarioOptions::default() };
            let s = Scenario::with_options(ScenarioName::Corridor, &o);
            // Start and end are still too.
            assert_eq!(s.motion.still_intervals().len(), stops + 2, "{stops} stops");
            (s.motion.state(s.duration_s()).position_m, s.duration_s())
        };
        let (end4, t4) = path_end(4);
        let (end0, t0) = path_end(0);
        let (end7, t7) = path_end(7);
        assert!((end0 - end4).norm() < 1e-9 && (end7 - end4).norm() < 1e-9, "the same corridor");
        assert!(t0 < t4 && t4 < t7);
    }

    #[test]
    fn loop_ends_where_it_started() {
        let s = Scenario::new(ScenarioName::Loop);
        let (a, b) = (s.motion.state(0.0), s.motion.state(s.duration_s()));
        assert!((a.position_m - b.position_m).norm() < 1e-9);
        assert!(a.world_from_body.angle_to(&b.world_from_body) < 1e-9);
        assert!(s.motion.still_intervals().len() >= 10);
    }

    #[test]
    fn static_poses_start_still_long_enough_for_calibrate() {
        let s = Scenario::new(ScenarioName::StaticPoses);
        let stills = s.motion.still_intervals();
        assert!(stills[0][1] - stills[0][0] >= 30.0);
        assert!(stills.len() >= 21);
    }
}
