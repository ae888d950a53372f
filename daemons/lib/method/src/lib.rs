//! The method of kestrel (Kaltenthaler et al. 2021, sections 4–6, and what goes beyond it)
//! as pure code: no files, no shared memory, no clocks, no threads.
//!
//! - [`calibration`]: Tedaldi et al. 2014 / imu_tk IMU calibration, and the [`Calibration`]
//!   that turns raw IMU readings into calibrated ones (TOML in, TOML out as strings).
//! - [`noise`]: the IMU's noise model from a static recording (overlapping Allan deviation,
//!   white noise, bias instability, random walk), the calibration's `[noise]` section.
//! - [`filter`]: the Valenti et al. 2015 complementary orientation filter, numerically the
//!   ROS `imu_complementary_filter`.
//! - [`standstill`]: when the device is at rest, from LiDAR scans (eq. 8–9), from the IMU, or
//!   from both; and the IMU's sharper dating of the stops and starts the LiDAR decides.
//! - [`integrator`]: gravity-free double integration with retroactive drift removal at each
//!   standstill (eq. 10–15), keeping the raw and the corrected trajectory.
//! - [`floor`]: the floor under a tilted scan plane, found over the recent revolutions, as
//!   the scan-matching filter's measurement of height.
//! - [`horizontal`]: horizontal surfaces cut by a tilted scan plane, which scan matching
//!   leaves out (their cut moves with the body).
//! - [`rangefinder`]: a downward rangefinder's distances as the same filter's measurement of
//!   height (a drone's altitude, which a horizontal scan cannot see).
//! - [`projection`]: scan points into the world at each point's own time (eq. 16–17).
//! - [`estimator`]: the one streaming [`Estimator`] that the live daemon and the offline
//!   `kestrel process` both run, so their outputs are identical.
//!
//! What this crate is not for: reading files or devices, talking to the bus, timing. Those
//! live at the edges (daemons, the CLI) and hand this crate typed values.
//!
//! ## Adding a configuration key
//! A field in the stage's config struct (`FilterConfig`, `LidarStandstillConfig`, …) with its
//! default and its range in the struct's `kestrel_config::Validate`, which
//! [`EstimatorConfig`] calls with the section's name; the same key in `config/estimator.toml`;
//! and, where `kestrel process` should offer it, a flag in the CLI's `process` module. The
//! estimator daemon and `kestrel process` read the same `[estimator]` table.

// `!(x > 0.0)` is meant: it also rejects NaN, which `x <= 0.0` would let through.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// Index loops over x, y, z read like the equations they implement.
#![allow(clippy::needless_range_loop)]

pub mod calibration;
pub mod eskf;
pub mod estimator;
pub mod filter;
pub mod floor;
pub mod horizontal;
pub mod integrator;
pub mod noise;
pub mod projection;
pub mod rangefinder;
pub mod scan_match;
pub mod standstill;

pub use calibration::Calibration;
pub use estimator::{Estimator, EstimatorConfig, EstimatorError, EstimatorSink, Input, PushError};
