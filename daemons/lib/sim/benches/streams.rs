//! What a live `sim` source costs: one IMU sample, one LiDAR revolution (500 ray casts in
//! the corridor world, ~180 surfaces), and the whole corridor scenario offline.

// criterion_group! and criterion_main! generate undocumented public functions.
#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use kestrel_sim::{Scenario, ScenarioName, SimConfig, Simulation};
use kestrel_types::LidarScan;

fn streams(c: &mut Criterion) {
    let sim = Simulation::new(Scenario::new(ScenarioName::Corridor), SimConfig::default());
    let mut imu = sim.imu();
    c.bench_function("imu sample (corridor)", |b| {
        b.iter(|| match imu.next() {
            Some(s) => s,
            None => {
                imu = sim.imu();
                imu.next().unwrap_or(kestrel_types::ImuSample::new(0, 0, [0.0; 3], [0.0; 3]))
            }
        })
    });
    let mut lidar = sim.lidar();
    let mut scan = LidarScan::boxed();
    c.bench_function("lidar revolution (corridor)", |b| {
        b.iter(|| {
            if !lidar.next_scan(&mut scan) {
                lidar = sim.lidar();
            }
            scan.len()
        })
    });
    let mut group = c.benchmark_group("offline");
    group.sample_size(10);
    group.bench_function("corridor scenario, all IMU samples and scans", |b| {
        b.iter(|| {
            let mut n = 0u64;
            let _ = sim.run::<()>(|_| {
                n += 1;
                Ok(())
            });
            n
        })
    });
    group.finish();
}

criterion_group!(benches, streams);
criterion_main!(benches);
