//! People walking through the building (`[sim.scenario] people`, `kestrel sim --people N`):
//! what a LiDAR in a real corridor sees besides the walls, and what the scan matching must
//! not take for the building. Each is an upright cylinder (shoulder-wide, head-high) that
//! walks the scenario's own route back and forth, beside its line, at a steady pace; they
//! start spread along it, every other one against the carrier's direction. They are not in
//! the ground-truth cloud (nor is anything else that moves), and independent of the seed, as
//! the building is.

use nalgebra::{Point3, Vector2, Vector3};

use crate::geometry::{Hit, Material};
use crate::jet::Jet;
use crate::path::Path;

/// A person's radius, m (0.44 m across the shoulders).
pub const RADIUS_M: f64 = 0.22;
/// A person's height, m.
pub const HEIGHT_M: f64 = 1.75;
/// How far beside the route's line people walk, m (alternately left and right): they pass
/// the carrier, who walks on the line, with a shoulder's width to spare.
pub const BESIDE_M: f64 = 0.6;

/// One walker: where on the route it starts and which way it goes first.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Walker {
    start_m: f64,
    forward: bool,
    beside_m: f64,
}

/// The people of a scenario.
#[derive(Debug, Clone, Default)]
pub struct People {
    walkers: Vec<Walker>,
    route: Option<Path>,
    speed_m_s: f64,
    floor_z: f64,
}

impl People {
    /// `count` people walking `route` back and forth at `speed_m_s` on the floor at height
    /// `floor_z`. None for `count` 0.
    pub fn new(count: usize, route: &Path, speed_m_s: f64, floor_z: f64) -> Self {
        let walkers = (0..count)
            .map(|k| Walker {
                start_m: route.length() * (k as f64 + 0.5) / count as f64,
                forward: k % 2 == 1,
                beside_m: if k % 2 == 0 { BESIDE_M } else { -BESIDE_M },
            })
            .collect();
        Self { walkers, route: (count > 0).then(|| route.clone()), speed_m_s, floor_z }
    }

    /// How many there are.
    pub fn len(&self) -> usize {
        self.walkers.len()
    }

    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.walkers.is_empty()
    }

    /// Where walker `k` stands at scenario time `t_s` (its axis on the floor plan).
    fn position(&self, route: &Path, w: &Walker, t_s: f64) -> Vector2<f64> {
        let length = route.length();
        let walked = self.speed_m_s * t_s.max(0.0);
        // Back and forth: the distance along a route twice as long, folded at its end.
        let u =
            (if w.forward { w.start_m + walked } else { w.start_m + 2.0 * length - walked }).rem_euclid(2.0 * length);
        let s = if u <= length { u } else { 2.0 * length - u };
        let p = route.at(Jet::constant(s));
        let (sin, cos) = p.heading.v.sin_cos();
        Vector2::new(p.x.v, p.y.v) + Vector2::new(-sin, cos) * w.beside_m
    }

    /// The people's axes at `t_s`, on the floor plan.
    pub fn positions(&self, t_s: f64) -> Vec<Vector2<f64>> {
        let Some(route) = &self.route else { return Vec::new() };
        self.walkers.iter().map(|w| self.position(route, w, t_s)).collect()
    }

    /// The nearest person along the unit ray from `origin` within `max_m` at `t_s`.
    /// Allocates nothing.
    pub fn cast(&self, origin: &Point3<f64>, dir: &Vector3<f64>, max_m: f64, t_s: f64) -> Option<Hit> {
        let route = self.route.as_ref()?;
        let mut best: Option<Hit> = None;
        for w in &self.walkers {
            let limit = best.map_or(max_m, |h| h.distance_m);
            if let Some(hit) = cylinder(origin, dir, &self.position(route, w, t_s), self.floor_z, limit) {
                best = Some(hit);
            }
        }
        best
    }
}

