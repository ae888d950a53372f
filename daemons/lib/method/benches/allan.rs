//! The noise model of an hour at 1 kHz: 3.6 M samples of six axes through
//! [`kestrel_method::noise::analyse`] (the Allan deviation at every τ of the grid, and the
//! fits), as `kestrel calibrate --noise` runs it.
//!
//! `cargo bench -p kestrel-method --bench allan`

// criterion_group! and criterion_main! generate undocumented public functions.
#![allow(missing_docs)]

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use kestrel_method::noise::{NoiseInput, analyse};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

const SAMPLES: usize = 3_600_000;

fn hour_at_1khz(c: &mut Criterion) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let mut normal = move || -> f64 { StandardNormal.sample(&mut rng) };
    let t: Vec<f64> = (0..SAMPLES).map(|i| i as f64 * 1e-3).collect();
    let mut v = || Vector3::new(normal(), normal(), normal());
    let gyro: Vec<Vector3<f64>> = (0..SAMPLES).map(|_| v() * 3e-3).collect();
    let accel: Vec<Vector3<f64>> = (0..SAMPLES).map(|_| v() * 3e-2 + Vector3::new(0.0, 0.0, 9.81)).collect();
    let mut group = c.benchmark_group("noise");
    group.sample_size(10).measurement_time(Duration::from_secs(30)).warm_up_time(Duration::from_secs(1));
    group.throughput(Throughput::Elements(SAMPLES as u64));
    group.bench_function("analyse_1h_1khz_6_axes", |b| {
        b.iter(|| {
            let input = NoiseInput { t_s: &t, gyro_rad_s: &gyro, accel_m_s2: &accel };
            black_box(analyse(black_box(input)).expect("analyses"))
        })
    });
    group.finish();
}

criterion_group!(benches, hour_at_1khz);
criterion_main!(benches);
