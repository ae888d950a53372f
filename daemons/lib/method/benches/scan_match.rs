//! The scan matcher's per-scan cost at the load: a 1 079-beam revolution (the
//! backpack's Hokuyo, ±2.35 rad) at 40 Hz, ray-cast in a 12 × 7 m hall with a pillar while
//! walking at 0.5 m/s and turning at 0.4 rad/s; each iteration matches the next scan
//! against the submap (seeded 2 cm and 0.5° off) and offers it as a keyframe, so submap
//! rebuilds are in the mean at their real rate. Budget: 2 ms.
//!
//! `CARGO_TARGET_DIR=... cargo bench -p kestrel-method --bench scan_match`

// criterion_group! and criterion_main! generate undocumented public functions.
#![allow(missing_docs)]

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use kestrel_method::scan_match::{ScanMatchConfig, ScanMatcher};
use nalgebra::{Isometry2, Vector2};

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

criterion_group!(benches, per_scan);
criterion_main!(benches);