/// A ray's first hit on an upright cylinder of [`RADIUS_M`] on `axis` from `floor_z` up by
/// [`HEIGHT_M`] (its side or its top), within `max_m`.
fn cylinder(origin: &Point3<f64>, dir: &Vector3<f64>, axis: &Vector2<f64>, floor_z: f64, max_m: f64) -> Option<Hit> {
    let top = floor_z + HEIGHT_M;
    let o = origin.coords.xy() - axis;
    let d = dir.xy();
    let mut best: Option<Hit> = None;
    // The side: |o + t d|² = r² in the floor plan.
    let (a, b, c) = (d.norm_squared(), o.dot(&d), o.norm_squared() - RADIUS_M * RADIUS_M);
    if a > 1e-12 {
        let disc = b * b - a * c;
        if disc >= 0.0 {
            let t = (-b - disc.sqrt()) / a;
            let z = origin.z + t * dir.z;
            if t > 1e-9 && t <= max_m && (floor_z..=top).contains(&z) {
                let n = o + d * t;
                best = Some(Hit {
                    distance_m: t,
                    material: Material::Opaque,
                    normal: Vector3::new(n.x, n.y, 0.0) / RADIUS_M,
                });
            }
        }
    }
    // The top, seen from above.
    if dir.z < -1e-12 && origin.z > top {
        let t = (top - origin.z) / dir.z;
        if t > 1e-9 && t <= best.map_or(max_m, |h| h.distance_m) && (o + d * t).norm() <= RADIUS_M {
            best = Some(Hit { distance_m: t, material: Material::Opaque, normal: Vector3::z() });
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hall() -> Path {
        Path::rounded_polyline(&[Vector2::new(0.0, 0.0), Vector2::new(20.0, 0.0)], 1.0)
    }

    #[test]
    fn people_walk_the_route_back_and_forth_beside_its_line() {
        let people = People::new(2, &hall(), 1.25, -1.5);
        let start = people.positions(0.0);
        assert!((start[0] - Vector2::new(5.0, BESIDE_M)).norm() < 1e-9, "{start:?}");
        assert!((start[1] - Vector2::new(15.0, -BESIDE_M)).norm() < 1e-9);
        // 4 s later: the first has come 5 m back towards the start, the second gone on 5 m.
        let later = people.positions(4.0);
        assert!((later[0] - Vector2::new(0.0, BESIDE_M)).norm() < 1e-9, "{later:?}");
        assert!((later[1] - Vector2::new(20.0, -BESIDE_M)).norm() < 1e-9);
        // ... and then each turns round.
        let after = people.positions(8.0);
        assert!((after[0] - Vector2::new(5.0, BESIDE_M)).norm() < 1e-9, "{after:?}");
        assert!((after[1] - Vector2::new(15.0, -BESIDE_M)).norm() < 1e-9);
    }

    #[test]
    fn a_ray_meets_a_person_where_one_stands_and_not_after_they_walked_on() {
        let people = People::new(1, &hall(), 1.25, -1.5);
        // One person starts half-way, at x = 10; looking sideways from the line there at
        // the LiDAR's height (0).
        let origin = Point3::new(10.0, 0.0, 0.0);
        let hit = people.cast(&origin, &Vector3::y(), 10.0, 0.0).expect("the person at x = 10");
        assert!((hit.distance_m - (BESIDE_M - RADIUS_M)).abs() < 1e-9);
        assert!((hit.normal + Vector3::y()).norm() < 1e-9, "{:?}", hit.normal);
        assert!(people.cast(&origin, &Vector3::y(), 10.0, 1.0).is_none(), "walked on 1.25 m");
        // Over their heads, and from above onto the head.
        assert!(people.cast(&Point3::new(10.0, 0.0, 0.3), &Vector3::y(), 10.0, 0.0).is_none());
        let down = Point3::new(10.0, BESIDE_M, 2.0);
        let hit = people.cast(&down, &-Vector3::z(), 10.0, 0.0).expect("the head");
        assert!((hit.distance_m - (2.0 - (-1.5 + HEIGHT_M))).abs() < 1e-9);
        assert!(People::new(0, &hall(), 1.25, -1.5).cast(&origin, &Vector3::y(), 10.0, 0.0).is_none());
    }
}
