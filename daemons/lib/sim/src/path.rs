//! A walking path on the floor plan: straight lines joined by smooth turns, parametrised by
//! arc length, with the position and heading as jets of a jet arc length.
//!
//! A turn's heading follows a quintic smoothstep along its length, so the curvature rises
//! from zero and falls back to zero (no jump as at a line–circle junction): the heading rate
//! is continuous, and so is the velocity of anything offset sideways from the path (the
//! walker's sway), which an IMU must see as a finite acceleration.

use nalgebra::Vector2;

use crate::jet::{Jet, SMOOTHSTEP5};

/// Five-point Gauss–Legendre nodes and weights on [−1, 1].
const GL_X: [f64; 5] =
    [0.0, -0.538_469_310_105_683_1, 0.538_469_310_105_683_1, -0.906_179_845_938_664, 0.906_179_845_938_664];
const GL_W: [f64; 5] = [
    0.568_888_888_888_888_9,
    0.478_628_670_499_366_5,
    0.478_628_670_499_366_5,
    0.236_926_885_056_189_1,
    0.236_926_885_056_189_1,
];

/// One piece of a path.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Segment {
    /// From `start` in the unit direction at angle `heading`.
    Line { start: Vector2<f64>, heading: f64, length: f64 },
    /// From `start`, heading `heading + angle · S(u / length)` at arc length `u`.
    Turn { start: Vector2<f64>, heading: f64, angle: f64, length: f64 },
}

impl Segment {
    fn length(&self) -> f64 {
        match *self {
            Segment::Line { length, .. } | Segment::Turn { length, .. } => length,
        }
    }
}

/// A path of lines and turns, continuous in position, heading and curvature.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    segments: Vec<Segment>,
    starts: Vec<f64>,
    length: f64,
}

/// Where a path is at one arc length, as jets (so velocity and acceleration follow).
#[derive(Debug, Clone, Copy)]
pub struct PathPoint {
    /// x on the floor plan, m.
    pub x: Jet,
    /// y on the floor plan, m.
    pub y: Jet,
    /// Direction of travel, rad from +x counter-clockwise.
    pub heading: Jet,
}

/// Heading of a turn at `u` along it, and its first and second derivative in `u`.
fn turn_heading(heading: f64, angle: f64, length: f64, u: f64) -> (f64, f64, f64) {
    let x = Jet::new(u / length, 1.0 / length, 0.0).poly(&SMOOTHSTEP5);
    (heading + angle * x.v, angle * x.d1, angle * x.d2)
}

/// `∫₀ᵘ (cos θ, sin θ)` along a turn, by composite Gauss–Legendre quadrature (panels of at
/// most 0.2 m: exact to rounding for these smooth integrands).
fn turn_offset(heading: f64, angle: f64, length: f64, u: f64) -> Vector2<f64> {
    if u <= 0.0 {
        return Vector2::zeros();
    }
    let panels = (u / 0.2).ceil().max(1.0) as usize;
    let h = u / panels as f64;
    let mut sum = Vector2::zeros();
    for k in 0..panels {
        let mid = (k as f64 + 0.5) * h;
        for (x, w) in GL_X.iter().zip(GL_W) {
            let (theta, _, _) = turn_heading(heading, angle, length, mid + 0.5 * h * x);
            sum += Vector2::new(theta.cos(), theta.sin()) * (w * 0.5 * h);
        }
    }
    sum
}

impl Path {
    /// A polyline through `waypoints` whose corners are replaced by smooth turns as long as
    /// a circular arc of `turn_radius` would be (the curvature peaks at 1.875 / radius).
    /// Adjacent waypoints must be further apart than the turns need.
    pub fn rounded_polyline(waypoints: &[Vector2<f64>], turn_radius: f64) -> Path {
        let mut segments = Vec::new();
        let mut cursor = waypoints[0];
        for i in 1..waypoints.len() {
            let a = waypoints[i - 1];
            let b = waypoints[i];
            let dir = (b - a).normalize();
            let heading = dir.y.atan2(dir.x);
            if i + 1 < waypoints.len() {
                let next = (waypoints[i + 1] - b).normalize();
                let angle = dir.perp(&next).atan2(dir.dot(&next));
                if angle.abs() < 1e-9 {
                    continue;
                }
                let length = turn_radius * angle.abs();
                // The turn's chord in the incoming direction's frame, and the distances from
                // its start to the corner and from the corner to its end (equal: the heading
                // profile is symmetric).
                let d = turn_offset(0.0, angle, length, length);
                let cut = d.y / angle.sin();
                let before = d.x - cut * angle.cos();
                let line_end = b - dir * before;
                segments.push(Segment::Line { start: cursor, heading, length: (line_end - cursor).norm() });
                segments.push(Segment::Turn { start: line_end, heading, angle, length });
                cursor = b + next * cut;
            } else {
                segments.push(Segment::Line { start: cursor, heading, length: (b - cursor).norm() });
            }
        }
        Self::from_segments(segments)
    }

