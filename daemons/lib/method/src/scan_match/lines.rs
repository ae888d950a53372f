//! The line a scan point lies on, from its neighbours along the scan: a revolution's
//! points come in beam order, so the points next to it in the array are the candidates,
//! and no search is needed (Censi's PLICP uses the same order).

use nalgebra::Vector2;

/// A point's neighbourhood is a line when its spread across is below this fraction of its
/// spread along (eigenvalue ratio): a corner or a plant is no line to slide along.
const MAX_FLATNESS: f64 = 0.1;

/// The unit normal of each of `points` (in beam order), or `None` where fewer than three
/// points within `radius_m` among the `half_window` before and after it form a line.
/// `normals` is cleared and filled; allocation-free within its capacity.
pub fn normals(points: &[Vector2<f64>], radius_m: f64, half_window: usize, normals: &mut Vec<Option<Vector2<f64>>>) {
    normals.clear();
    let r2 = radius_m * radius_m;
    for (i, p) in points.iter().enumerate() {
        let lo = i.saturating_sub(half_window);
        let hi = (i + half_window + 1).min(points.len());
        let mut n = 0.0;
        let mut mean = Vector2::zeros();
        for q in &points[lo..hi] {
            if (q - p).norm_squared() <= r2 {
                n += 1.0;
                mean += q;
            }
        }
        if n < 3.0 {
            normals.push(None);
            continue;
        }
        mean /= n;
        let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
        for q in &points[lo..hi] {
            if (q - p).norm_squared() <= r2 {
                let d = q - mean;
                sxx += d.x * d.x;
                sxy += d.x * d.y;
                syy += d.y * d.y;
            }
        }
        // Eigenvalues of [[sxx, sxy], [sxy, syy]] in closed form; the line runs along the
        // larger one's axis at angle ½·atan2(2 sxy, sxx − syy).
        let half_trace = 0.5 * (sxx + syy);
        let root = (0.25 * (sxx - syy) * (sxx - syy) + sxy * sxy).sqrt();
        let (large, small) = (half_trace + root, half_trace - root);
        if !(large > 0.0) || small > MAX_FLATNESS * large {
            normals.push(None);
            continue;
        }
        let along = 0.5 * (2.0 * sxy).atan2(sxx - syy);
        normals.push(Some(Vector2::new(-along.sin(), along.cos())));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wall_has_its_normal_and_a_corner_and_a_lone_point_have_none() {
        // A wall along 30°, then a lone point far away, then a right-angle corner.
        let dir = Vector2::new(30f64.to_radians().cos(), 30f64.to_radians().sin());
        let mut points: Vec<Vector2<f64>> = (0..20).map(|k| dir * (0.02 * k as f64)).collect();
        points.push(Vector2::new(10.0, 10.0));
        points.extend((0..6).map(|k| Vector2::new(5.0 + 0.02 * k as f64, 5.0)));
        points.extend((1..6).map(|k| Vector2::new(5.1, 5.0 + 0.02 * k as f64)));
        let mut out = Vec::with_capacity(points.len());
        normals(&points, 0.1, 5, &mut out);
        let n = out[10].expect("on the wall");
        assert!(n.dot(&dir).abs() < 1e-9 && (n.norm() - 1.0).abs() < 1e-12, "{n}");
        assert!(out[20].is_none(), "the lone point");
        assert!(out[26].is_none(), "the corner: {:?}", out[26]);
    }
}
