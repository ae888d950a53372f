//! Trajectories (`t_s,x,y,z,qw,qx,qy,qz`) and how far an estimate is from the truth: the
//! absolute trajectory error after the best rigid alignment, and the drift at the end when
//! both start from the same pose.

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};

/// A trajectory file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum TrajectoryError {
    /// The OS refused.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A line that is not `t_s,x,y,z,qw,qx,qy,qz`.
    #[error("{}:{line}: {reason}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// Line number, from 1.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// Too few poses, or the estimate and the truth do not overlap in time.
    #[error("{0}")]
    Unusable(String),
}

/// Poses in time order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trajectory {
    /// Times, s, non-decreasing.
    pub t_s: Vec<f64>,
    /// Positions, m.
    pub position: Vec<Vector3<f64>>,
    /// Orientations, `world_from_body`.
    pub orientation: Vec<UnitQuaternion<f64>>,
}

/// Reads a trajectory CSV; a header line is optional.
pub fn read_trajectory(path: &Path) -> Result<Trajectory, TrajectoryError> {
    let text =
        std::fs::read_to_string(path).map_err(|source| TrajectoryError::Io { path: path.to_path_buf(), source })?;
    let mut out = Trajectory::default();
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let values: Result<Vec<f64>, _> = fields.iter().map(|f| f.parse::<f64>()).collect();
        let err = |reason: String| TrajectoryError::Format { path: path.to_path_buf(), line: line_no, reason };
        let values = match values {
            Ok(v) => v,
            Err(_) if out.t_s.is_empty() && fields.first().is_some_and(|f| f.starts_with('t')) => continue, // header
            Err(e) => return Err(err(format!("not a number: {e}"))),
        };
        if values.len() != 8 {
            return Err(err(format!("{} columns, want 8 (t_s,x,y,z,qw,qx,qy,qz)", values.len())));
        }
        if !values.iter().all(|v| v.is_finite()) {
            return Err(err("a value is not finite".into()));
        }
        if out.t_s.last().is_some_and(|&last| values[0] < last) {
            return Err(err(format!("time goes backwards ({} after {})", values[0], out.t_s[out.t_s.len() - 1])));
        }
        let q = nalgebra::Quaternion::new(values[4], values[5], values[6], values[7]);
        if q.norm().is_nan() || q.norm() <= 1e-6 {
            return Err(err("zero quaternion".into()));
        }
        out.t_s.push(values[0]);
        out.position.push(Vector3::new(values[1], values[2], values[3]));
        out.orientation.push(UnitQuaternion::from_quaternion(q));
    }
    if out.t_s.len() < 2 {
        return Err(TrajectoryError::Unusable(format!("{}: fewer than 2 poses", path.display())));
    }
    Ok(out)
}

impl Trajectory {
    /// Number of poses.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    /// True without poses.
    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }

    fn bracket(&self, t: f64) -> Option<(usize, f64)> {
        let (first, last) = (*self.t_s.first()?, *self.t_s.last()?);
        if t < first || t > last {
            return None;
        }
        let hi = self.t_s.partition_point(|&x| x < t).clamp(1, self.t_s.len() - 1);
        let (a, b) = (self.t_s[hi - 1], self.t_s[hi]);
        let f = if b > a { (t - a) / (b - a) } else { 1.0 };
        Some((hi, f))
    }

    /// Position at `t`, linearly interpolated; `None` outside the trajectory's time span.
    pub fn position_at(&self, t: f64) -> Option<Vector3<f64>> {
        let (hi, f) = self.bracket(t)?;
        Some(self.position[hi - 1].lerp(&self.position[hi], f))
    }

    /// Orientation at `t`, spherically interpolated.
    pub fn orientation_at(&self, t: f64) -> Option<UnitQuaternion<f64>> {
        let (hi, f) = self.bracket(t)?;
        let (a, b) = (self.orientation[hi - 1], self.orientation[hi]);
        Some(a.try_slerp(&b, f, 1e-12).unwrap_or(b))
    }

    /// Path length, m.
    pub fn length_m(&self) -> f64 {
        self.position.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
    }

    /// The trajectory moved by `t`.
    pub fn transformed(&self, t: &Isometry3<f64>) -> Trajectory {
        Trajectory {
            t_s: self.t_s.clone(),
            position: self.position.iter().map(|p| t.transform_vector(p) + t.translation.vector).collect(),
            orientation: self.orientation.iter().map(|q| t.rotation * q).collect(),
        }
    }
}

