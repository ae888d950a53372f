//! Drift removal on real foot-mounted IMUs with the estimator's defaults (IMU standstills):
//! the foot stands still at every step, the IMU detector finds those stances and the
//! integrator removes the velocity drift of each stride. Four walks of three sensors, none of
//! them used alone to choose the defaults (docs/imu-standstill.md says which were):
//! - x-io NGIMU, 400 Hz, a 24 m walk back to its start; x-io's own reference ends 0.082 m off;
//! - OpenShoe, 820 Hz, an ~85 m figure-eight back to its start;
//! - MicroStrain 3DM-GX5, 200 Hz, walks 31 (up-and-back laps) and 34 (out and back at
//!   changing speed) with ruler-measured footprints; the authors' INS misses them by 0.31 and
//!   0.33 m on average after a 2D rigid alignment.
//!
//! The bounds are today's figures with a margin, so a change that loses stances or accuracy
//! fails; where kestrel is not yet as good as the reference the test says so in its output.

use kestrel_method::estimator::{DEFAULT_SCAN_QUEUE, Input, replay};
use kestrel_method::standstill::StandstillMode;
use kestrel_method::{Calibration, Estimator, EstimatorConfig};
use kestrel_types::{ImuSample, LidarScan, MotionEventKind, Pose};
use nalgebra::{Matrix2, Vector2, Vector3};

use crate::data;
use crate::sink::Collect;

const G: f64 = 9.80665;

/// An IMU CSV as kestrel samples; `deg_g`: gyro in deg/s and accelerometer in g (x-io).
fn samples(rel: &str, deg_g: bool) -> Vec<ImuSample> {
    let (w, a) = if deg_g { (1f64.to_radians(), G) } else { (1.0, 1.0) };
    data::numeric_rows(rel)
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let gyro = [r[1] * w, r[2] * w, r[3] * w];
            let accel = [r[4] * a, r[5] * a, r[6] * a];
            ImuSample::new((r[0] * 1e9).round() as u64, i as u64, gyro, accel)
        })
        .collect()
}

/// The x-io walk (deg/s and g in the file).
pub fn xio_walk() -> Vec<ImuSample> {
    samples("xio_gait_short/short_walk.csv", true)
}

pub struct Outcome {
    pub corrected_end_m: f64,
    pub raw_end_m: f64,
    pub path_m: f64,
    pub corrected: Vec<Pose>,
    pub raw: Vec<Pose>,
    /// Standstills as (stopped, started) event times, ns; the last may still be open
    /// (`u64::MAX`).
    pub stances: Vec<(u64, u64)>,
}

pub fn run(samples: Vec<ImuSample>, config: EstimatorConfig) -> Outcome {
    let estimator = Estimator::new(config, &Calibration::identity()).expect("valid config");
    let mut input = Input::new(estimator, DEFAULT_SCAN_QUEUE);
    let mut sink = Collect::default();
    let mut raw = Vec::new();
    let Ok(()) = replay(
        &mut input,
        samples,
        std::iter::empty::<Box<LidarScan>>(),
        std::iter::empty(),
        &mut sink,
        |_, r| raw.push(*r),
        |e| panic!("{e}"),
    );
    let p = |pose: &Pose| Vector3::from(pose.position_m);
    let start = p(&sink.corrected[0]);
    let corrected_end_m = (p(sink.corrected.last().expect("poses")) - start).norm();
    let raw_end_m = (p(raw.last().expect("poses")) - p(&raw[0])).norm();
    let path_m = sink.corrected.windows(2).map(|w| (p(&w[1]) - p(&w[0])).norm()).sum();
    let mut stances = Vec::new();
    for e in &sink.events {
        match e.event_kind() {
            Some(MotionEventKind::StandstillBegan) => stances.push((e.event_time_ns, u64::MAX)),
            Some(MotionEventKind::StandstillEnded) => {
                if let Some(last) = stances.last_mut() {
                    last.1 = e.event_time_ns;
                }
            }
            _ => {}
        }
    }
    Outcome { corrected_end_m, raw_end_m, path_m, corrected: sink.corrected, raw, stances }
}

pub fn imu_config() -> EstimatorConfig {
    let mut c = EstimatorConfig::default();
    c.standstill.mode = StandstillMode::Imu;
    c
}

