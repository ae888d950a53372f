//! The method against real data (../shared/data) and against synthetic data with a known
//! answer. One test target, so the crate links once.

mod data;
mod sink;

mod calibration_real;
mod calibration_synthetic;
mod estimator_pipeline;
mod foot_walks;
mod imu_gaps;
mod noise_synthetic;
mod scan_standstill;
mod valenti_ros;
