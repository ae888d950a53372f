//! The simulated building: rectangles (walls, floor, ceiling, doors, glass) and boxes
//! (furniture, pillars), ray casting on them, and the ground-truth cloud a terrestrial
//! laser scanner would give of them.

use nalgebra::{Point3, Vector2, Vector3};

use crate::geometry::{Hit, Material, Quad, Solid};
use crate::people::People;
use crate::rng::{Rand, Stream};

/// A 3D world: the building, and the people walking through it.
#[derive(Debug, Clone, Default)]
pub struct World {
    quads: Vec<Quad>,
    solids: Vec<Solid>,
    people: People,
}

/// A hole in a wall, in the wall's own coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Opening {
    /// Start along the wall from its first end, m.
    pub from_m: f64,
    /// End along the wall, m.
    pub to_m: f64,
    /// Lower edge above the floor, m (0 for a door).
    pub bottom_m: f64,
    /// Upper edge above the floor, m.
    pub top_m: f64,
    /// What fills it.
    pub fill: Fill,
}

/// What fills an [`Opening`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fill {
    /// A closed door (or any panel) set back into the wall by `depth_m`, with reveals.
    Recess {
        /// How far the panel is set back, m.
        depth_m: f64,
    },
    /// Glass in the wall plane: nothing comes back.
    Glass,
}

impl World {
    /// An empty world.
    pub fn new() -> Self {
        Self::default()
    }

    /// Every surface.
    pub fn quads(&self) -> &[Quad] {
        &self.quads
    }

    /// Adds one rectangle.
    pub fn add_quad(&mut self, quad: Quad) {
        self.quads.push(quad);
    }

    /// Adds an axis-aligned box (its faces, and its volume, which hides the ground truth
    /// inside it, e.g. the floor under a cabinet).
    pub fn add_box(&mut self, min: Point3<f64>, max: Point3<f64>) {
        let solid = Solid { min, max };
        let index = self.solids.len();
        self.solids.push(solid);
        self.quads.extend(solid.faces(index));
    }

    /// A floor `[x0, x1] × [y0, y1]` at height `z`, with a slab below it that hides what
    /// rests on it (the underside of furniture) from the ground truth.
    pub fn add_floor(&mut self, x: [f64; 2], y: [f64; 2], z: f64) {
        self.add_horizontal(x, y, z, -0.3);
    }

    /// A ceiling `[x0, x1] × [y0, y1]` at height `z`, with a slab above it.
    pub fn add_ceiling(&mut self, x: [f64; 2], y: [f64; 2], z: f64) {
        self.add_horizontal(x, y, z, 0.3);
    }

    fn add_horizontal(&mut self, x: [f64; 2], y: [f64; 2], z: f64, slab_m: f64) {
        let index = self.solids.len();
        self.solids.push(Solid {
            min: Point3::new(x[0], y[0], z.min(z + slab_m)),
            max: Point3::new(x[1], y[1], z.max(z + slab_m)),
        });
        let mut quad = Quad::new(
            Point3::new(x[0], y[0], z),
            Vector3::new(x[1] - x[0], 0.0, 0.0),
            Vector3::new(0.0, y[1] - y[0], 0.0),
            Material::Opaque,
        );
        quad.solid = Some(index);
        self.add_quad(quad);
    }

    /// A vertical wall on the floor line from `a` to `b`, from `floor_z` up by `height`,
    /// with openings. The room is on the left of `a → b`; recessed panels go to the right.
    pub fn add_wall(&mut self, a: Vector2<f64>, b: Vector2<f64>, floor_z: f64, height: f64, openings: &[Opening]) {
        let along = b - a;
        let length = along.norm();
        let dir = along / length;
        let dir3 = Vector3::new(dir.x, dir.y, 0.0);
        let away = Vector3::new(dir.y, -dir.x, 0.0); // to the right of a → b
        let up = Vector3::z();
        let base = Point3::new(a.x, a.y, floor_z);
        let at = |s: f64, h: f64| base + dir3 * s + up * h;
        let mut cuts: Vec<f64> = vec![0.0, length];
        for o in openings {
            cuts.push(o.from_m.clamp(0.0, length));
            cuts.push(o.to_m.clamp(0.0, length));
        }
        cuts.sort_by(f64::total_cmp);
        cuts.dedup_by(|x, y| (*x - *y).abs() < 1e-9);
        for w in cuts.windows(2) {
            let (s0, s1) = (w[0], w[1]);
            let mid = 0.5 * (s0 + s1);
            let width = dir3 * (s1 - s0);
            match openings.iter().find(|o| o.from_m < mid && mid < o.to_m) {
                None => self.add_quad(Quad::new(at(s0, 0.0), width, up * height, Material::Opaque)),
                Some(o) => {
                    if o.bottom_m > 0.0 {
                        self.add_quad(Quad::new(at(s0, 0.0), width, up * o.bottom_m, Material::Opaque));
                    }
                    if o.top_m < height {
                        self.add_quad(Quad::new(at(s0, o.top_m), width, up * (height - o.top_m), Material::Opaque));
                    }
                    let span = up * (o.top_m - o.bottom_m);
                    match o.fill {
                        Fill::Glass => self.add_quad(Quad::new(at(s0, o.bottom_m), width, span, Material::Glass)),
                        Fill::Recess { depth_m } => {
                            let back = away * depth_m;
                            self.add_quad(Quad::new(at(s0, o.bottom_m) + back, width, span, Material::Opaque));
                            // Reveals at the opening's own edges, the lintel and the sill.
                            if (s0 - o.from_m).abs() < 1e-9 {
                                self.add_quad(Quad::new(at(s0, o.bottom_m), back, span, Material::Opaque));
                            }
                            if (s1 - o.to_m).abs() < 1e-9 {
                                self.add_quad(Quad::new(at(s1, o.bottom_m), back, span, Material::Opaque));
                            }
                            self.add_quad(Quad::new(at(s0, o.top_m), width, back, Material::Opaque));
                            if o.bottom_m > 0.0 {
                                self.add_quad(Quad::new(at(s0, o.bottom_m), width, back, Material::Opaque));
                            }
                        }
                    }
                }
            }
        }
    }

