//! The matcher on scans ray-cast in known rooms: the true motion comes back, and a
//! corridor's along-axis direction is reported weak.

use nalgebra::{Isometry2, Vector2};

use super::*;

#[path = "synthetic.rs"]
mod synthetic;
use synthetic::{Segment, hall};

/// Two parallel walls 2 m apart and 200 m long: nothing fixes x.
fn corridor() -> Vec<Segment> {
    vec![(Vector2::new(-100.0, -1.0), Vector2::new(100.0, -1.0)), (Vector2::new(-100.0, 1.0), Vector2::new(100.0, 1.0))]
}

/// The 1 079 beams of the backpack's Hokuyo (±2.35 rad) from `world_from_body`, as points
/// in the body frame, with range noise from a small deterministic generator.
fn scan(walls: &[Segment], world_from_body: &Isometry2<f64>, noise_m: f64, seed: u64) -> Vec<Vector2<f64>> {
    let mut state = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut uniform = move || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    synthetic::scan(walls, world_from_body, |_| noise_m * 2.0 * uniform())
}

fn pose_error(a: &Isometry2<f64>, b: &Isometry2<f64>) -> (f64, f64) {
    let d = a.inverse() * b;
    (d.translation.vector.norm(), d.rotation.angle().abs())
}

#[test]
fn two_scans_of_a_hall_give_back_the_motion_between_them() {
    let config = ScanMatchConfig::default();
    let walls = hall();
    let a = Isometry2::new(Vector2::new(0.5, 0.2), 0.1);
    let b = Isometry2::new(Vector2::new(0.82, 0.05), 0.1 + 6f64.to_radians());
    let reference = Reference::of_scan(&scan(&walls, &a, 0.01, 1), &config);
    let mut thinned = Vec::with_capacity(4096);
    thin(&scan(&walls, &b, 0.01, 2), &config, &mut thinned);
    let truth = a.inverse() * b;
    // Seeded 12 cm and 2° away, as a poor IMU prediction would be.
    let seed = truth * Isometry2::new(Vector2::new(0.1, -0.07), 2f64.to_radians());
    let m = align(&reference, &thinned, &seed, &config).expect("matches");
    let (dp, dyaw) = pose_error(&m.reference_from_scan, &truth);
    assert!(dp < 0.01 && dyaw < 0.2f64.to_radians(), "{dp} m, {} deg: {m:?}", dyaw.to_degrees());
    assert_eq!(m.degenerate_directions, 0);
    assert!(m.matched as f64 > 0.8 * m.points as f64, "{m:?}");
    // Range noise of ±1 cm (σ 5.8 mm) in both scans: σ 8 mm across a line, as the residuals say.
    assert!((0.004..0.015).contains(&m.rms_m), "{m:?}");
    // The covariance is the match's own plus the configured floor: little more than it.
    let sigma = m.covariance.diagonal().map(f64::sqrt);
    let floor = config.floor_sigma;
    assert!(sigma.x < floor[0] + 0.005 && sigma.y < floor[1] + 0.005 && sigma.z < floor[2] + 0.005, "{sigma}");
}

#[test]
fn a_corridor_fixes_the_cross_axis_and_yaw_and_says_the_along_axis_is_weak() {
    let config = ScanMatchConfig::default();
    let walls = corridor();
    let a = Isometry2::new(Vector2::new(0.0, 0.1), 0.05);
    let b = Isometry2::new(Vector2::new(0.3, -0.05), 0.02);
    let reference = Reference::of_scan(&scan(&walls, &a, 0.005, 3), &config);
    let mut thinned = Vec::with_capacity(4096);
    thin(&scan(&walls, &b, 0.005, 4), &config, &mut thinned);
    let truth = a.inverse() * b;
    let along_seed_error = 0.2;
    let seed = truth * Isometry2::new(Vector2::new(along_seed_error, 0.05), 1f64.to_radians());
    let m = align(&reference, &thinned, &seed, &config).expect("matches");
    assert_eq!(m.degenerate_directions, 1, "{m:?}");
    // Across the corridor and in yaw the match is exact; along it, the seed stays.
    let d = truth.inverse() * m.reference_from_scan;
    let corridor_axis = (a.rotation.inverse() * Vector2::x()).normalize();
    let err = d.translation.vector;
    let across = Vector2::new(-corridor_axis.y, corridor_axis.x);
    assert!(err.dot(&across).abs() < 0.01, "{err}");
    assert!(d.rotation.angle().abs() < 0.1f64.to_radians(), "{}", d.rotation.angle());
    assert!((err.dot(&corridor_axis).abs() - along_seed_error).abs() < 0.02, "{err}");
    // The covariance: along the axis far larger than across.
    let c2 = m.covariance.fixed_view::<2, 2>(0, 0);
    let along_var = corridor_axis.dot(&(c2 * corridor_axis));
    let across_var = across.dot(&(c2 * across));
    assert!(along_var > 100.0 * across_var, "along {along_var}, across {across_var}");
}

