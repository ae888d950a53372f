//! Rigid point-to-plane ICP: moves a cloud onto a reference (the ground truth) whose
//! normals come from its k nearest neighbours.
//!
//! Each iteration pairs every (subsampled) cloud point with its nearest reference point,
//! drops pairs farther apart than the current stage's distance cap, keeps the closest
//! `trim_ratio` of the rest (a trimmed ICP, as libpointmatcher's TrimmedDistOutlierFilter:
//! the clouds only partly overlap, and parts of the cloud have no counterpart), and solves
//! the linearised point-to-plane least squares for a small rotation and translation. A stage
//! ends when the update is below the thresholds or after `max_iterations`; the next stage
//! tightens the cap, so a far initial guess first moves with the trimmed pairs alone and the
//! final fit rests on close pairs only.

use std::num::NonZeroUsize;

use nalgebra::{Isometry3, Matrix6, Point3, Translation3, UnitQuaternion, Vector3, Vector6};

use crate::kdtree::{Tree, TreeError};
use crate::normals;

/// How ICP runs.
#[derive(Debug, Clone, PartialEq)]
pub struct IcpSettings {
    /// The correspondence distance cap of each stage, m, loosest first (∞: no cap).
    pub max_distance_schedule_m: Vec<f64>,
    /// Fraction of the (capped) pairs kept, closest first.
    pub trim_ratio: f64,
    /// Iteration limit per stage.
    pub max_iterations: usize,
    /// A stage has converged when the rotation update is below this, rad ...
    pub min_rotation_step_rad: f64,
    /// ... and the translation update below this, m.
    pub min_translation_step_m: f64,
    /// At most this many cloud points take part (evenly strided); all are evaluated later.
    pub max_points: usize,
    /// Neighbours for the reference's normals.
    pub normal_neighbours: usize,
    /// The reference is thinned to one point (the centroid) per cube of this size before
    /// ICP, m (0: not thinned). A dense ground truth makes every nearest-neighbour query
    /// search many points for nothing: at 2 cm spacing a query 30 cm off a surface looks at
    /// hundreds. Deviations are still measured against the full reference.
    pub reference_voxel_m: f64,
}

impl Default for IcpSettings {
    fn default() -> Self {
        Self {
            max_distance_schedule_m: vec![f64::INFINITY, 1.0, 0.5],
            trim_ratio: 0.75,
            max_iterations: 30,
            min_rotation_step_rad: 1e-4,
            min_translation_step_m: 1e-4,
            max_points: 30_000,
            normal_neighbours: 10,
            reference_voxel_m: 0.05,
        }
    }
}

/// The reference cloud as ICP uses it (thinned, indexed), with normals computed as they
/// are needed.
#[derive(Debug)]
pub struct Reference {
    points: Vec<[f64; 3]>,
    tree: Tree,
    normals: Vec<Option<Vector3<f64>>>,
    k: NonZeroUsize,
}

/// One point per occupied cube of side `voxel_m`: the centroid of the points in it (which
/// stays on a plane the points lie on). Deterministic: cubes in key order.
pub fn voxel_thin(points: &[[f64; 3]], voxel_m: f64) -> Vec<[f64; 3]> {
    if voxel_m.is_nan() || voxel_m <= 0.0 {
        return points.to_vec();
    }
    let mut keyed: Vec<([i64; 3], usize)> =
        points.iter().enumerate().map(|(i, p)| (p.map(|c| (c / voxel_m).floor() as i64), i)).collect();
    keyed.sort_unstable();
    let mut out = Vec::new();
    let mut i = 0;
    while i < keyed.len() {
        let k = keyed[i].0;
        let (mut sum, mut n) = ([0.0; 3], 0.0);
        while i < keyed.len() && keyed[i].0 == k {
            let p = points[keyed[i].1];
            for c in 0..3 {
                sum[c] += p[c];
            }
            n += 1.0;
            i += 1;
        }
        out.push(sum.map(|s| s / n));
    }
    out
}

impl Reference {
    /// Thins `points` to `voxel_m` (0: keeps them all) and indexes them.
    pub fn new(points: &[[f64; 3]], voxel_m: f64, normal_neighbours: usize) -> Result<Self, TreeError> {
        let points = voxel_thin(points, voxel_m);
        let tree = Tree::new(&points)?;
        let k = NonZeroUsize::new(normal_neighbours.max(3)).unwrap_or(NonZeroUsize::MIN);
        let n = points.len();
        Ok(Self { points, tree, normals: vec![None; n], k })
    }

    /// The tree over the (thinned) reference.
    pub fn tree(&self) -> &Tree {
        &self.tree
    }

    /// The (thinned) reference points.
    pub fn points(&self) -> &[[f64; 3]] {
        &self.points
    }

    /// Makes sure the normals of `indices` are known (a large ground truth needs normals
    /// only where the cloud is).
    fn ensure_normals(&mut self, indices: &[usize]) {
        let mut missing: Vec<usize> = indices.iter().copied().filter(|&i| self.normals[i].is_none()).collect();
        missing.sort_unstable();
        missing.dedup();
        if missing.is_empty() {
            return;
        }
        let queries: Vec<[f64; 3]> = missing.iter().map(|&i| self.points[i]).collect();
        // The neighbourhoods come from the full reference, the queries only where needed.
        let found = normals::estimate_at(&self.points, &self.tree, &queries, self.k);
        for (&i, (n, _)) in missing.iter().zip(found) {
            self.normals[i] = Some(n);
        }
    }
}

