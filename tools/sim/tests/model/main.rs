//! Tests of the simulator against physics and geometry: the IMU is consistent with the
//! trajectory it follows, the LiDAR measures the world it is in, and runs are reproducible.

mod calibration;
mod determinism;
mod imu;
mod lidar;
