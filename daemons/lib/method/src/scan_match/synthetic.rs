//! The synthetic rooms the scan matcher is tried in, and the ray cast of a Hokuyo-like scan
//! in them: shared by the matcher's unit tests and its benchmark (each `#[path]`-includes
//! this file, so it is not part of the crate's API).

use nalgebra::{Isometry2, Vector2};

/// A wall from one end to the other, m.
pub type Segment = (Vector2<f64>, Vector2<f64>);

/// Beams of the backpack's Hokuyo over ±2.35 rad.
pub const BEAMS: usize = 1079;

/// A 12 × 7 m hall with a pillar and an alcove: every direction is fixed.
pub fn hall() -> Vec<Segment> {
    let v = Vector2::new;
    let mut walls = vec![
        (v(-4.0, -3.0), v(8.0, -3.0)),
        (v(8.0, -3.0), v(8.0, 4.0)),
        (v(8.0, 4.0), v(2.0, 4.0)),
        (v(2.0, 4.0), v(2.0, 5.5)),
        (v(2.0, 5.5), v(0.0, 5.5)),
        (v(0.0, 5.5), v(0.0, 4.0)),
        (v(0.0, 4.0), v(-4.0, 4.0)),
        (v(-4.0, 4.0), v(-4.0, -3.0)),
    ];
    let (c, h) = (v(3.0, 1.0), 0.3);
    walls.extend([
        (c + v(-h, -h), c + v(h, -h)),
        (c + v(h, -h), c + v(h, h)),
        (c + v(h, h), c + v(-h, h)),
        (c + v(-h, h), c + v(-h, -h)),
    ]);
    walls
}

/// Beam `i`'s angle in the body frame, rad.
pub fn beam_angle(i: usize) -> f64 {
    -2.3518 + 4.7036 * i as f64 / (BEAMS - 1) as f64
}

/// The noise-free range of beam `i` from `world_from_body` to the nearest wall, m; `None`
/// beyond 30 m.
pub fn beam_range(walls: &[Segment], world_from_body: &Isometry2<f64>, i: usize) -> Option<f64> {
    let o = world_from_body.translation.vector;
    let a = beam_angle(i);
    let d = world_from_body.rotation * Vector2::new(a.cos(), a.sin());
    let hit = walls
        .iter()
        .filter_map(|(p, q)| {
            let e = q - p;
            let den = d.x * e.y - d.y * e.x;
            if den.abs() < 1e-12 {
                return None;
            }
            let w = p - o;
            let t = (w.x * e.y - w.y * e.x) / den;
            let u = (w.x * d.y - w.y * d.x) / den;
            (t > 0.0 && (0.0..=1.0).contains(&u)).then_some(t)
        })
        .fold(f64::INFINITY, f64::min);
    (hit < 30.0).then_some(hit)
}

/// The scan from `world_from_body` as points in the body frame, each range plus
/// `noise(i)`, m.
pub fn scan(
    walls: &[Segment],
    world_from_body: &Isometry2<f64>,
    mut noise: impl FnMut(usize) -> f64,
) -> Vec<Vector2<f64>> {
    (0..BEAMS)
        .filter_map(|i| {
            let r = beam_range(walls, world_from_body, i)? + noise(i);
            let a = beam_angle(i);
            Some(Vector2::new(r * a.cos(), r * a.sin()))
        })
        .collect()
}
