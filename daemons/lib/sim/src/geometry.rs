//! Planar rectangles and boxes, and the ray casting the LiDAR model does on them.

use nalgebra::{Point3, Vector3};

/// How a surface answers a laser.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Material {
    /// Walls, floor, furniture: a diffuse return.
    Opaque,
    /// Window glass: stops the ray (nothing behind it is seen) and returns nothing.
    Glass,
}

/// A rectangle `origin + a u + b v`, `a, b ∈ [0, 1]`, with `u ⟂ v`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quad {
    /// One corner, m.
    pub origin: Point3<f64>,
    /// First edge from the corner, m.
    pub u: Vector3<f64>,
    /// Second edge from the corner, m (perpendicular to `u`).
    pub v: Vector3<f64>,
    /// What it is made of.
    pub material: Material,
    /// The solid this face bounds, if any (its own faces are not hidden by it).
    pub(crate) solid: Option<usize>,
    normal: Vector3<f64>,
    uu: f64,
    vv: f64,
}

/// An axis-aligned box volume: the inside of furniture and pillars.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Solid {
    /// Lowest corner, m.
    pub min: Point3<f64>,
    /// Highest corner, m.
    pub max: Point3<f64>,
}

/// Where a ray met a surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the (unit) ray, m.
    pub distance_m: f64,
    /// The surface's material.
    pub material: Material,
    /// Unit normal of the surface (either side).
    pub normal: Vector3<f64>,
}

impl Quad {
    /// A rectangle from a corner and two perpendicular edges.
    pub fn new(origin: Point3<f64>, u: Vector3<f64>, v: Vector3<f64>, material: Material) -> Self {
        debug_assert!(u.dot(&v).abs() < 1e-9 * u.norm() * v.norm(), "edges must be perpendicular");
        Self {
            origin,
            u,
            v,
            material,
            solid: None,
            normal: u.cross(&v).normalize(),
            uu: u.norm_squared(),
            vv: v.norm_squared(),
        }
    }

    /// Area, m².
    pub fn area(&self) -> f64 {
        (self.uu * self.vv).sqrt()
    }

    /// The point at `(a, b)` in edge coordinates.
    pub fn point(&self, a: f64, b: f64) -> Point3<f64> {
        self.origin + self.u * a + self.v * b
    }

    /// Distance along the unit ray `origin + t dir` to this rectangle, if it is hit in
    /// `(min_t, max_t)`.
    #[inline]
    pub fn intersect(&self, origin: &Point3<f64>, dir: &Vector3<f64>, min_t: f64, max_t: f64) -> Option<f64> {
        let denom = self.normal.dot(dir);
        if denom.abs() < 1e-12 {
            return None;
        }
        let t = self.normal.dot(&(self.origin - origin)) / denom;
        if !(t > min_t && t < max_t) {
            return None;
        }
        let p = origin + dir * t - self.origin;
        let a = p.dot(&self.u) / self.uu;
        let b = p.dot(&self.v) / self.vv;
        ((0.0..=1.0).contains(&a) && (0.0..=1.0).contains(&b)).then_some(t)
    }

    /// Unit normal (`u × v`).
    pub fn normal(&self) -> Vector3<f64> {
        self.normal
    }
}

impl Solid {
    /// True when `p` lies inside or on the box, grown by `margin`.
    pub fn contains(&self, p: &Point3<f64>, margin: f64) -> bool {
        (0..3).all(|k| p[k] >= self.min[k] - margin && p[k] <= self.max[k] + margin)
    }

    /// The six faces, outward normals.
    pub(crate) fn faces(&self, solid: usize) -> [Quad; 6] {
        let (a, b) = (self.min, self.max);
        let d = b - a;
        let (x, y, z) = (Vector3::new(d.x, 0.0, 0.0), Vector3::new(0.0, d.y, 0.0), Vector3::new(0.0, 0.0, d.z));
        let mut faces = [
            Quad::new(a, y, x, Material::Opaque),     // bottom, −z
            Quad::new(a + z, x, y, Material::Opaque), // top, +z
            Quad::new(a, x, z, Material::Opaque),     // −y
            Quad::new(a + y, z, x, Material::Opaque), // +y
            Quad::new(a, z, y, Material::Opaque),     // −x
            Quad::new(a + x, y, z, Material::Opaque), // +x
        ];
        for f in &mut faces {
            f.solid = Some(solid);
        }
        faces
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_hits_rectangle_inside_and_misses_outside() {
        let q = Quad::new(
            Point3::new(2.0, -1.0, -1.0),
            Vector3::new(0.0, 2.0, 0.0),
            Vector3::new(0.0, 0.0, 2.0),
            Material::Opaque,
        );
        let o = Point3::origin();
        let t = q.intersect(&o, &Vector3::x(), 0.0, f64::INFINITY).expect("hit");
        assert!((t - 2.0).abs() < 1e-12);
        let slanted = Vector3::new(1.0, 0.4, 0.0).normalize();
        let t = q.intersect(&o, &slanted, 0.0, f64::INFINITY).expect("hit");
        assert!((t - 2.0 / slanted.x).abs() < 1e-12);
        assert!(q.intersect(&o, &Vector3::new(1.0, 0.6, 0.0).normalize(), 0.0, f64::INFINITY).is_none());
        assert!(q.intersect(&o, &-Vector3::x(), 0.0, f64::INFINITY).is_none());
        assert!(q.intersect(&o, &Vector3::x(), 0.0, 1.5).is_none());
    }

    #[test]
    fn box_faces_point_outwards() {
        let s = Solid { min: Point3::new(0.0, 0.0, 0.0), max: Point3::new(1.0, 2.0, 3.0) };
        let centre = Point3::new(0.5, 1.0, 1.5);
        for f in s.faces(0) {
            let face_centre = f.point(0.5, 0.5);
            assert!(f.normal().dot(&(face_centre - centre)) > 0.0, "{f:?}");
        }
        assert!(s.contains(&centre, 0.0));
        assert!(!s.contains(&Point3::new(1.1, 1.0, 1.0), 0.05));
    }
}