    /// Puts `people` in the building.
    pub fn set_people(&mut self, people: People) {
        self.people = people;
    }

    /// The people walking through it.
    pub fn people(&self) -> &People {
        &self.people
    }

    /// The first surface along the unit ray from `origin` within `max_m` at scenario time
    /// `t_s`: the building's, or a person's.
    pub fn cast_at(&self, origin: &Point3<f64>, dir: &Vector3<f64>, max_m: f64, t_s: f64) -> Option<Hit> {
        let building = self.cast(origin, dir, max_m);
        let person = self.people.cast(origin, dir, building.map_or(max_m, |h| h.distance_m), t_s);
        person.or(building)
    }

    /// The first surface of the building along the unit ray from `origin` within `max_m`.
    pub fn cast(&self, origin: &Point3<f64>, dir: &Vector3<f64>, max_m: f64) -> Option<Hit> {
        let mut best: Option<(f64, &Quad)> = None;
        for q in &self.quads {
            let limit = best.map_or(max_m, |(t, _)| t);
            if let Some(t) = q.intersect(origin, dir, 1e-9, limit) {
                best = Some((t, q));
            }
        }
        best.map(|(t, q)| Hit { distance_m: t, material: q.material, normal: q.normal() })
    }

    /// True when `p` is inside (or on) a solid other than `except`.
    fn hidden(&self, p: &Point3<f64>, except: Option<usize>) -> bool {
        self.solids.iter().enumerate().any(|(i, s)| Some(i) != except && s.contains(p, 1e-6))
    }

    /// The opaque surfaces sampled evenly, one point per `spacing_m` square (jittered within
    /// its cell, so no grid aliases with the scan lines), leaving out what lies inside
    /// furniture. Independent of any seed: the truth is the truth.
    pub fn truth_cloud(&self, spacing_m: f64) -> Vec<[f32; 3]> {
        let mut rand = Rand::new(0, Stream::TruthCloud);
        let mut points = Vec::new();
        for q in &self.quads {
            if q.material != Material::Opaque {
                continue;
            }
            let nu = (q.u.norm() / spacing_m).ceil().max(1.0) as usize;
            let nv = (q.v.norm() / spacing_m).ceil().max(1.0) as usize;
            for i in 0..nu {
                for j in 0..nv {
                    let a = (i as f64 + rand.uniform()) / nu as f64;
                    let b = (j as f64 + rand.uniform()) / nv as f64;
                    let p = q.point(a, b);
                    if !self.hidden(&p, q.solid) {
                        points.push([p.x as f32, p.y as f32, p.z as f32]);
                    }
                }
            }
        }
        points
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wall_with_door_and_window_casts_as_expected() {
        let mut w = World::new();
        // A wall at y = 2 built from (5, 2) to (−5, 2): its left, the room, is y < 2.
        let openings = [
            Opening { from_m: 4.0, to_m: 5.0, bottom_m: 0.0, top_m: 2.0, fill: Fill::Recess { depth_m: 0.2 } },
            Opening { from_m: 6.0, to_m: 8.0, bottom_m: 1.0, top_m: 2.0, fill: Fill::Glass },
        ];
        w.add_wall(Vector2::new(5.0, 2.0), Vector2::new(-5.0, 2.0), 0.0, 3.0, &openings);
        let o = Point3::new(0.5, 0.0, 1.0); // in front of the door (x ∈ [0, 1])
        let hit = w.cast(&o, &Vector3::y(), 10.0).expect("door");
        assert!((hit.distance_m - 2.2).abs() < 1e-9, "{hit:?}");
        let o = Point3::new(3.0, 0.0, 0.5); // plain wall
        assert!((w.cast(&o, &Vector3::y(), 10.0).expect("wall").distance_m - 2.0).abs() < 1e-9);
        let o = Point3::new(-2.0, 0.0, 1.5); // window (x ∈ [−3, −1])
        assert_eq!(w.cast(&o, &Vector3::y(), 10.0).expect("glass").material, Material::Glass);
        let o = Point3::new(-2.0, 0.0, 0.5); // below the sill
        assert_eq!(w.cast(&o, &Vector3::y(), 10.0).expect("sill").material, Material::Opaque);
        assert!(w.cast(&Point3::new(0.5, 0.0, 1.0), &Vector3::y(), 2.1).is_none(), "beyond range");
    }

    #[test]
    fn truth_cloud_is_even_and_skips_hidden_floor() {
        let mut w = World::new();
        w.add_floor([0.0, 2.0], [0.0, 1.0], 0.0);
        let open = w.truth_cloud(0.05).len();
        assert_eq!(open, 40 * 20);
        w.add_box(Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, 1.0, 0.5));
        let cloud = w.truth_cloud(0.05);
        let floor = cloud.iter().filter(|p| p[2] == 0.0).count();
        assert_eq!(floor, 20 * 20, "the floor under the box and the box's bottom are hidden");
        // The box's top (1 m²) and four sides are sampled.
        let top = cloud.iter().filter(|p| (p[2] - 0.5).abs() < 1e-6).count();
        assert_eq!(top, 400);
        assert_eq!(w.truth_cloud(0.05), cloud, "deterministic");
    }
}
