//! A gap in the IMU's time (an unplugged or restarted sensor) is not integrated at the last
//! velocity: the pose does not jump across it, it is counted, and the poses after it say
//! `degraded` until the next standstill.

use kestrel_method::standstill::{ImuTest, StandstillMode};
use kestrel_method::{Calibration, Estimator, EstimatorConfig};
use kestrel_types::{ImuSample, MotionState, Pose};

use crate::sink::Collect;

const G: f64 = 9.80665;

/// A noiseless IMU at `rate_hz`, level and not turning: still 3 s, 1 m/s² forward for 1 s,
/// 1 m/s for 3 s, −1 m/s² for 1 s, still 3 s; while it moves it also sways sideways at 4 Hz
/// (2 m/s², so the IMU can tell motion from rest; whole periods, so it ends where a straight
/// walk would). Samples stamped in `hole_s` are left out.
fn walk(rate_hz: f64, hole_s: std::ops::Range<f64>) -> Vec<ImuSample> {
    let n = (11.0 * rate_hz) as u64;
    (0..n)
        .map(|k| (k, k as f64 / rate_hz))
        .filter(|(_, t)| !hole_s.contains(t))
        .map(|(k, t)| {
            let ax = if (3.0..4.0).contains(&t) {
                1.0
            } else if (7.0..8.0).contains(&t) {
                -1.0
            } else {
                0.0
            };
            let ay = if (3.0..8.0).contains(&t) { 2.0 * (8.0 * std::f64::consts::PI * (t - 3.0)).cos() } else { 0.0 };
            ImuSample::new(1_000_000_000 + (t * 1e9).round() as u64, k, [0.0; 3], [ax, ay, G])
        })
        .collect()
}

fn run(samples: &[ImuSample]) -> (Vec<Pose>, Estimator) {
    let mut config = EstimatorConfig { gravity_m_s2: G, ..EstimatorConfig::default() };
    config.standstill.mode = StandstillMode::Imu;
    config.standstill.imu.test = ImuTest::Variance;
    let mut estimator = Estimator::new(config, &Calibration::identity()).expect("valid");
    let mut sink = Collect::default();
    let live = samples.iter().map(|s| estimator.push_imu(s, &mut sink).expect("accepted")).collect();
    (live, estimator)
}

#[test]
fn a_hole_in_the_imu_data_is_not_extrapolated_and_flags_the_pose_until_the_next_standstill() {
    // Half a second missing at 1 m/s, as when kestrel-imu was killed (0.52 s).
    let samples = walk(200.0, 5.0..5.5);
    let (live, estimator) = run(&samples);
    let after = samples.iter().position(|s| s.stamp_ns >= 1_000_000_000 + 5_500_000_000).expect("after the hole");
    let (before, first) = (&live[after - 1], &live[after]);
    let step = (0..3).map(|i| (first.position_m[i] - before.position_m[i]).powi(2)).sum::<f64>().sqrt();
    // One 5 ms interval at 1 m/s, not 0.5 s of it.
    assert!(step < 0.02, "the pose moved {step} m across the hole");
    assert_eq!(before.state(), Some(MotionState::Moving));
    assert_eq!(first.state(), Some(MotionState::Degraded));
    let stats = estimator.stats();
    assert_eq!(stats.imu_gaps, 1);
    assert!(stats.longest_imu_gap_ns.abs_diff(505_000_000) < 1_000_000, "{}", stats.longest_imu_gap_ns);
    // Degraded through the rest of the motion, and no more once the device stands still.
    let stop = live.iter().rposition(|p| p.state() != Some(MotionState::Standstill)).expect("moves");
    assert!(live[after..=stop].iter().all(|p| p.state() == Some(MotionState::Degraded)));
    assert_eq!(live.last().and_then(Pose::state), Some(MotionState::Standstill));

    // The same walk without the hole: no gap, never degraded, and it ends 4 m ahead (the
    // holed walk ends 0.5 m short of that: the half second it did not see).
    let (whole, estimator) = run(&walk(200.0, 0.0..0.0));
    assert_eq!(estimator.stats().imu_gaps, 0);
    assert!(whole.iter().all(|p| p.state() != Some(MotionState::Degraded)));
    let end = whole.last().expect("poses").position_m[0];
    assert!((end - 4.0).abs() < 0.05, "ends at x = {end}");
    let holed_end = live.last().expect("poses").position_m[0];
    assert!((end - holed_end - 0.5).abs() < 0.05, "{end} against {holed_end}");
}

#[test]
fn a_slow_imu_is_not_a_string_of_gaps() {
    // Telemetry-rate IMUs (a flight controller's RAW_IMU at 2–10 Hz) step by more than 50 ms
    // every sample: each step is its rate's, not a gap.
    for rate_hz in [2.0, 10.0] {
        let (_, estimator) = run(&walk(rate_hz, 0.0..0.0));
        assert_eq!(estimator.stats().imu_gaps, 0, "{rate_hz} Hz");
    }
}

