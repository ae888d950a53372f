//! Static-interval detection for calibration (imu_tk's `staticIntervalsDetector`): a sample
//! is static when the norm of the per-axis accelerometer variance over a centred window is
//! below a threshold; runs of static samples are the intervals.

use nalgebra::Vector3;

/// A run of static samples, `start..end` (end exclusive), as sample indices.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Interval {
    /// First static sample.
    pub start: usize,
    /// One past the last static sample.
    pub end: usize,
}

impl Interval {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.end - self.start
    }

    /// True when the interval holds no sample.
    pub fn is_empty(&self) -> bool {
        self.end <= self.start
    }
}

/// Per-axis variance of `v[range]`.
pub fn variance(v: &[Vector3<f64>]) -> Vector3<f64> {
    if v.is_empty() {
        return Vector3::zeros();
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<Vector3<f64>>() / n;
    v.iter().map(|x| (x - mean).component_mul(&(x - mean))).sum::<Vector3<f64>>() / n
}

/// The norm of the per-axis variance over a window of `2·half + 1` samples centred on each
/// sample (samples closer than `half` to either end get the window clipped to the data).
pub fn windowed_variance_norm(v: &[Vector3<f64>], half: usize) -> Vec<f64> {
    let n = v.len();
    if n == 0 {
        return Vec::new();
    }
    // Prefix sums about the overall mean keep the sums small for raw counts.
    let mean = v.iter().sum::<Vector3<f64>>() / n as f64;
    let mut s1 = Vec::with_capacity(n + 1);
    let mut s2 = Vec::with_capacity(n + 1);
    s1.push(Vector3::zeros());
    s2.push(Vector3::zeros());
    for x in v {
        let d = x - mean;
        let last1 = s1[s1.len() - 1];
        let last2 = s2[s2.len() - 1];
        s1.push(last1 + d);
        s2.push(last2 + d.component_mul(&d));
    }
    (0..n)
        .map(|i| {
            let lo = i.saturating_sub(half);
            let hi = (i + half + 1).min(n);
            let m = (hi - lo) as f64;
            let mu = (s1[hi] - s1[lo]) / m;
            let var = (s2[hi] - s2[lo]) / m - mu.component_mul(&mu);
            var.map(|c| c.max(0.0)).norm()
        })
        .collect()
}

/// Runs of samples whose windowed variance norm is below `threshold`.
pub fn detect(variance_norm: &[f64], threshold: f64) -> Vec<Interval> {
    let mut out = Vec::new();
    let mut start = None;
    for (i, &v) in variance_norm.iter().enumerate() {
        match (v < threshold, start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                out.push(Interval { start: s, end: i });
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        out.push(Interval { start: s, end: variance_norm.len() });
    }
    out
}

/// The central `n` samples of each interval at least `n` long (imu_tk's
/// `extractIntervalsSamples`): the edges of an interval are where the window still saw motion.
pub fn central_parts(intervals: &[Interval], n: usize) -> Vec<Interval> {
    intervals
        .iter()
        .filter(|iv| iv.len() >= n)
        .map(|iv| {
            let start = iv.start + (iv.len() - n) / 2;
            Interval { start, end: start + n }
        })
        .collect()
}

/// Number of distinct directions among unit vectors: greedily clustered, a direction more
/// than `min_angle_rad` from every earlier cluster starts a new one.
pub fn distinct_directions(directions: &[Vector3<f64>], min_angle_rad: f64) -> usize {
    let cos_min = min_angle_rad.cos();
    let mut clusters: Vec<Vector3<f64>> = Vec::new();
    for d in directions {
        if clusters.iter().all(|c| c.dot(d) < cos_min) {
            clusters.push(*d);
        }
    }
    clusters.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_still_runs_between_moves() {
        let mut v = Vec::new();
        for i in 0..300 {
            let moving = (100..150).contains(&i) || (220..240).contains(&i);
            let x = if moving { (i as f64 * 0.7).sin() * 3.0 } else { 0.0 };
            v.push(Vector3::new(x, 0.0, 9.8));
        }
        let var = windowed_variance_norm(&v, 5);
        let iv = detect(&var, 1e-6);
        assert_eq!(iv.len(), 3, "{iv:?}");
        assert_eq!(iv[0].start, 0);
        assert!(iv[0].end >= 94 && iv[0].end <= 100);
        assert_eq!(iv[2].end, 300);
        let central = central_parts(&iv, 50);
        assert_eq!(central.len(), 3);
        assert!(central.iter().all(|c| c.len() == 50));
    }

    #[test]
    fn counts_distinct_directions() {
        let dirs =
            [Vector3::z(), Vector3::z(), Vector3::x(), Vector3::new(0.999, 0.01, 0.0).normalize(), -Vector3::z()];
        assert_eq!(distinct_directions(&dirs, 10f64.to_radians()), 3);
    }
}
