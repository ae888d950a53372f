//! Surface normals from the k nearest neighbours: the direction of least spread of each
//! neighbourhood (the smallest eigenvector of its covariance).

use std::num::NonZeroUsize;

use nalgebra::{Matrix3, SymmetricEigen, Vector3};

use crate::kdtree::Tree;

/// The unit normal at each point of `points` from its `k` nearest neighbours (itself
/// included), and how planar the neighbourhood is (1 − λ_min / λ_mid: 1 for a plane, 0 for
/// a blob or a line, where the normal means little). Sign arbitrary.
pub fn estimate(points: &[[f64; 3]], tree: &Tree, k: NonZeroUsize) -> Vec<(Vector3<f64>, f64)> {
    estimate_at(points, tree, points, k)
}

/// [`estimate`] at `queries` only, from neighbourhoods in `points` (indexed by `tree`).
pub fn estimate_at(
    points: &[[f64; 3]],
    tree: &Tree,
    queries: &[[f64; 3]],
    k: NonZeroUsize,
) -> Vec<(Vector3<f64>, f64)> {
    let chunks = std::thread::available_parallelism().map_or(1, |n| n.get()).max(1);
    let per = queries.len().div_ceil(chunks).max(1);
    let mut out = vec![(Vector3::z(), 0.0); queries.len()];
    std::thread::scope(|scope| {
        for (block, slots) in queries.chunks(per).zip(out.chunks_mut(per)) {
            scope.spawn(move || {
                let mut neighbours = Vec::with_capacity(k.get());
                for (p, slot) in block.iter().zip(slots.iter_mut()) {
                    tree.nearest_k(p, k, &mut neighbours);
                    *slot = normal_of(points, &neighbours);
                }
            });
        }
    });
    out
}

fn normal_of(points: &[[f64; 3]], neighbours: &[(usize, f64)]) -> (Vector3<f64>, f64) {
    if neighbours.len() < 3 {
        return (Vector3::z(), 0.0);
    }
    let n = neighbours.len() as f64;
    let centre: Vector3<f64> = neighbours.iter().map(|&(i, _)| Vector3::from(points[i])).sum::<Vector3<f64>>() / n;
    let mut cov = Matrix3::zeros();
    for &(i, _) in neighbours {
        let d = Vector3::from(points[i]) - centre;
        cov += d * d.transpose();
    }
    let eig = SymmetricEigen::new(cov / n);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let normal = eig.eigenvectors.column(order[0]).into_owned();
    let (l0, l1) = (eig.eigenvalues[order[0]].max(0.0), eig.eigenvalues[order[1]].max(0.0));
    let planarity = if l1 > 0.0 { 1.0 - l0 / l1 } else { 0.0 };
    let norm = normal.norm();
    if norm > 0.0 && norm.is_finite() { (normal / norm, planarity) } else { (Vector3::z(), 0.0) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plane_normals_are_perpendicular_to_it() {
        let mut points = Vec::new();
        for i in 0..30 {
            for j in 0..30 {
                let (x, y) = (i as f64 * 0.1, j as f64 * 0.1);
                points.push([x, y, 0.5 * x - 0.2 * y + 1.0]);
            }
        }
        let tree = Tree::new(&points).expect("tree");
        let normals = estimate(&points, &tree, NonZeroUsize::new(10).expect("10"));
        let expected = Vector3::new(-0.5, 0.2, 1.0).normalize();
        for (n, planarity) in normals {
            assert!(n.dot(&expected).abs() > 1.0 - 1e-9, "{n}");
            assert!(planarity > 0.99);
        }
    }
}