    fn from_segments(segments: Vec<Segment>) -> Path {
        let mut starts = Vec::with_capacity(segments.len());
        let mut s = 0.0;
        for seg in &segments {
            starts.push(s);
            s += seg.length();
        }
        Path { segments, starts, length: s }
    }

    /// Total length, m.
    pub fn length(&self) -> f64 {
        self.length
    }

    /// The point at arc length `s`. Before the start and after the end the first and last
    /// segments continue (a walker's surge may reach a few millimetres past either end).
    pub fn at(&self, s: Jet) -> PathPoint {
        let i = self.starts.partition_point(|&st| st <= s.v).saturating_sub(1);
        let u = s.v - self.starts[i];
        match self.segments[i] {
            Segment::Line { start, heading, .. } => {
                let local = Jet { v: u, ..s };
                let (sh, ch) = heading.sin_cos();
                PathPoint {
                    x: local.scale(ch).offset(start.x),
                    y: local.scale(sh).offset(start.y),
                    heading: Jet::constant(heading),
                }
            }
            Segment::Turn { start, heading, angle, length } => {
                let (theta, dtheta, ddtheta) = turn_heading(heading, angle, length, u.clamp(0.0, length));
                let p = start + turn_offset(heading, angle, length, u.clamp(0.0, length));
                let (st, ct) = theta.sin_cos();
                // Chain rule: p' = (cos θ, sin θ), p'' = θ' (−sin θ, cos θ) in arc length.
                let compose = |value: f64, d: f64, dd: f64| Jet::new(value, d * s.d1, dd * s.d1 * s.d1 + d * s.d2);
                PathPoint {
                    x: compose(p.x, ct, -st * dtheta),
                    y: compose(p.y, st, ct * dtheta),
                    heading: compose(theta, dtheta, ddtheta),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn corner() -> Path {
        Path::rounded_polyline(&[Vector2::new(0.0, 0.0), Vector2::new(10.0, 0.0), Vector2::new(10.0, 5.0)], 1.0)
    }

    #[test]
    fn turn_is_continuous_and_ends_on_the_next_leg() {
        let p = corner();
        let mut last = p.at(Jet::time(0.0));
        let n = 4000;
        for k in 1..=n {
            let s = p.length() * k as f64 / n as f64;
            let q = p.at(Jet::new(s, 1.0, 0.0));
            let step = ((q.x.v - last.x.v).powi(2) + (q.y.v - last.y.v).powi(2)).sqrt();
            assert!(step < 1.0001 * p.length() / n as f64, "jump at s = {s}");
            assert!(((q.x.d1).powi(2) + (q.y.d1).powi(2) - 1.0).abs() < 1e-12, "unit speed");
            assert!((q.heading.v.cos() - q.x.d1).abs() < 1e-12 && (q.heading.v.sin() - q.y.d1).abs() < 1e-12);
            // Curvature is continuous: it changes by at most |κ'| ≈ 3.7 /m² × 3.5 mm between
            // neighbouring samples (a line–circle junction would jump by 1 /m).
            assert!((q.heading.d1 - last.heading.d1).abs() < 0.02, "curvature jump at s = {s}");
            last = q;
        }
        assert!((last.x.v - 10.0).abs() < 1e-9 && (last.y.v - 5.0).abs() < 1e-9, "{} {}", last.x.v, last.y.v);
        assert!((last.heading.v - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn derivatives_match_finite_differences_in_the_turn() {
        let p = corner();
        let h = 1e-5;
        for s in [8.6, 9.0, 9.5, 10.1, 10.4] {
            let (a, b, c) = (p.at(Jet::time(s - h)), p.at(Jet::time(s)), p.at(Jet::time(s + h)));
            assert!(((c.x.v - a.x.v) / (2.0 * h) - b.x.d1).abs() < 1e-8, "x' at {s}");
            assert!(((c.y.v - a.y.v) / (2.0 * h) - b.y.d1).abs() < 1e-8, "y' at {s}");
            assert!(((c.x.d1 - a.x.d1) / (2.0 * h) - b.x.d2).abs() < 1e-6, "x'' at {s}");
            assert!(((c.heading.d1 - a.heading.d1) / (2.0 * h) - b.heading.d2).abs() < 1e-6, "θ'' at {s}");
        }
    }
}
