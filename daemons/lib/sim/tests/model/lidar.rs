//! The LiDAR measures the world: every range is the ray cast from the body's pose at that
//! point's own time, and in a known room the ranges are the room's.

use kestrel_sim::geometry::Material;
use kestrel_sim::lidar::{LidarParams, x2_parallax_correction_rad};
use kestrel_sim::{DEFAULT_BASE_STAMP_NS, Scenario, ScenarioName, SimConfig, Simulation};
use kestrel_types::LidarScan;
use nalgebra::{Point3, Vector3};

fn ideal(scenario: ScenarioName) -> Simulation {
    Simulation::new(Scenario::new(scenario), SimConfig { lidar: LidarParams::ideal(), ..SimConfig::default() })
}

#[test]
fn ranges_match_ray_casting_from_the_pose_at_each_point_s_time() {
    let sim = ideal(ScenarioName::Corridor);
    let (motion, world) = (sim.scenario().motion.clone(), sim.scenario().world.clone());
    let p = LidarParams::ideal();
    let mut lidar = sim.lidar();
    let mut scan = LidarScan::boxed();
    let (mut checked, mut returns, mut glass, mut mismatched) = (0usize, 0usize, 0usize, 0usize);
    let mut scans = 0;
    while lidar.next_scan(&mut scan) {
        scans += 1;
        for i in 0..scan.len() {
            let t = (scan.point_stamp_ns(i) - DEFAULT_BASE_STAMP_NS) as f64 * 1e-9;
            let state = motion.state(t);
            let a = f64::from(scan.angle_rad[i]);
            let dir = state.world_from_body * Vector3::new(a.cos(), a.sin(), 0.0);
            let origin = Point3::from(state.position_m);
            let hit = world.cast(&origin, &dir, p.range_max_m);
            let r = f64::from(scan.range_m[i]);
            checked += 1;
            match hit {
                Some(h) if h.material == Material::Opaque && h.distance_m >= p.range_min_m => {
                    // At grazing incidence a 1e-7 rad float rounding of the angle moves the
                    // range a lot; and at a quad's edge it may hit the neighbour.
                    if (r - h.distance_m).abs() > 1e-4 {
                        mismatched += 1;
                    } else {
                        returns += 1;
                    }
                }
                Some(h) => {
                    glass += usize::from(h.material == Material::Glass);
                    mismatched += usize::from(r != 0.0);
                }
                None => mismatched += usize::from(r != 0.0),
            }
        }
    }
    eprintln!("{scans} scans, {checked} points: {returns} returns match, {glass} on glass, {mismatched} differ");
    assert!(scans > 350, "{scans} revolutions in the corridor");
    assert!(returns as f64 > 0.9 * checked as f64);
    assert!(glass > 1000, "the window front returns nothing");
    assert!(mismatched * 10_000 < checked, "{mismatched} of {checked} differ");
}

#[test]
fn in_the_calibration_room_the_ranges_are_the_room_s() {
    // Upright at the origin during the initial hold: walls at y = +3 and y = −2, x = −2.5,
    // and the window front (glass) at x = +3.5.
    let sim = ideal(ScenarioName::StaticPoses);
    let mut lidar = sim.lidar();
    let mut scan = LidarScan::boxed();
    assert!(lidar.next_scan(&mut scan));
    let near = |target: f64| {
        (0..scan.len())
            .min_by(|&a, &b| {
                let d = |i: usize| {
                    (f64::from(scan.angle_rad[i]) - target)
                        .rem_euclid(std::f64::consts::TAU)
                        .min((target - f64::from(scan.angle_rad[i])).rem_euclid(std::f64::consts::TAU))
                };
                d(a).total_cmp(&d(b))
            })
            .map(|i| (f64::from(scan.angle_rad[i]), f64::from(scan.range_m[i])))
            .expect("points")
    };
    let (a, r) = near(std::f64::consts::FRAC_PI_2);
    assert!((r - 3.0 / a.sin()).abs() < 1e-5, "+y wall: {r} at {a}");
    let (a, r) = near(3.0 * std::f64::consts::FRAC_PI_2);
    assert!((r - 2.0 / (-a.sin())).abs() < 1e-5, "−y wall: {r} at {a}");
    let (a, r) = near(std::f64::consts::PI);
    assert!((r - 2.5 / (-a.cos())).abs() < 1e-5, "−x wall: {r} at {a}");
    let (_, r) = near(0.0);
    assert_eq!(r, 0.0, "glass returns nothing");
    // One revolution at 6 Hz and 3 kHz: about 500 points, stamped within 1/6 s.
    assert!((495..=505).contains(&scan.len()), "{}", scan.len());
    assert!(scan.duration_ns > 160_000_000 && scan.duration_ns < 167_000_000, "{}", scan.duration_ns);
}

