//! The two hot paths on real data: one IMU sample through the estimator (calibration,
//! Valenti filter, standstill detector, integration, with the standstill corrections the
//! foot-mounted walk causes), and one LiDAR revolution (eq. 8–9 detector plus projecting
//! every return with a pose interpolated at its own time). And what a standstill
//! transition costs once: filtering and integrating the held samples again.
//!
//! `CARGO_TARGET_DIR=... cargo bench -p kestrel-method`

// criterion_group! and criterion_main! generate undocumented public functions.
#![allow(missing_docs)]

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use kestrel_method::filter::{FilterConfig, ValentiFilter};
use kestrel_method::integrator::{Integrator, IntegratorConfig, TrajectorySample};
use kestrel_method::projection::{ProjectionConfig, interpolate, point_in_lidar, point_in_world};
use kestrel_method::standstill::{LidarStandstill, LidarStandstillConfig, StandstillMode};
use kestrel_method::{Calibration, Estimator, EstimatorConfig};
use kestrel_types::{ImuSample, LidarScan};
use nalgebra::{UnitQuaternion, Vector3};

fn data(rel: &str) -> String {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../../shared/data").join(rel);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn numbers(line: &str) -> Option<Vec<f64>> {
    line.split(',').map(|v| v.trim().parse().ok()).collect()
}

fn walk() -> Vec<ImuSample> {
    let g = 9.80665;
    data("xio_gait_short/short_walk.csv")
        .lines()
        .filter_map(numbers)
        .enumerate()
        .map(|(i, r)| {
            ImuSample::new(
                (r[0] * 1e9).round() as u64,
                i as u64,
                [r[1].to_radians(), r[2].to_radians(), r[3].to_radians()],
                [r[4] * g, r[5] * g, r[6] * g],
            )
        })
        .collect()
}

fn scans() -> Vec<Box<LidarScan>> {
    let text = data("scan_tools_demo/scan.csv");
    let header: Vec<f64> = text.lines().next().and_then(|l| l.split('=').nth(1)).and_then(numbers).expect("header");
    let (angle_min, inc, time_inc) = (header[0], header[2], header[3]);
    text.lines()
        .filter(|l| !l.starts_with('#'))
        .filter_map(numbers)
        .map(|r| {
            let n = r[2] as usize;
            let mut s = LidarScan::boxed();
            s.stamp_ns = 0;
            s.duration_ns = (n as f64 * time_inc * 1e9) as u64;
            for i in 0..n {
                let range = if r[3 + i].is_finite() && r[3 + i] > 0.0 { r[3 + i] as f32 } else { 0.0 };
                s.push((i as f64 * time_inc * 1e9) as u32, (angle_min + i as f64 * inc) as f32, range, 0);
            }
            s
        })
        .collect()
}

fn imu_sample(c: &mut Criterion) {
    let samples = walk();
    let span_ns = samples[samples.len() - 1].stamp_ns + 2_500_000;
    let mut config = EstimatorConfig::default();
    config.standstill.mode = StandstillMode::Imu;
    let mut estimator = Estimator::new(config, &Calibration::identity()).expect("valid");
    let mut k = 0usize;
    let mut group = c.benchmark_group("imu");
    group.throughput(Throughput::Elements(1));
    group.bench_function("push_imu (calibrate + filter + standstill + integrate)", |b| {
        b.iter(|| {
            // Replay the walk over and over, later each time.
            let mut s = samples[k % samples.len()];
            s.stamp_ns += (k / samples.len()) as u64 * span_ns;
            k += 1;
            black_box(estimator.push_imu(&s, &mut ()))
        })
    });
    group.finish();
}

fn lidar_scan(c: &mut Criterion) {
    let scans = scans();
    let mut detector = LidarStandstill::new(LidarStandstillConfig::default());
    let body_from_lidar = ProjectionConfig::default().body_from_lidar().expect("valid");
    // A 400 Hz trajectory under the revolution: moving and turning.
    let trajectory: Vec<TrajectorySample> = (0..60u64)
        .map(|i| TrajectorySample {
            t_ns: i * 2_500_000,
            imu_seq: i,
            dt_s: 0.0025,
            world_from_body: UnitQuaternion::from_euler_angles(0.0, 0.01 * i as f64, 0.02 * i as f64),
            accel_world_m_s2: Vector3::zeros(),
            accel_body_m_s2: Vector3::zeros(),
            gyro_body_rad_s: Vector3::zeros(),
            mag_body_ut: None,
            velocity_m_s: Vector3::new(1.0, 0.0, 0.0),
            position_m: Vector3::new(0.0025 * i as f64, 0.0, 0.0),
            still: false,
        })
        .collect();
    let mut k = 0usize;
    let mut group = c.benchmark_group("lidar");
    group.throughput(Throughput::Elements(1));
    group.bench_function("scan (eq. 8-9 detector + projection of every return)", |b| {
        b.iter(|| {
            let scan = &scans[k % scans.len()];
            k += 1;
            let verdict = detector.push(scan);
            let mut sum = Vector3::zeros();
            for (dt, angle, range, _) in scan.returns() {
                if let Some(world_from_body) = interpolate(&trajectory, u64::from(dt)) {
                    sum += point_in_world(
                        &world_from_body,
                        &body_from_lidar,
                        &point_in_lidar(f64::from(angle), f64::from(range)),
                    );
                }
            }
            black_box((verdict, sum))
        })
    });
    group.finish();
}

/// What a transition costs once: the estimator filters the held samples since the dated
/// transition again and integrates them again (`filter.refilter_transitions`). 500 samples
/// of the walk: 2 s at 250 Hz, more than the LiDAR's late start (about 0.7 s) needs.
fn transition(c: &mut Criterion) {
    const N: usize = 500;
    let samples = walk();
    let mut filter = ValentiFilter::new(FilterConfig::default());
    let mut integrator = Integrator::new(IntegratorConfig::default(), 9.80665);
    let mut prev = None;
    for s in &samples[..=N] {
        let dt = prev.map_or(0.0, |p: u64| (s.stamp_ns - p) as f64 * 1e-9);
        prev = Some(s.stamp_ns);
        let (gyro, accel) = (Vector3::from(s.gyro_rad_s), Vector3::from(s.accel_m_s2));
        let q = filter.update(&gyro, &accel, None, dt);
        integrator.push(s.stamp_ns, s.seq, dt, q, &accel, &gyro, None);
    }
    let from = *integrator.held().first().expect("held");
    let mut group = c.benchmark_group("transition");
    group.throughput(Throughput::Elements(N as u64));
    group.bench_function("refilter 500 samples (filter + integrate again)", |b| {
        b.iter_batched_ref(
            || (integrator.clone(), filter.clone()),
            |(integrator, filter)| {
                filter.restore(&from.world_from_body, &from.gyro_body_rad_s);
                filter.set_moving(true);
                integrator.reorient_after(from.t_ns, |s| {
                    filter.update(&s.gyro_body_rad_s, &s.accel_body_m_s2, s.mag_body_ut.as_ref(), s.dt_s)
                });
                black_box(integrator.latest().copied())
            },
            BatchSize::SmallInput,
        )
    });
    group.finish();
}

criterion_group!(benches, imu_sample, lidar_scan, transition);
criterion_main!(benches);
