//! ICP on real 3D scans (libpointmatcher's example data): from the identity, the
//! deviations of the registered cloud.00001 must match those of the reference transform.

use std::path::{Path, PathBuf};

use kestrel_eval::cloud_io::read_vtk;
use kestrel_eval::deviation::{Percentiles, nearest_distances};
use kestrel_eval::icp::{IcpSettings, Reference, register};
use kestrel_eval::kdtree::Tree;
use nalgebra::{Isometry3, Matrix4, Rotation3, Translation3, UnitQuaternion};

fn data() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../../shared/data/libpointmatcher_icp")
}

fn reference_transform() -> Isometry3<f64> {
    let text = std::fs::read_to_string(data().join("defaultIdentityDataPointsFilter.ref_trans")).expect("ref_trans");
    let v: Vec<f64> = text.split_whitespace().map(|t| t.parse().expect("number")).collect();
    let m = Matrix4::from_row_slice(&v);
    let r = Rotation3::from_matrix(&m.fixed_view::<3, 3>(0, 0).into_owned());
    Isometry3::from_parts(Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]), UnitQuaternion::from_rotation_matrix(&r))
}

#[test]
fn icp_from_identity_reaches_the_reference_figures() {
    let reading = read_vtk(&data().join("cloud.00001.vtk")).expect("reading");
    let reference_points = read_vtk(&data().join("cloud.00000.vtk")).expect("reference");
    let settings = IcpSettings::default();
    let mut reference =
        Reference::new(&reference_points, settings.reference_voxel_m, settings.normal_neighbours).expect("tree");
    let result = register(&reading, &mut reference, Isometry3::identity(), &settings);
    let full = Tree::new(&reference_points).expect("tree");
    let ours = Percentiles::of(&nearest_distances(&reading, &result.reference_from_cloud, &full));
    let theirs = Percentiles::of(&nearest_distances(&reading, &reference_transform(), &full));
    let error = result.reference_from_cloud.inverse() * reference_transform();
    eprintln!(
        "ICP: {} iterations; ours 50/70/90 % = {:.3}/{:.3}/{:.3} m, reference transform {:.3}/{:.3}/{:.3} m; transform difference {:.4} m, {:.3}°",
        result.iterations,
        ours.p50,
        ours.p70,
        ours.p90,
        theirs.p50,
        theirs.p70,
        theirs.p90,
        error.translation.vector.norm(),
        error.rotation.angle().to_degrees()
    );
    // The data's README: after the reference transform 70 % ≈ 0.155 m, 90 % ≈ 0.470 m.
    assert!((theirs.p70 - 0.155).abs() < 0.005 && (theirs.p90 - 0.470).abs() < 0.005, "{theirs:?}");
    assert!((ours.p70 / 0.155 - 1.0).abs() < 0.10, "70 %: {} m", ours.p70);
    assert!((ours.p90 / 0.470 - 1.0).abs() < 0.10, "90 %: {} m", ours.p90);
}

/// The settings sweep behind `IcpSettings::default()`: `cargo test --release -p kestrel-eval
/// --test libpointmatcher -- --ignored --nocapture`.
#[test]
#[ignore]
fn sweep_icp_settings() {
    let reading = read_vtk(&data().join("cloud.00001.vtk")).expect("reading");
    let reference_points = read_vtk(&data().join("cloud.00000.vtk")).expect("reference");
    let full = Tree::new(&reference_points).expect("tree");
    let schedules: [&[f64]; 4] =
        [&[f64::INFINITY], &[f64::INFINITY, 1.0, 0.5], &[2.0, 1.0, 0.5], &[f64::INFINITY, 0.5, 0.25]];
    let starts = [
        ("identity", Isometry3::identity()),
        (
            "+0.5 m x, +10° yaw",
            Isometry3::new(nalgebra::Vector3::new(0.5, 0.0, 0.0), nalgebra::Vector3::new(0.0, 0.0, 0.17)),
        ),
        (
            "-0.5 m y, -10° yaw",
            Isometry3::new(nalgebra::Vector3::new(0.0, -0.5, 0.0), nalgebra::Vector3::new(0.0, 0.0, -0.17)),
        ),
    ];
    for trim in [0.6, 0.7, 0.75, 0.8, 0.9] {
        for schedule in schedules {
            for (name, start) in &starts {
                let settings = IcpSettings {
                    trim_ratio: trim,
                    max_distance_schedule_m: schedule.to_vec(),
                    ..IcpSettings::default()
                };
                let mut reference = Reference::new(&reference_points, settings.reference_voxel_m, 10).expect("tree");
                let r = register(&reading, &mut reference, *start, &settings);
                let p = Percentiles::of(&nearest_distances(&reading, &r.reference_from_cloud, &full));
                eprintln!(
                    "trim {trim:.2} caps {schedule:?} from {name}: 70 % {:.3} m ({:+.1} %), 90 % {:.3} m ({:+.1} %), {} iterations",
                    p.p70,
                    (p.p70 / 0.155 - 1.0) * 100.0,
                    p.p90,
                    (p.p90 / 0.470 - 1.0) * 100.0,
                    r.iterations
                );
            }
        }
    }
}