/// The ideal scanner with one error source of the X2 model switched on.
fn with(change: impl Fn(&mut LidarParams)) -> Simulation {
    let mut lidar = LidarParams::ideal();
    change(&mut lidar);
    Simulation::new(Scenario::new(ScenarioName::StaticPoses), SimConfig { lidar, ..SimConfig::default() })
}

/// Per sample (both scanners turn alike: no motor jitter), the differences `(range,
/// angle)` of `sim` from the ideal scanner where both returned, with the ideal range.
fn differences(sim: &Simulation, revolutions: usize) -> Vec<(f64, f64, f64)> {
    let (mut a, mut b) = (sim.lidar(), ideal(ScenarioName::StaticPoses).lidar());
    let (mut sa, mut sb) = (LidarScan::boxed(), LidarScan::boxed());
    let mut out = Vec::new();
    for _ in 0..revolutions {
        assert!(a.next_scan(&mut sa) && b.next_scan(&mut sb));
        assert_eq!(sa.len(), sb.len());
        for i in 0..sa.len() {
            let (ra, rb) = (f64::from(sa.range_m[i]), f64::from(sb.range_m[i]));
            if ra > 0.0 && rb > 0.0 {
                let da = (f64::from(sa.angle_rad[i]) - f64::from(sb.angle_rad[i]) + std::f64::consts::PI)
                    .rem_euclid(std::f64::consts::TAU)
                    - std::f64::consts::PI;
                out.push((ra - rb, da, rb));
            }
        }
    }
    out
}

#[test]
fn range_noise_grows_with_the_square_of_the_range() {
    let x2 = LidarParams::ydlidar_x2();
    let sim = with(|p| {
        p.range_noise_m = x2.range_noise_m;
        p.range_noise_per_m2 = x2.range_noise_per_m2;
    });
    // 400 revolutions: the still start and the first held poses, where the table is close.
    let d = differences(&sim, 400);
    for (lo, hi) in [(0.2, 1.5), (2.0, 3.5)] {
        let band: Vec<f64> = d
            .iter()
            .filter(|x| x.2 >= lo && x.2 < hi)
            .map(|x| x.0 / (x2.range_noise_m + x2.range_noise_per_m2 * x.2 * x.2))
            .collect();
        let n = band.len() as f64;
        let rms = (band.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
        assert!(n > 500.0 && (rms - 1.0).abs() < 0.1, "{lo}–{hi} m: normalised σ {rms} over {n}");
    }
}

#[test]
fn published_angles_keep_a_distance_dependent_parallax_residual() {
    let sim = with(|p| p.parallax_residual = 0.05);
    let d = differences(&sim, 20);
    assert!(d.len() > 5000);
    for (dr, da, r) in d {
        assert_eq!(dr, 0.0);
        // −0.05 × the X2's correction: about −0.34° at 1 m, −0.39° at 8 m, less up close.
        assert!((da - 0.05 * x2_parallax_correction_rad(r)).abs() < 1e-6, "{da} at {r} m");
    }
}

#[test]
fn the_motor_speed_varies_from_revolution_to_revolution() {
    let sim = with(|p| p.rotation_jitter = 0.01);
    let mut lidar = sim.lidar();
    let mut scan = LidarScan::boxed();
    let mut counts = Vec::new();
    while counts.len() < 100 && lidar.next_scan(&mut scan) {
        counts.push(scan.len());
    }
    let (min, max) = (counts.iter().min().copied().unwrap_or(0), counts.iter().max().copied().unwrap_or(0));
    // 3000 / 6 = 500 points, ±1 % speed: a few points more or fewer.
    assert!(min >= 480 && max <= 520 && max - min >= 4, "{min}..{max}");
}