/// What a pitched plane does at a shelf: the submap saw the shelf's front across the left
/// of the corridor at x = 2; the new scan passes over its top and sees the wall behind it
/// instead, where the front was. Nothing else across the corridor is in view but a short
/// step in the right wall, too little to fix x: the prediction's x must stay.
#[test]
fn a_wall_seen_where_a_front_was_does_not_pair_with_the_front() {
    let config = ScanMatchConfig::default();
    let v = Vector2::new;
    let right = vec![(v(-6.0, -1.0), v(4.0, -1.0)), (v(4.0, -1.0), v(4.0, -0.7)), (v(4.0, -0.7), v(9.0, -0.7))];
    let back = (v(-6.0, 1.2), v(-6.0, -1.3));
    let mut before = vec![(v(-6.0, 1.2), v(2.0, 1.2)), (v(2.0, 1.2), v(2.0, 0.7)), back];
    before.extend(&right);
    let mut after = vec![(v(-6.0, 1.2), v(9.0, 1.2)), back];
    after.extend(&right);
    let a = Isometry2::new(Vector2::zeros(), 0.0);
    let b = Isometry2::new(v(0.4, 0.0), 0.0);
    let reference = Reference::of_scan(&scan(&before, &a, 0.005, 5), &config);
    let (mut thinned, mut normals) = (Vec::with_capacity(4096), Vec::with_capacity(4096));
    thin(&scan(&after, &b, 0.005, 6), &config, &mut thinned);
    line_normals(&thinned, &config, &mut normals);
    // The IMU's prediction is right.
    let seed = b;
    let oriented = align_oriented(&reference, &thinned, &normals, &seed, &config).expect("matches");
    let plain = align(&reference, &thinned, &seed, &config).expect("matches");
    let (dp, dyaw) = pose_error(&oriented.reference_from_scan, &b);
    assert!(dp < 0.01 && dyaw < 0.2f64.to_radians(), "{dp} m, {} deg: {oriented:?}", dyaw.to_degrees());
    // Nearest-point pairing takes the wall behind for the front and holds the scan back.
    let held = (b.inverse() * plain.reference_from_scan).translation.x;
    assert!(held < -0.03, "plain ICP held back only {held} m: the test would not show anything");
}

