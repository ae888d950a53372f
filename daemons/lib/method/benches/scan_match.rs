//! The scan matcher's per-scan cost at the load: a 1 079-beam revolution (the
//! backpack's Hokuyo, ±2.35 rad) at 40 Hz, ray-cast in a 12 × 7 m hall with a pillar while
//! walking at 0.5 m/s and turning at 0.4 rad/s; each iteration matches the next scan
//! against the submap (seeded 2 cm and 0.5° off) and offers it as a keyframe, so submap
//! rebuilds are in the mean at their real rate. Budget: 2 ms. And the estimator's search for
//! horizontal cuts in such a revolution, pitched 15° (`kestrel_method::horizontal`).
//!
//! `CARGO_TARGET_DIR=... cargo bench -p kestrel-method --bench scan_match`

// criterion_group! and criterion_main! generate undocumented public functions.
#![allow(missing_docs)]

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use kestrel_method::horizontal::{HorizontalCuts, Sweep};
use kestrel_method::scan_match::{ScanMatchConfig, ScanMatcher};
use nalgebra::{Isometry2, Vector2, Vector3};

#[path = "../src/scan_match/synthetic.rs"]
mod synthetic;
use synthetic::hall;

/// A revolution from `world_from_body` with a few millimetres of deterministic range noise.
fn scan(walls: &[synthetic::Segment], world_from_body: &Isometry2<f64>) -> Vec<Vector2<f64>> {
    synthetic::scan(walls, world_from_body, |i| 0.004 * ((i * 7919) % 13) as f64 / 13.0)
}

fn per_scan(c: &mut Criterion) {
    let walls = hall();
    let truth = |k: usize| {
        let t = k as f64 / 40.0;
        Isometry2::new(
            Vector2::new(-1.5 + 0.5 * t - 0.2 * (0.4 * t).sin(), -1.0 + 1.25 * (1.0 - (0.4 * t).cos())),
            0.4 * t - 0.5,
        )
    };
    let scans: Vec<(Isometry2<f64>, Vec<Vector2<f64>>)> =
        (0..320).map(|k| (truth(k), scan(&walls, &truth(k)))).collect();
    let mut matcher = ScanMatcher::new(ScanMatchConfig::default());
    let off = Isometry2::new(Vector2::new(0.02, 0.01), 0.5f64.to_radians());
    let mut k = 0usize;
    let mut group = c.benchmark_group("scan_match");
    group.throughput(Throughput::Elements(1));
    group.bench_function("match 1079-beam scan against the submap + keyframe", |b| {
        b.iter(|| {
            let (pose, points) = &scans[k % scans.len()];
            if k.is_multiple_of(scans.len()) {
                // The loop starts over: a new submap, as after a reset.
                matcher.reset();
            }
            k += 1;
            let m = matcher.match_scan(points, &(pose * off));
            let fused = m.map_or(*pose, |m| m.reference_from_scan);
            black_box((m, matcher.insert(&fused)))
        })
    });
    group.finish();
}

/// A 1 079-beam revolution of a plane pitched 15° forward, 1.5 m above the floor of a
/// corridor 2.4 m wide and 2.5 m high, walked along at 1.2 m/s: its world points.
fn pitched_revolution(x: f64) -> Vec<Vector3<f64>> {
    let (pitch, floor, ceiling, half) = (15f64.to_radians(), -1.5, 1.0, 1.2);
    (0..1079)
        .map(|i| {
            let a = -2.35 + 4.7 * i as f64 / 1078.0;
            // Beam direction: (cos a, sin a, 0) pitched nose-down about y.
            let d = Vector3::new(a.cos() * pitch.cos(), a.sin(), -a.cos() * pitch.sin());
            let mut t = f64::INFINITY;
            if d.y.abs() > 1e-9 {
                t = t.min(half / d.y.abs());
            }
            if d.z < -1e-9 {
                t = t.min(floor / d.z);
            } else if d.z > 1e-9 {
                t = t.min(ceiling / d.z);
            }
            Vector3::new(x, 0.0, 0.0) + d * t.min(30.0) * (1.0 + 0.002 * ((i * 7919) % 13) as f64 / 13.0)
        })
        .collect()
}

fn horizontal_cuts(c: &mut Criterion) {
    // A second of revolutions at 40 Hz gives every query its full neighbourhood.
    let revolutions: Vec<Vec<Vector3<f64>>> = (0..400).map(|k| pitched_revolution(0.03 * k as f64)).collect();
    // The walk's sweep (1.2 m/s along x under the 15° plane), so that both tests run.
    let normal = Vector3::new(15f64.to_radians().sin(), 0.0, 15f64.to_radians().cos());
    let sweep = Sweep::of_plane(&normal, Vector2::new(1.2, 0.0));
    let mut cuts = HorizontalCuts::default();
    let mut flags = Vec::with_capacity(2048);
    for (k, r) in revolutions.iter().take(40).enumerate() {
        cuts.classify(k as u64 * 25_000_000, 0.0, &sweep, r, &mut flags);
    }
    let mut k = 40usize;
    let mut group = c.benchmark_group("scan_match");
    group.throughput(Throughput::Elements(1));
    group.bench_function("horizontal cuts of a 1079-beam pitched revolution (1 s of neighbours)", |b| {
        b.iter(|| {
            let r = &revolutions[k % revolutions.len()];
            cuts.classify(k as u64 * 25_000_000, 0.0, &sweep, r, &mut flags);
            k += 1;
            black_box(flags.iter().filter(|&&h| h).count())
        })
    });
    group.finish();
}

criterion_group!(benches, per_scan, horizontal_cuts);
criterion_main!(benches);