/// Heading of a body's x axis in the horizontal plane, rad.
fn yaw(q: &UnitQuaternion<f64>) -> f64 {
    let x = q * Vector3::x();
    x.y.atan2(x.x)
}

/// The rotation about the vertical and the translation that put the estimate's first pose
/// on the truth's at the same time: how an estimator that starts at its own origin is
/// placed in the world before its drift is measured.
pub fn start_alignment(estimate: &Trajectory, truth: &Trajectory) -> Result<Isometry3<f64>, TrajectoryError> {
    let Some(k) = estimate.t_s.iter().position(|&t| truth.position_at(t).is_some()) else {
        return Err(TrajectoryError::Unusable("the trajectory and the truth do not overlap in time".into()));
    };
    let t0 = estimate.t_s[k];
    let (p_truth, q_truth) = (truth.position_at(t0), truth.orientation_at(t0));
    let (Some(p_truth), Some(q_truth)) = (p_truth, q_truth) else {
        return Err(TrajectoryError::Unusable("no truth at the trajectory's start".into()));
    };
    let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw(&q_truth) - yaw(&estimate.orientation[k]));
    let translation = p_truth - rotation * estimate.position[k];
    Ok(Isometry3::from_parts(Translation3::from(translation), rotation))
}

/// The rigid motion (no scale) that best maps `from` onto `to` in the least-squares sense
/// (Umeyama 1991 / Horn 1987).
pub fn best_fit(from: &[Vector3<f64>], to: &[Vector3<f64>]) -> Isometry3<f64> {
    let n = from.len().max(1) as f64;
    let ca: Vector3<f64> = from.iter().sum::<Vector3<f64>>() / n;
    let cb: Vector3<f64> = to.iter().sum::<Vector3<f64>>() / n;
    let mut h = Matrix3::zeros();
    for (a, b) in from.iter().zip(to) {
        h += (b - cb) * (a - ca).transpose();
    }
    let svd = h.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Isometry3::translation(cb.x - ca.x, cb.y - ca.y, cb.z - ca.z);
    };
    let mut d = Matrix3::identity();
    if (u * v_t).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = u * d * v_t;
    let rotation = UnitQuaternion::from_matrix(&r);
    let translation = cb - rotation * ca;
    Isometry3::from_parts(Translation3::from(translation), rotation)
}

/// How an estimated trajectory compares with the truth.
#[derive(Debug, Clone, PartialEq)]
pub struct TrajectoryComparison {
    /// Root mean square position error after the best rigid alignment, m.
    pub ate_rmse_m: f64,
    /// Distance between the estimated and the true end position when both start at the same
    /// pose ([`start_alignment`]), m.
    pub end_drift_m: f64,
    /// Poses compared (those within the truth's time span).
    pub matched: usize,
    /// Length of the true path over the compared span, m.
    pub truth_length_m: f64,
    /// The estimate placed by [`start_alignment`].
    pub start_aligned: Trajectory,
    /// The estimate placed by the best rigid alignment.
    pub best_aligned: Trajectory,
}