#[test]
fn the_submap_follows_a_walk_through_the_hall() {
    let config = ScanMatchConfig::default();
    let walls = hall();
    let mut matcher = ScanMatcher::new(config);
    // 0.5 m/s and 0.4 rad/s at 40 Hz, for 8 s: a loop around the pillar's side of the hall.
    let truth = |k: usize| {
        let t = k as f64 / 40.0;
        let yaw = 0.4 * t - 0.5;
        Isometry2::new(
            Vector2::new(-1.5 + 0.5 * t.min(6.0) - 0.2 * (0.4 * t).sin(), -1.0 + 1.25 * (1.0 - (0.4 * t).cos())),
            yaw,
        )
    };
    let mut estimate = truth(0);
    let mut keyframes = 0;
    let mut worst = (0.0f64, 0.0f64);
    for k in 0..320 {
        let body = truth(k);
        let points = scan(&walls, &body, 0.01, 100 + k as u64);
        // The prediction: the last estimate moved by the true motion with an odometry error
        // of 2 cm and 0.5° per scan, all in one direction (an IMU's drift).
        let step = truth(k.saturating_sub(1)).inverse() * body;
        let predicted = estimate * step * Isometry2::new(Vector2::new(0.02, 0.01), 0.5f64.to_radians());
        estimate = match matcher.match_scan(&points, &predicted) {
            Some(m) => m.reference_from_scan,
            None => {
                assert_eq!(k, 0, "only the first scan has no submap");
                body
            }
        };
        keyframes += usize::from(matcher.insert(&estimate));
        let (dp, dyaw) = pose_error(&estimate, &body);
        worst = (worst.0.max(dp), worst.1.max(dyaw));
    }
    // Uncorrected, the odometry error would have summed to 7 m and 160°.
    assert!(worst.0 < 0.05 && worst.1 < 1f64.to_radians(), "{} m, {} deg", worst.0, worst.1.to_degrees());
    assert!((8..=60).contains(&keyframes), "{keyframes} keyframes");
    assert!(matcher.submap_len() > 500 && matcher.submap_len() < 8 * 4096, "{}", matcher.submap_len());
}

#[test]
fn bad_settings_are_named() {
    let c = ScanMatchConfig { min_correspondence_m: 1.0, ..ScanMatchConfig::default() };
    assert_eq!(c.validate().map_err(|e| e.key), Err("max_correspondence_m".to_string()));
    let c = ScanMatchConfig { submap_keyframes: 0, ..ScanMatchConfig::default() };
    assert_eq!(c.validate().map_err(|e| e.key), Err("submap_keyframes".to_string()));
}

/// A 0.4 m square on `c`: a person seen from above.
fn person(c: Vector2<f64>) -> Vec<Segment> {
    let (v, h) = (Vector2::new, 0.2);
    vec![
        (c + v(-h, -h), c + v(h, -h)),
        (c + v(h, -h), c + v(h, h)),
        (c + v(h, h), c + v(-h, h)),
        (c + v(-h, h), c + v(-h, -h)),
    ]
}

/// A walk along the hall at 0.5 m/s, 40 Hz, with a person walking towards the body at 1.3
/// m/s 0.6 m beside its line when `with_person`: (points the matcher left out as moved in,
/// points the person gave in scans after the submap had three keyframes, worst position
/// error of the matches).
fn walk_past_a_person(config: ScanMatchConfig, with_person: bool) -> (u64, usize, f64) {
    let mut matcher = ScanMatcher::new(config);
    let (mut moved_in, mut on_person, mut worst, mut keyframes) = (0, 0, 0.0f64, 0);
    for k in 0..120 {
        let t = k as f64 / 40.0;
        let body = Isometry2::new(Vector2::new(-3.0 + 0.5 * t, 0.0), 0.0);
        let at = Vector2::new(6.0 - 1.3 * t, 0.6);
        let mut walls = hall();
        if with_person {
            walls.extend(person(at));
        }
        let points = scan(&walls, &body, 0.005, 500 + k as u64);
        let estimate = match matcher.match_scan(&points, &body) {
            Some(m) => m.reference_from_scan,
            None => body,
        };
        moved_in += matcher.moved_in();
        if keyframes >= 3 && with_person {
            on_person +=
                points.iter().filter(|p| ((body * nalgebra::Point2::from(**p)).coords - at).norm() < 0.3).count();
        }
        worst = worst.max((estimate.translation.vector - body.translation.vector).norm());
        keyframes += usize::from(matcher.insert(&estimate));
    }
    (moved_in, on_person, worst)
}

