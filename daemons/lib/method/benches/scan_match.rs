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

type Segment = (Vector2<f64>, Vector2<f64>);

fn hall() -> Vec<Segment> {
    let v = Vector2::new;
    let corners =
        [v(-4.0, -3.0), v(8.0, -3.0), v(8.0, 4.0), v(2.0, 4.0), v(2.0, 5.5), v(0.0, 5.5), v(0.0, 4.0), v(-4.0, 4.0)];
    let mut walls: Vec<Segment> = (0..corners.len()).map(|i| (corners[i], corners[(i + 1) % corners.len()])).collect();
    let pillar = [v(2.7, 0.7), v(3.3, 0.7), v(3.3, 1.3), v(2.7, 1.3)];
    walls.extend((0..4).map(|i| (pillar[i], pillar[(i + 1) % 4])));
    walls
}

fn scan(walls: &[Segment], world_from_body: &Isometry2<f64>) -> Vec<Vector2<f64>> {
    let o = world_from_body.translation.vector;
    (0..1079)
        .filter_map(|i| {
            let a = -2.3518 + 4.7036 * i as f64 / 1078.0;
            let d = world_from_body.rotation * Vector2::new(a.cos(), a.sin());
            let hit = walls
                .iter()
                .filter_map(|(p, q)| {
                    let e = q - p;
                    let den = d.x * e.y - d.y * e.x;
                    let w = p - o;
                    let (t, u) = ((w.x * e.y - w.y * e.x) / den, (w.x * d.y - w.y * d.x) / den);
                    (den.abs() > 1e-12 && t > 0.0 && (0.0..=1.0).contains(&u)).then_some(t)
                })
                .fold(f64::INFINITY, f64::min);
            // A few millimetres of deterministic range noise.
            let r = hit + 0.004 * ((i * 7919) % 13) as f64 / 13.0;
            (hit < 30.0).then(|| Vector2::new(r * a.cos(), r * a.sin()))
        })
        .collect()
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