#[test]
fn a_restarted_estimator_goes_on_from_its_checkpoint_not_from_the_origin() {
    use kestrel_method::estimator::Checkpoint;
    // The first estimator stops (is killed) at 5.0 s, mid-walk at 1 m/s; the next one starts
    // on the samples from 5.5 s.
    let samples = walk(200.0, 5.0..5.5);
    let split = samples.iter().position(|s| s.stamp_ns >= 1_000_000_000 + 5_000_000_000).expect("split");
    let (before, first) = run(&samples[..split]);
    let checkpoint: Checkpoint = first.checkpoint().expect("a checkpoint after the first standstill");
    // It survives its text form (what the daemon writes), to the last few bits.
    let text = serde_json::to_string(&checkpoint).expect("JSON");
    let back: Checkpoint = serde_json::from_str(&text).expect("JSON");
    assert_eq!((back.stamp_ns, back.correction_epoch), (checkpoint.stamp_ns, checkpoint.correction_epoch));
    let near = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-12 * x.abs().max(1.0));
    assert!(near(&back.position_m, &checkpoint.position_m) && near(&back.velocity_m_s, &checkpoint.velocity_m_s));
    assert!(near(&back.world_from_body, &checkpoint.world_from_body), "{text}");

    let mut config = EstimatorConfig { gravity_m_s2: G, ..EstimatorConfig::default() };
    config.standstill.mode = StandstillMode::Imu;
    config.standstill.imu.test = ImuTest::Variance;
    let mut second = Estimator::new(config, &Calibration::identity()).expect("valid");
    assert!(second.resume(&checkpoint));
    let mut sink = Collect::default();
    let after: Vec<Pose> = samples[split..].iter().map(|s| second.push_imu(s, &mut sink).expect("accepted")).collect();

    let last = before.last().expect("poses");
    let step = (0..3).map(|i| (after[0].position_m[i] - last.position_m[i]).powi(2)).sum::<f64>().sqrt();
    assert!(step < 0.02, "the pose moved {step} m across the restart");
    assert_eq!(after[0].state(), Some(MotionState::Degraded));
    assert_eq!(after[0].correction_epoch, last.correction_epoch);
    assert!(second.stats().resumed && second.stats().imu_gaps == 1);
    // It ends where one estimator that saw the same hole ends.
    let (one, _) = run(&samples);
    let (a, b) = (after.last().expect("poses").position_m, one.last().expect("poses").position_m);
    let apart = (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt();
    assert!(apart < 0.05, "resumed {a:?}, uninterrupted {b:?}");
    assert_eq!(after.last().and_then(Pose::state), Some(MotionState::Standstill));

    // A checkpoint is taken only by a fresh estimator, and only a sane one.
    assert!(!second.resume(&checkpoint), "samples were pushed already");
    let mut third = Estimator::new(EstimatorConfig::default(), &Calibration::identity()).expect("valid");
    assert!(!third.resume(&Checkpoint { position_m: [f64::NAN, 0.0, 0.0], ..checkpoint }));
    assert!(!third.resume(&Checkpoint { world_from_body: [2.0, 0.0, 0.0, 0.0], ..checkpoint }));
    // Before the first standstill there is nothing worth resuming.
    let (_, early) = run(&samples[..10]);
    assert_eq!(early.checkpoint(), None);
}

#[test]
fn a_restarted_estimator_with_scan_matching_goes_on_from_its_kalman_filter_s_state() {
    use kestrel_method::estimator::{Checkpoint, Correction};
    let config = || {
        let mut config =
            EstimatorConfig { gravity_m_s2: G, correction: Correction::ScanMatching, ..EstimatorConfig::default() };
        config.standstill.mode = StandstillMode::Imu;
        config.standstill.imu.test = ImuTest::Variance;
        config
    };
    let run_matching = |samples: &[ImuSample]| {
        let mut estimator = Estimator::new(config(), &Calibration::identity()).expect("valid");
        let mut sink = Collect::default();
        let live: Vec<Pose> = samples.iter().map(|s| estimator.push_imu(s, &mut sink).expect("accepted")).collect();
        (live, estimator)
    };
    let samples = walk(200.0, 5.0..5.5);
    let split = samples.iter().position(|s| s.stamp_ns >= 1_000_000_000 + 5_000_000_000).expect("split");
    let (before, first) = run_matching(&samples[..split]);
    let checkpoint: Checkpoint = first.checkpoint().expect("a checkpoint after the still start");
    let last = before.last().expect("poses");
    // The checkpoint is the Kalman filter's state: where the live pose was, walking.
    assert_eq!(checkpoint.position_m, last.position_m);
    assert!(checkpoint.velocity_m_s[0] > 0.5, "{checkpoint:?}");
    // An older checkpoint file (no accel_bias_m_s2) still reads.
    let mut text: serde_json::Value = serde_json::to_value(checkpoint).expect("JSON");
    text.as_object_mut().expect("object").remove("accel_bias_m_s2");
    let old: Checkpoint = serde_json::from_value(text).expect("an older checkpoint");
    assert_eq!(old.accel_bias_m_s2, [0.0; 3]);

    let mut second = Estimator::new(config(), &Calibration::identity()).expect("valid");
    assert!(second.resume(&checkpoint));
    let mut sink = Collect::default();
    let after: Vec<Pose> = samples[split..].iter().map(|s| second.push_imu(s, &mut sink).expect("accepted")).collect();
    let step = (0..3).map(|i| (after[0].position_m[i] - last.position_m[i]).powi(2)).sum::<f64>().sqrt();
    assert!(step < 0.02, "the pose moved {step} m across the restart");
    assert_eq!(after[0].state(), Some(MotionState::Degraded));
    assert_eq!(after[0].correction_epoch, last.correction_epoch);
    assert!(second.stats().resumed);
    // It ends where one estimator that saw the same hole ends, not 5 m behind at the origin's
    // side of the walk.
    let (one, _) = run_matching(&samples);
    let (a, b) = (after.last().expect("poses").position_m, one.last().expect("poses").position_m);
    let apart = (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt();
    assert!(apart < 0.05, "resumed {a:?}, uninterrupted {b:?}");
    assert!(b[0] > 3.0, "the uninterrupted walk ends at {b:?}");
}