#[test]
fn a_person_walking_towards_the_body_is_left_out_and_the_walls_are_not() {
    let (moved_in, on_person, worst) = walk_past_a_person(ScanMatchConfig::default(), true);
    // The matcher thins the scan to 5 cm (a third of the person's raw points at these
    // ranges) and sees the person's first steps before three keyframes saw through them:
    // measured 244 left out of 1 337 raw points.
    assert!(on_person > 1000, "{on_person} points on the person");
    assert!(moved_in * 8 > on_person as u64, "{moved_in} of {on_person} left out");
    assert!(worst < 0.05, "{worst} m");
    // Without the person nothing is left out: a wall is never where a keyframe saw through.
    let (static_moved_in, _, static_worst) = walk_past_a_person(ScanMatchConfig::default(), false);
    assert_eq!(static_moved_in, 0);
    assert!(static_worst < 0.05, "{static_worst} m");
    // Turned off, nothing is.
    let off = ScanMatchConfig { moved_in_keyframes: 0, ..ScanMatchConfig::default() };
    assert_eq!(walk_past_a_person(off, true).0, 0);
}

/// A closed corridor 2.4 m wide from x = −3 to 12 m with a door recess 12 cm deep in its
/// right wall (x 4–6 m), whose lintel a plane pitched up ahead cuts `lead_m` ahead of the
/// body: the flush wall above the lintel up to there, the lintel's underside cut across, the
/// recess beyond. (The walker's plane, pitched down ahead, climbs behind the body and cuts
/// its lintels there, where the Hokuyo's 270° of these scans do not reach; 0.7 m ahead and
/// 1.2 m aside, so that the recess is not seen at grazing incidence, where the two degrees
/// either side of a keyframe's free space span more range than the recess is deep.)
fn corridor_with_a_recess_cut_at(x_body: f64, lead_m: f64) -> Vec<Segment> {
    let v = Vector2::new;
    let (half, depth) = (1.2, 0.12);
    let step = (x_body + lead_m).clamp(4.0, 6.0);
    let mut walls = vec![
        (v(-3.0, half), v(12.0, half)),
        (v(12.0, half), v(12.0, -half)),
        (v(-3.0, -half), v(-3.0, half)),
        (v(-3.0, -half), v(4.0, -half)),
        (v(6.0, -half), v(12.0, -half)),
        (v(6.0, -half), v(6.0, -half - depth)),
    ];
    if step > 4.0 {
        walls.push((v(4.0, -half), v(step, -half)));
        walls.push((v(step, -half), v(step, -half - depth)));
    } else {
        walls.push((v(4.0, -half), v(4.0, -half - depth)));
    }
    walls.push((v(step, -half - depth), v(6.0, -half - depth)));
    walls
}

/// The walk along that corridor at 0.5 m/s, 40 Hz, matches seeded with the truth: (points
/// left out as moved in while the lintel's cut crossed the recess, worst along-axis error
/// of the matches then, m).
fn walk_past_a_recess(config: ScanMatchConfig) -> (u64, f64) {
    let lead = 0.7;
    let mut matcher = ScanMatcher::new(config);
    let (mut moved_in, mut worst) = (0, 0.0f64);
    for k in 0..400 {
        let x = 0.5 * k as f64 / 40.0;
        let body = Isometry2::new(Vector2::new(x, 0.0), 0.0);
        let points = scan(&corridor_with_a_recess_cut_at(x, lead), &body, 0.005, 900 + k as u64);
        let estimate = matcher.match_scan(&points, &body).map_or(body, |m| m.reference_from_scan);
        if (4.0..6.0).contains(&(x + lead)) {
            moved_in += matcher.moved_in();
            worst = worst.max((estimate.translation.x - x).abs());
        }
        matcher.insert(&estimate);
    }
    (moved_in, worst)
}

#[test]
fn the_flush_wall_a_lintel_s_cut_uncovers_over_a_recess_is_left_out() {
    let (moved_in, worst) = walk_past_a_recess(ScanMatchConfig::default());
    let (coarse_moved_in, coarse_worst) =
        walk_past_a_recess(ScanMatchConfig { moved_in_margin_m: 0.3, ..ScanMatchConfig::default() });
    // The 12 cm step is found at the default 0.1 m (measured: 97 points over the 4 s the
    // cut crosses the recess), and was not at 0.3 m; the walls around it are kept, so the
    // matches stay on the truth either way.
    assert!(moved_in > 50, "{moved_in} points left out");
    assert_eq!(coarse_moved_in, 0);
    assert!(worst < 0.01 && coarse_worst < 0.01, "{worst} m, {coarse_worst} m");
}
