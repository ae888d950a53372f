//! ICP and deviation cost on the real libpointmatcher scans (25 000 points each).

// criterion_group! and criterion_main! generate undocumented public functions.
#![allow(missing_docs)]

use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use kestrel_eval::cloud_io::read_vtk;
use kestrel_eval::deviation::nearest_distances;
use kestrel_eval::icp::{IcpSettings, Reference, register};
use kestrel_eval::kdtree::Tree;
use nalgebra::Isometry3;

fn icp(c: &mut Criterion) {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../../shared/data/libpointmatcher_icp");
    let (Ok(reading), Ok(reference)) =
        (read_vtk(&data.join("cloud.00001.vtk")), read_vtk(&data.join("cloud.00000.vtk")))
    else {
        eprintln!("libpointmatcher data missing under {}", data.display());
        return;
    };
    let settings = IcpSettings::default();
    let mut group = c.benchmark_group("libpointmatcher");
    group.sample_size(10);
    group.bench_function("icp from identity", |b| {
        b.iter(|| {
            let mut r = Reference::new(&reference, settings.reference_voxel_m, settings.normal_neighbours).ok();
            r.as_mut().map(|r| register(&reading, r, Isometry3::identity(), &settings).iterations)
        })
    });
    if let Ok(tree) = Tree::new(&reference) {
        group.bench_function("nearest-neighbour deviations of 25k points", |b| {
            b.iter(|| nearest_distances(&reading, &Isometry3::identity(), &tree).len())
        });
    }
    group.finish();
}

criterion_group!(benches, icp);
criterion_main!(benches);
