//! The whole estimator on real scans (and a synthetic IMU on the same clock) in LiDAR mode:
//! standstills where the scans are at rest, every IMU sample once in the corrected
//! trajectory, and every scan's points in the world.

use kestrel_method::estimator::{DEFAULT_SCAN_QUEUE, Input, replay};
use kestrel_method::{Calibration, Estimator, EstimatorConfig};
use kestrel_types::MotionEventKind;

use crate::data::lidar_scenario;
use crate::sink::Collect;

#[test]
fn lidar_mode_corrects_between_real_standstills_and_places_every_scan() {
    let (imu, scans) = lidar_scenario();
    let total_returns: usize = scans.iter().map(|s| s.returns().count()).sum();
    let n_imu = imu.len();
    let stop_ns = scans[332].stamp_ns + scans[332].duration_ns;
    let moved_from_ns = scans[31].stamp_ns;
    let estimator = Estimator::new(EstimatorConfig::default(), &Calibration::identity()).expect("defaults are valid");
    let mut input = Input::new(estimator, DEFAULT_SCAN_QUEUE);
    let mut sink = Collect::default();
    let mut live = Vec::new();
    let Ok(()) =
        replay(&mut input, imu, scans.iter(), std::iter::empty(), &mut sink, |l, _| live.push(*l), |e| panic!("{e}"));

    let kinds: Vec<_> = sink.events.iter().map(|e| (e.event_kind(), e.event_time_ns)).collect();
    assert_eq!(sink.events.len(), 3, "{kinds:?}");
    assert_eq!(sink.events[0].event_kind(), Some(MotionEventKind::StandstillBegan));
    assert_eq!(sink.events[1].event_kind(), Some(MotionEventKind::StandstillEnded));
    assert_eq!(sink.events[2].event_kind(), Some(MotionEventKind::StandstillBegan));
    // The IMU dates both transitions (standstill.timing): the synthetic IMU starts swaying
    // at `moved_from_ns` (its acceleration passes the 0.06 m/s² departure limit 77 ms
    // later) and stops at the end of scan 333, a revolution after the scans stopped changing.
    let end = &sink.events[1];
    assert!(end.event_time_ns >= moved_from_ns && end.event_time_ns < moved_from_ns + 100_000_000, "{kinds:?}");
    let stop = &sink.events[2];
    let imu_stop_ns = scans[333].stamp_ns + scans[333].duration_ns;
    assert!(stop.event_time_ns.abs_diff(stop_ns) < 300_000_000, "stopped at {} vs {}", stop.event_time_ns, stop_ns);
    assert!(
        stop.event_time_ns.abs_diff(imu_stop_ns) < 10_000_000,
        "IMU stopped at {imu_stop_ns}, dated {}",
        stop.event_time_ns
    );
    assert!(stop.stamp_ns > stop.event_time_ns + 800_000_000, "decided a window later");
    assert!(stop.phase_samples > 10_000, "k = {}", stop.phase_samples);

    // Corrected: every sample once, in order, at rest at the stop.
    assert_eq!(sink.corrected.len(), n_imu);
    assert!(sink.corrected.windows(2).all(|w| w[1].stamp_ns > w[0].stamp_ns));
    let at_stop = sink.corrected.iter().find(|p| p.stamp_ns >= stop.event_time_ns).expect("stop pose");
    assert!(at_stop.velocity_m_s.iter().all(|v| *v == 0.0));
    assert_eq!(live.len(), n_imu);

    // Every return placed once, in scan order.
    assert_eq!(sink.points.len(), total_returns);
    assert!(sink.chunks.windows(2).all(|w| w[1].seq == w[0].seq + 1));
    assert_eq!(input.estimator().stats().dropped_points, 0);
    assert_eq!(input.estimator().stats().dropped_scans, 0);
}

#[test]
fn both_mode_stops_only_where_the_lidar_agrees() {
    // The synthetic IMU's gentle sway (0.5 m/s², period 4 s) looks still to the IMU detector
    // throughout; in `both` mode the scans veto the standstill while they change.
    let (imu, scans) = lidar_scenario();
    let mut config = EstimatorConfig::default();
    config.standstill.mode = kestrel_method::standstill::StandstillMode::Both;
    let estimator = Estimator::new(config, &Calibration::identity()).expect("valid");
    let mut input = Input::new(estimator, DEFAULT_SCAN_QUEUE);
    let mut sink = Collect::default();
    let Ok(()) = replay(&mut input, imu, scans.iter(), std::iter::empty(), &mut sink, |_, _| {}, |e| panic!("{e}"));
    let kinds: Vec<_> = sink.events.iter().filter_map(|e| e.event_kind()).collect();
    assert_eq!(
        kinds,
        [MotionEventKind::StandstillBegan, MotionEventKind::StandstillEnded, MotionEventKind::StandstillBegan]
    );
    assert!(sink.events.iter().all(|e| e.source == kestrel_types::StandstillSource::Both as u32));
    let moved = sink.events[1].event_time_ns;
    assert!(moved.abs_diff(scans[31].stamp_ns) < 500_000_000);
}