/// What ICP found.
#[derive(Debug, Clone, PartialEq)]
pub struct Registration {
    /// Moves cloud points onto the reference.
    pub reference_from_cloud: Isometry3<f64>,
    /// Iterations run, all stages.
    pub iterations: usize,
    /// RMS point-to-plane residual of the kept pairs at the end, m.
    pub rmse_m: f64,
    /// Pairs kept in the last iteration.
    pub pairs: usize,
}

/// Registers `cloud` onto `reference`, starting from `initial`.
pub fn register(
    cloud: &[[f64; 3]],
    reference: &mut Reference,
    initial: Isometry3<f64>,
    settings: &IcpSettings,
) -> Registration {
    let stride = cloud.len().div_ceil(settings.max_points.max(1)).max(1);
    let source: Vec<Point3<f64>> = cloud.iter().step_by(stride).map(|p| Point3::from(*p)).collect();
    let mut transform = initial;
    let mut iterations = 0;
    let (mut rmse_m, mut pairs) = (f64::NAN, 0);
    let mut moved: Vec<[f64; 3]> = Vec::with_capacity(source.len());
    for &cap in &settings.max_distance_schedule_m {
        for _ in 0..settings.max_iterations {
            iterations += 1;
            moved.clear();
            moved.extend(source.iter().map(|p| {
                let q = transform * p;
                [q.x, q.y, q.z]
            }));
            let nearest = reference.tree().nearest_all(&moved);
            let mut kept: Vec<(usize, usize, f64)> =
                nearest.iter().enumerate().filter(|(_, (_, d))| *d <= cap).map(|(i, &(j, d))| (i, j, d)).collect();
            let keep = ((kept.len() as f64) * settings.trim_ratio).round() as usize;
            if keep < 6 {
                return Registration { reference_from_cloud: transform, iterations, rmse_m, pairs: keep };
            }
            kept.select_nth_unstable_by(keep - 1, |a, b| a.2.total_cmp(&b.2));
            kept.truncate(keep);
            let targets: Vec<usize> = kept.iter().map(|k| k.1).collect();
            reference.ensure_normals(&targets);
            let (mut h, mut g, mut sq) = (Matrix6::<f64>::zeros(), Vector6::<f64>::zeros(), 0.0);
            for &(i, j, _) in &kept {
                let Some(n) = reference.normals[j] else { continue };
                let p = Vector3::from(moved[i]);
                let r = n.dot(&(p - Vector3::from(reference.points[j])));
                let c = p.cross(&n);
                let jac = Vector6::new(c.x, c.y, c.z, n.x, n.y, n.z);
                h += jac * jac.transpose();
                g += jac * r;
                sq += r * r;
            }
            rmse_m = (sq / keep as f64).sqrt();
            pairs = keep;
            let Some(step) = h.cholesky().map(|c| c.solve(&(-g))) else {
                return Registration { reference_from_cloud: transform, iterations, rmse_m, pairs };
            };
            let rotation = Vector3::new(step[0], step[1], step[2]);
            let translation = Vector3::new(step[3], step[4], step[5]);
            let delta =
                Isometry3::from_parts(Translation3::from(translation), UnitQuaternion::from_scaled_axis(rotation));
            transform = delta * transform;
            if rotation.norm() < settings.min_rotation_step_rad && translation.norm() < settings.min_translation_step_m
            {
                break;
            }
        }
    }
    Registration { reference_from_cloud: transform, iterations, rmse_m, pairs }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thinning_keeps_one_centroid_per_cube() {
        let points = vec![[0.01, 0.01, 0.0], [0.03, 0.03, 0.0], [0.07, 0.0, 0.0], [-0.01, 0.0, 0.0]];
        let thin = voxel_thin(&points, 0.05);
        assert_eq!(thin, vec![[-0.01, 0.0, 0.0], [0.02, 0.02, 0.0], [0.07, 0.0, 0.0]]);
        assert_eq!(voxel_thin(&points, 0.0), points);
    }

    /// Three walls and a floor: a shape that fixes all six degrees of freedom.
    fn room() -> Vec<[f64; 3]> {
        let mut p = Vec::new();
        for i in 0..60 {
            for j in 0..40 {
                let (a, b) = (i as f64 * 0.1, j as f64 * 0.1);
                p.push([a, b, 0.0]);
                p.push([a, 0.0, b * 0.7]);
                p.push([0.0, a * 0.66, b * 0.7]);
                p.push([a, 4.0 + 0.3 * a, b * 0.7]);
            }
        }
        p
    }

    #[test]
    fn recovers_a_known_motion() {
        let truth = room();
        let moved_by = Isometry3::new(Vector3::new(0.3, -0.2, 0.1), Vector3::new(0.02, -0.03, 0.08));
        let cloud: Vec<[f64; 3]> =
            truth.iter().map(|p| (moved_by * Point3::from(*p)).coords.into()).collect::<Vec<[f64; 3]>>();
        let mut reference = Reference::new(&truth, 0.0, 10).expect("reference");
        let settings = IcpSettings { trim_ratio: 1.0, ..IcpSettings::default() };
        let r = register(&cloud, &mut reference, Isometry3::identity(), &settings);
        let error = r.reference_from_cloud * moved_by;
        assert!(error.translation.vector.norm() < 1e-6, "{error}");
        assert!(error.rotation.angle() < 1e-7, "{error}");
    }
}