/// The mean distance of the trajectory's positions at the footprints' times from the
/// measured footprints after the 2D rigid alignment (rotation and translation, Kabsch) that
/// minimises it, as the dataset's authors evaluate; and how many footprints end within
/// 0.15 s of a standstill's end or lie inside one.
fn footprints(o: &Outcome, rel: &str) -> (f64, usize, usize) {
    let rows = data::numeric_rows(rel);
    let (mut est, mut truth) = (Vec::new(), Vec::new());
    let mut found = 0;
    for r in &rows {
        let t_ns = (r[1] * 1e9).round() as u64;
        let i = o.corrected.partition_point(|p| p.stamp_ns < t_ns).min(o.corrected.len() - 1);
        est.push(Vector2::new(o.corrected[i].position_m[0], o.corrected[i].position_m[1]));
        truth.push(Vector2::new(r[2], r[3]));
        let near = |s: &(u64, u64)| s.0 <= t_ns + 150_000_000 && s.1.saturating_add(150_000_000) >= t_ns;
        found += usize::from(o.stances.iter().any(near));
    }
    let n = est.len() as f64;
    let (me, mt) = (est.iter().sum::<Vector2<f64>>() / n, truth.iter().sum::<Vector2<f64>>() / n);
    let h: Matrix2<f64> = est.iter().zip(&truth).map(|(e, t)| (e - me) * (t - mt).transpose()).sum();
    let svd = h.svd(true, true);
    let (u, v) = (svd.u.expect("u"), svd.v_t.expect("v").transpose());
    let d = (v * u.transpose()).determinant().signum();
    let r = v * Matrix2::new(1.0, 0.0, 0.0, d) * u.transpose();
    let mean = est.iter().zip(&truth).map(|(e, t)| (r * (e - me) + mt - t).norm()).sum::<f64>() / n;
    (mean, found, rows.len())
}

#[test]
fn xio_walk_ends_near_its_start() {
    let o = run(xio_walk(), imu_config());
    eprintln!(
        "x-io short walk: corrected end {:.3} m from start (x-io's reference 0.082 m), raw {:.1} m, path {:.1} m, {} standstills",
        o.corrected_end_m,
        o.raw_end_m,
        o.path_m,
        o.stances.len()
    );
    // Every distinct IMU sample once in the corrected trajectory, in order.
    assert_eq!(o.corrected.len(), o.raw.len());
    assert!(o.corrected.windows(2).all(|w| w[1].stamp_ns > w[0].stamp_ns));
    assert!(o.stances.len() > 20, "a stance at nearly every step: {}", o.stances.len());
    assert!((18.0..30.0).contains(&o.path_m), "about 24 m walked: {:.1}", o.path_m);
    assert!(o.corrected_end_m < 0.15, "end {:.3} m from start", o.corrected_end_m);
    assert!(o.raw_end_m > 5.0, "without drift removal far off: {:.1} m", o.raw_end_m);
}

#[test]
fn openshoe_figure_eight_closes() {
    let o = run(samples("openshoe_figure8/figure8_left_foot.csv", false), imu_config());
    eprintln!(
        "OpenShoe figure-eight: corrected end {:.3} m from start, raw {:.1} m, path {:.1} m, {} standstills",
        o.corrected_end_m,
        o.raw_end_m,
        o.path_m,
        o.stances.len()
    );
    assert!((75.0..95.0).contains(&o.path_m), "about 85 m walked: {:.1}", o.path_m);
    assert!(o.stances.len() > 50, "a stance at nearly every step: {}", o.stances.len());
    assert!(o.corrected_end_m < 0.6, "end {:.3} m from start", o.corrected_end_m);
}

#[test]
fn gx5_walks_meet_their_footprints() {
    for (walk, reference_m) in [("31", 0.31), ("34", 0.33)] {
        let o = run(samples(&format!("gx5_foot_gcp/walk_{walk}.csv"), false), imu_config());
        let (mean, found, n) = footprints(&o, &format!("gx5_foot_gcp/walk_{walk}_footprints.csv"));
        eprintln!(
            "GX5 walk {walk}: mean footprint error {mean:.3} m (the authors' INS {reference_m} m), {found} of {n} footprints at a standstill, {} standstills, path {:.1} m",
            o.stances.len(),
            o.path_m
        );
        assert!(found * 10 >= n * 9, "walk {walk}: stances missed: {found} of {n} footprints");
        assert!(mean < reference_m, "walk {walk}: {mean:.3} m");
    }
}
