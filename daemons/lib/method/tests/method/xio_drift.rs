//! Drift removal on a real foot-mounted IMU (x-io NGIMU, 400 Hz, a 24 m walk that ends where
//! it started). The foot stands still at every step; the IMU standstill detector finds those
//! stances and the integrator removes the velocity drift of each stride. x-io's own
//! reference reaches 0.082 m.

use kestrel_method::estimator::{DEFAULT_SCAN_QUEUE, Input, replay};
use kestrel_method::standstill::StandstillMode;
use kestrel_method::{Calibration, Estimator, EstimatorConfig, EstimatorSink};
use kestrel_types::{ImuSample, LidarScan, MotionEvent, Pose};
use nalgebra::Vector3;

use crate::data;

const G: f64 = 9.80665;

/// The walk as kestrel samples: deg/s → rad/s, g → m/s².
pub fn walk() -> Vec<ImuSample> {
    data::numeric_rows("xio_gait_short/short_walk.csv")
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let gyro = [r[1].to_radians(), r[2].to_radians(), r[3].to_radians()];
            let accel = [r[4] * G, r[5] * G, r[6] * G];
            ImuSample::new((r[0] * 1e9).round() as u64, i as u64, gyro, accel)
        })
        .collect()
}

#[derive(Default)]
struct Collect {
    corrected: Vec<Pose>,
    events: Vec<MotionEvent>,
}

impl EstimatorSink for Collect {
    type Error = std::convert::Infallible;
    fn motion(&mut self, event: &MotionEvent) -> Result<(), Self::Error> {
        self.events.push(*event);
        Ok(())
    }
    fn corrected(&mut self, poses: &[Pose]) -> Result<(), Self::Error> {
        self.corrected.extend_from_slice(poses);
        Ok(())
    }
}

pub struct Outcome {
    pub corrected_end_m: f64,
    pub raw_end_m: f64,
    pub path_m: f64,
    pub standstills: usize,
    pub corrected: Vec<Pose>,
    pub raw: Vec<Pose>,
}

pub fn run(config: EstimatorConfig) -> Outcome {
    let samples = walk();
    let estimator = Estimator::new(config, &Calibration::identity()).expect("valid config");
    let mut input = Input::new(estimator, DEFAULT_SCAN_QUEUE);
    let mut sink = Collect::default();
    let mut raw = Vec::new();
    let Ok(()) = replay(
        &mut input,
        samples,
        std::iter::empty::<Box<LidarScan>>(),
        &mut sink,
        |_, r| raw.push(*r),
        |e| panic!("{e}"),
    );
    let p = |pose: &Pose| Vector3::from(pose.position_m);
    let start = p(&sink.corrected[0]);
    let corrected_end_m = (p(sink.corrected.last().expect("poses")) - start).norm();
    let raw_end_m = (p(raw.last().expect("poses")) - p(&raw[0])).norm();
    let path_m = sink.corrected.windows(2).map(|w| (p(&w[1]) - p(&w[0])).norm()).sum();
    let standstills = sink.events.iter().filter(|e| e.kind == 1).count();
    Outcome { corrected_end_m, raw_end_m, path_m, standstills, corrected: sink.corrected, raw }
}

pub fn imu_config() -> EstimatorConfig {
    let mut c = EstimatorConfig::default();
    c.standstill.mode = StandstillMode::Imu;
    c
}

#[test]
fn foot_mounted_walk_ends_near_its_start_with_drift_removal() {
    let o = run(imu_config());
    eprintln!(
        "xio short walk: corrected end {:.3} m from start, raw (no drift removal) {:.1} m, path {:.1} m, {} standstills",
        o.corrected_end_m, o.raw_end_m, o.path_m, o.standstills
    );
    // Every distinct IMU sample once in the corrected trajectory, in order.
    assert_eq!(o.corrected.len(), o.raw.len());
    assert!(o.corrected.windows(2).all(|w| w[1].stamp_ns > w[0].stamp_ns));
    assert!(o.standstills > 20, "a stance at nearly every step: {}", o.standstills);
    assert!((18.0..30.0).contains(&o.path_m), "about 24 m walked: {:.1}", o.path_m);
    assert!(o.corrected_end_m < 0.15, "end {:.3} m from start", o.corrected_end_m);
    assert!(o.raw_end_m > 5.0, "without drift removal far off: {:.1} m", o.raw_end_m);
}
