//! Each point's distance to its nearest ground-truth point, and the figures the paper gives
//! of them (percentiles, a histogram).

use nalgebra::{Isometry3, Point3};

use crate::kdtree::Tree;

/// The distance of every point of `cloud`, moved by `reference_from_cloud`, to its nearest
/// point of the reference, m, in cloud order.
pub fn nearest_distances(cloud: &[[f64; 3]], reference_from_cloud: &Isometry3<f64>, reference: &Tree) -> Vec<f64> {
    let moved = transform(cloud, reference_from_cloud);
    reference.nearest_all(&moved).into_iter().map(|(_, d)| d).collect()
}

/// `cloud` moved by `t`.
pub fn transform(cloud: &[[f64; 3]], t: &Isometry3<f64>) -> Vec<[f64; 3]> {
    cloud
        .iter()
        .map(|p| {
            let q = t * Point3::from(*p);
            [q.x, q.y, q.z]
        })
        .collect()
}

/// The deviation below which 50, 70, 90 and 95 % of the points lie, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 70th percentile (the paper: 9.77 cm).
    pub p70: f64,
    /// 90th percentile (the paper: 21.46 cm).
    pub p90: f64,
    /// 95th percentile.
    pub p95: f64,
}

/// The `q`-quantile (0..1) of ascending `sorted`, linearly interpolated between ranks (as
/// numpy's default), NaN when empty.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let pos = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

impl Percentiles {
    /// The percentiles of `deviations` (any order).
    pub fn of(deviations: &[f64]) -> Self {
        let mut sorted = deviations.to_vec();
        sorted.sort_by(f64::total_cmp);
        Self {
            p50: quantile(&sorted, 0.5),
            p70: quantile(&sorted, 0.7),
            p90: quantile(&sorted, 0.9),
            p95: quantile(&sorted, 0.95),
        }
    }
}

/// Counts of deviations in `bins` equal bins over `[0, max_m)`; the last bin also takes
/// everything beyond.
pub fn histogram(deviations: &[f64], max_m: f64, bins: usize) -> Vec<u64> {
    let mut counts = vec![0u64; bins.max(1)];
    let last = counts.len() - 1;
    for &d in deviations {
        let b = if max_m > 0.0 { ((d / max_m) * counts.len() as f64).floor() } else { 0.0 };
        counts[(b.max(0.0) as usize).min(last)] += 1;
    }
    counts
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate_like_numpy() {
        let v: Vec<f64> = (1..=10).map(f64::from).collect();
        // numpy.percentile(range(1, 11), [50, 70, 90, 95]) = 5.5, 7.3, 9.1, 9.55
        let p = Percentiles::of(&v);
        assert!((p.p50 - 5.5).abs() < 1e-12 && (p.p70 - 7.3).abs() < 1e-12);
        assert!((p.p90 - 9.1).abs() < 1e-12 && (p.p95 - 9.55).abs() < 1e-12);
        assert!(quantile(&[], 0.5).is_nan());
    }

    #[test]
    fn histogram_counts_and_clips() {
        assert_eq!(histogram(&[0.0, 0.05, 0.15, 0.19, 5.0], 0.2, 2), vec![2, 3]);
    }
}