/// Compares `estimate` with `truth` at the estimate's times.
pub fn compare(estimate: &Trajectory, truth: &Trajectory) -> Result<TrajectoryComparison, TrajectoryError> {
    let (mut est, mut tru) = (Vec::new(), Vec::new());
    let mut kept = Trajectory::default();
    for i in 0..estimate.len() {
        if let Some(p) = truth.position_at(estimate.t_s[i]) {
            est.push(estimate.position[i]);
            tru.push(p);
            kept.t_s.push(estimate.t_s[i]);
            kept.position.push(estimate.position[i]);
            kept.orientation.push(estimate.orientation[i]);
        }
    }
    if est.len() < 3 {
        return Err(TrajectoryError::Unusable(format!(
            "only {} poses of the trajectory lie within the truth's time span ({:.3}–{:.3} s)",
            est.len(),
            truth.t_s.first().copied().unwrap_or(f64::NAN),
            truth.t_s.last().copied().unwrap_or(f64::NAN)
        )));
    }
    let fit = best_fit(&est, &tru);
    let sq: f64 =
        est.iter().zip(&tru).map(|(e, g)| (fit.rotation * e + fit.translation.vector - g).norm_squared()).sum();
    let ate_rmse_m = (sq / est.len() as f64).sqrt();
    let start = start_alignment(&kept, truth)?;
    let start_aligned = kept.transformed(&start);
    let end_drift_m = match (start_aligned.position.last(), tru.last()) {
        (Some(e), Some(g)) => (e - g).norm(),
        _ => f64::NAN,
    };
    let truth_length_m = tru.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
    Ok(TrajectoryComparison {
        ate_rmse_m,
        end_drift_m,
        matched: est.len(),
        truth_length_m,
        start_aligned,
        best_aligned: kept.transformed(&fit),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn circle(n: usize) -> Trajectory {
        let mut t = Trajectory::default();
        for i in 0..n {
            let a = i as f64 / n as f64 * std::f64::consts::TAU;
            t.t_s.push(i as f64 * 0.1);
            t.position.push(Vector3::new(5.0 * a.cos(), 5.0 * a.sin(), 0.1 * a));
            t.orientation.push(UnitQuaternion::from_euler_angles(0.0, 0.1, a + std::f64::consts::FRAC_PI_2));
        }
        t
    }

    #[test]
    fn a_moved_copy_has_no_error_and_drift_is_measured_from_the_start() {
        let truth = circle(200);
        let frame = Isometry3::new(Vector3::new(3.0, -1.0, 0.5), Vector3::new(0.0, 0.0, 0.7));
        let estimate = truth.transformed(&frame);
        let c = compare(&estimate, &truth).expect("compare");
        assert!(c.ate_rmse_m < 1e-9 && c.end_drift_m < 1e-9, "{} {}", c.ate_rmse_m, c.end_drift_m);
        // A drift growing linearly to 1 m along x by the end.
        let mut drifting = estimate.clone();
        let n = drifting.len();
        for (i, p) in drifting.position.iter_mut().enumerate() {
            *p += frame.rotation * Vector3::new(i as f64 / (n - 1) as f64, 0.0, 0.0);
        }
        let c = compare(&drifting, &truth).expect("compare");
        assert!((c.end_drift_m - 1.0).abs() < 1e-9, "{}", c.end_drift_m);
        assert!(c.ate_rmse_m > 0.1 && c.ate_rmse_m < 0.6, "{}", c.ate_rmse_m);
    }

    #[test]
    fn csv_with_and_without_header() {
        let dir = tempfile::tempdir().expect("dir");
        let a = dir.path().join("a.csv");
        std::fs::write(&a, "t_s,x,y,z,qw,qx,qy,qz\n0,0,0,0,1,0,0,0\n1,1,0,0,1,0,0,0\n").expect("write");
        let t = read_trajectory(&a).expect("read");
        assert_eq!(t.position_at(0.5), Some(Vector3::new(0.5, 0.0, 0.0)));
        assert_eq!(t.position_at(1.5), None);
        let b = dir.path().join("b.csv");
        std::fs::write(&b, "0,0,0,0,1,0,0,0\n1,1,0,0,1,0,0,0\n0.5,1,0,0,1,0,0,0\n").expect("write");
        assert!(read_trajectory(&b).expect_err("backwards").to_string().contains(":3:"));
        std::fs::write(&b, "0,0,0,0,1,0,0\n").expect("write");
        assert!(read_trajectory(&b).is_err());
    }
}
