//! Tests of the simulator against physics and geometry: the IMU is consistent with the
//! trajectory it follows, the LiDAR measures the world it is in, and runs are reproducible.
//! And of the estimator against the simulator's truth.

mod calibration;
mod determinism;
mod estimator;
mod imu;
mod lidar;
