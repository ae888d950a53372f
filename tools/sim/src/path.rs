//! A walking path on the floor plan: straight lines joined by circular arcs, parametrised
//! by arc length, with the position and heading as jets of a jet arc length.

use nalgebra::Vector2;

use crate::jet::Jet;

/// One piece of a path.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Segment {
    /// From `start` in the unit direction at angle `heading`.
    Line { start: Vector2<f64>, heading: f64, length: f64 },
    /// Around `center` with `radius`, starting at polar angle `start_angle`, turning left
    /// (`turn = +1`) or right (`−1`).
    Arc { center: Vector2<f64>, radius: f64, start_angle: f64, turn: f64, length: f64 },
}

impl Segment {
    fn length(&self) -> f64 {
        match *self {
            Segment::Line { length, .. } | Segment::Arc { length, .. } => length,
        }
    }
}

/// A path of lines and arcs, continuous in position and heading.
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

impl Path {
    /// A polyline through `waypoints` whose corners are rounded with `corner_radius` (each
    /// corner's arc is tangent to both legs). Adjacent waypoints must be further apart than
    /// the roundings need.
    pub fn rounded_polyline(waypoints: &[Vector2<f64>], corner_radius: f64) -> Path {
        let mut segments = Vec::new();
        let mut cursor = waypoints[0];
        for i in 1..waypoints.len() {
            let a = waypoints[i - 1];
            let b = waypoints[i];
            let dir = (b - a).normalize();
            let heading = dir.y.atan2(dir.x);
            if i + 1 < waypoints.len() {
                let next = (waypoints[i + 1] - b).normalize();
                let turn_angle = dir.perp(&next).atan2(dir.dot(&next));
                let cut = corner_radius * (turn_angle.abs() / 2.0).tan();
                let line_end = b - dir * cut;
                segments.push(Segment::Line { start: cursor, heading, length: (line_end - cursor).norm() });
                if turn_angle.abs() > 1e-9 {
                    let turn = turn_angle.signum();
                    let normal = Vector2::new(-dir.y, dir.x) * turn;
                    let center = line_end + normal * corner_radius;
                    let start_angle = (line_end - center).y.atan2((line_end - center).x);
                    segments.push(Segment::Arc {
                        center,
                        radius: corner_radius,
                        start_angle,
                        turn,
                        length: corner_radius * turn_angle.abs(),
                    });
                }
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
        let local = Jet { v: s.v - self.starts[i], ..s };
        match self.segments[i] {
            Segment::Line { start, heading, .. } => {
                let (sh, ch) = heading.sin_cos();
                PathPoint {
                    x: local.scale(ch).offset(start.x),
                    y: local.scale(sh).offset(start.y),
                    heading: Jet::constant(heading),
                }
            }
            Segment::Arc { center, radius, start_angle, turn, .. } => {
                let angle = local.scale(turn / radius).offset(start_angle);
                PathPoint {
                    x: angle.cos().scale(radius).offset(center.x),
                    y: angle.sin().scale(radius).offset(center.y),
                    heading: angle.offset(turn * std::f64::consts::FRAC_PI_2),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounded_corner_is_continuous_and_turns_ninety_degrees() {
        let p = Path::rounded_polyline(&[Vector2::new(0.0, 0.0), Vector2::new(10.0, 0.0), Vector2::new(10.0, 5.0)], 1.0);
        let expected = 9.0 + std::f64::consts::FRAC_PI_2 + 4.0;
        assert!((p.length() - expected).abs() < 1e-12, "{}", p.length());
        let mut last = p.at(Jet::time(0.0));
        let n = 2000;
        for k in 1..=n {
            let s = p.length() * k as f64 / n as f64;
            let q = p.at(Jet::new(s, 1.0, 0.0));
            let step = ((q.x.v - last.x.v).powi(2) + (q.y.v - last.y.v).powi(2)).sqrt();
            assert!(step < 1.01 * p.length() / n as f64, "jump at s = {s}");
            // Unit speed along the path.
            assert!(((q.x.d1).powi(2) + (q.y.d1).powi(2) - 1.0).abs() < 1e-12);
            // The heading is the direction of travel.
            assert!((q.heading.v.cos() - q.x.d1).abs() < 1e-9 && (q.heading.v.sin() - q.y.d1).abs() < 1e-9);
            last = q;
        }
        assert!((last.x.v - 10.0).abs() < 1e-9 && (last.y.v - 5.0).abs() < 1e-9);
        assert!((last.heading.v - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }
}
