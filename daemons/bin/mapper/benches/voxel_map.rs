//! Insertion speed of the voxel map: points per second for a scan-sized batch.

// criterion_group! and criterion_main! generate undocumented public functions.
#![allow(missing_docs)]

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use kestrel_mapper::voxel_map::VoxelMap;
use kestrel_types::WorldPoint;

fn scan_like_batch(offset: f32) -> Vec<WorldPoint> {
    (0..500)
        .map(|i| {
            let a = i as f32 * std::f32::consts::TAU / 500.0;
            WorldPoint { position_m: [offset + 3.0 * a.cos(), 2.0 * a.sin(), 1.0], intensity: 100.0 }
        })
        .collect()
}

fn insert(c: &mut Criterion) {
    let mut group = c.benchmark_group("voxel_map");
    group.throughput(Throughput::Elements(500));
    let batches: Vec<_> = (0..64).map(|i| scan_like_batch(i as f32 * 0.02)).collect();
    let mut map = VoxelMap::new(0.05, 2_000_000);
    let mut i = 0;
    group.bench_function("insert 500-point scan", |b| {
        b.iter(|| {
            map.insert(&batches[i % batches.len()]);
            i += 1;
        })
    });
    group.finish();
}

criterion_group!(benches, insert);
criterion_main!(benches);
