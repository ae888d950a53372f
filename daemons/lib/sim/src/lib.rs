//! Ground truth for kestrel: a simulated 3D building, a person walking through it with the
//! device on a backpack, a multirotor flying through it (or the device held still in many
//! orientations for calibration), and models of the IMU (Phidgets 1044) and the 2D LiDAR
//! (YDLIDAR X2, or LDROBOT LD06) that are physically consistent with that motion.
//!
//! - [`Scenario`]: a [`World`] and a [`Motion`]; `corridor` (the paper's experiment),
//!   `loop` (closed walk), `drone` (a multirotor flying the corridor) and `static-poses`
//!   (for `kestrel calibrate`).
//! - [`Simulation`]: a scenario with a simulated IMU device (`--device`, its systematic
//!   errors) and a noise seed (`--seed`); its [`ImuStream`] and [`LidarStream`] give the
//!   samples a driver would publish ([`kestrel_types::ImuSample`], [`kestrel_types::LidarScan`]),
//!   one at a time, allocation-free, for offline runs and for live ones ([`live`]).
//! - [`output`]: the files of `kestrel sim`: the recording, the true trajectory, the true
//!   cloud and the true calibration (written with `kestrel-method`'s [`Calibration`] type, so
//!   the format cannot drift from what `kestrel calibrate` writes).
//!
//! Physical consistency: the trajectory is built from closed-form functions of time whose
//! derivatives are exact ([`jet`]), the accelerometer reads `Rᵀ (a − g)` and the gyro the
//! body rate, and the IMU's systematic errors are the exact inverse of the calibration model
//! `a = T_a K_a (raw − b_a)`. Deterministic: the same scenario, seed and device give the same
//! bytes (seeded ChaCha streams, no hash-map order, no wall clock).
//!
//! - [`SimSettings`]: the `[sim]` configuration section (every model and scenario knob).
//!
//! Not for: estimation, evaluation (`kestrel-eval`), or the bus (the daemons publish what
//! the streams give them).
//!
//! [`Calibration`]: kestrel_method::Calibration
//!
//! ## Adding a scenario
//! A variant of [`ScenarioName`] with its world and motion in `scenario` (a path with stops
//! for [`walk`], waypoints for [`drone`], orientations for [`poses`]), its truth written by `output`; a test in
//! `tests/model` that the sensors it makes are consistent with its motion. Everything is
//! seeded: the same scenario and seed must give the same bytes.

pub mod body;
pub mod config;
pub mod drone;
pub mod geometry;
pub mod imu;
pub mod jet;
pub mod lidar;
pub mod live;
pub mod looping;
pub mod motion;
pub mod output;
pub mod path;
pub mod people;
pub mod poses;
pub mod rangefinder;
mod rng;
pub mod scenario;
pub mod simulation;
pub mod walk;
pub mod world;
pub mod worlds;

pub use body::BodyState;
pub use config::SimSettings;
pub use imu::{DeviceErrorParams, ImuDevice, ImuParams, ImuStream, STANDARD_GRAVITY_M_S2};
pub use lidar::{LidarParams, LidarStream};
pub use motion::Motion;
pub use rangefinder::{RangeStream, RangefinderParams};
pub use scenario::{Scenario, ScenarioName, ScenarioOptions};
pub use simulation::{DEFAULT_BASE_STAMP_NS, SimConfig, SimEvent, Simulation};
pub use world::World;
