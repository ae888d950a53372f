//! `eval.md` and `eval.json`: the figures of one evaluation.

use nalgebra::Isometry3;
use serde::Serialize;

use crate::deviation::Percentiles;
use crate::icp::Registration;

/// Trajectory figures, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryFigures {
    /// RMS position error after the best rigid alignment.
    pub ate_rmse_m: f64,
    /// End-position error when started at the true pose.
    pub end_drift_m: f64,
    /// Length of the true path compared.
    pub truth_length_m: f64,
    /// Poses compared.
    pub matched: usize,
}

/// Everything one evaluation found.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalReport {
    /// Points of the evaluated cloud.
    pub points: usize,
    /// Their nearest-neighbour deviations from the truth after ICP.
    pub percentiles: Percentiles,
    /// The same before ICP (as the cloud was given).
    pub percentiles_before_icp: Percentiles,
    /// The registration.
    pub registration: Registration,
    /// The trajectory with drift removal, if given.
    pub trajectory: Option<TrajectoryFigures>,
    /// The trajectory without drift removal, if given.
    pub trajectory_raw: Option<TrajectoryFigures>,
    /// The estimated trajectory's name.
    pub label: String,
    /// The other estimates set beside it, by name.
    pub compared: Vec<(String, TrajectoryFigures)>,
}

#[derive(Serialize)]
struct Compared<'a> {
    label: &'a str,
    ate_rmse: f64,
    end_drift: f64,
}

#[derive(Serialize)]
struct Json<'a> {
    p50: f64,
    p70: f64,
    p90: f64,
    p95: f64,
    points: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    ate_rmse: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    end_drift: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    ate_rmse_raw: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    end_drift_raw: Option<f64>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    compared: Vec<Compared<'a>>,
    icp_iterations: usize,
    /// Row-major 4×4 transform that moved the cloud onto the truth.
    truth_from_cloud: [[f64; 4]; 4],
}

fn matrix(t: &Isometry3<f64>) -> [[f64; 4]; 4] {
    let m = t.to_homogeneous();
    [0, 1, 2, 3].map(|r| [0, 1, 2, 3].map(|c| m[(r, c)]))
}

impl EvalReport {
    /// The JSON of `eval.json`: `{"p50", "p70", "p90", "p95", "points"}` in metres and
    /// points, `ate_rmse` and `end_drift` with a trajectory (`*_raw` with the uncorrected
    /// one, `compared` with `label`, `ate_rmse`, `end_drift` of each other estimate), plus the
    /// ICP's iterations and transform.
    pub fn json(&self) -> String {
        let j = Json {
            p50: self.percentiles.p50,
            p70: self.percentiles.p70,
            p90: self.percentiles.p90,
            p95: self.percentiles.p95,
            points: self.points,
            ate_rmse: self.trajectory.map(|t| t.ate_rmse_m),
            end_drift: self.trajectory.map(|t| t.end_drift_m),
            ate_rmse_raw: self.trajectory_raw.map(|t| t.ate_rmse_m),
            end_drift_raw: self.trajectory_raw.map(|t| t.end_drift_m),
            compared: self
                .compared
                .iter()
                .map(|(label, t)| Compared { label, ate_rmse: t.ate_rmse_m, end_drift: t.end_drift_m })
                .collect(),
            icp_iterations: self.registration.iterations,
            truth_from_cloud: matrix(&self.registration.reference_from_cloud),
        };
        // Serialising plain numbers cannot fail; NaN (an empty cloud) becomes null.
        serde_json::to_string_pretty(&j).unwrap_or_default()
    }

    /// The Markdown table that is printed and written to `eval.md`.
    pub fn markdown(&self) -> String {
        let cm = |m: f64| format!("{:.2} cm", m * 100.0);
        let p = &self.percentiles;
        let b = &self.percentiles_before_icp;
        let mut s = String::new();
        s.push_str("| deviation from the ground truth | after ICP | as given |\n| --- | --- | --- |\n");
        for (name, a, g) in [
            ("50 % below", p.p50, b.p50),
            ("70 % below", p.p70, b.p70),
            ("90 % below", p.p90, b.p90),
            ("95 % below", p.p95, b.p95),
        ] {
            s.push_str(&format!("| {name} | {} | {} |\n", cm(a), cm(g)));
        }
        s.push_str(&format!("| points | {} | |\n", self.points));
        let r = &self.registration;
        let angle = r.reference_from_cloud.rotation.angle().to_degrees();
        let shift = r.reference_from_cloud.translation.vector.norm();
        s.push_str(&format!(
            "\nICP: {} iterations, point-to-plane RMS {} over {} pairs; it moved the cloud by {:.3} m and {:.3}°.\n",
            r.iterations,
            cm(r.rmse_m),
            r.pairs,
            shift,
            angle
        ));
        if let Some(t) = self.trajectory {
            s.push_str("\n| trajectory | ATE RMSE | end drift | end drift / path |\n| --- | --- | --- | --- |\n");
            let row = |name: &str, t: TrajectoryFigures| {
                format!(
                    "| {name} | {:.3} m | {:.3} m | {:.2} % |\n",
                    t.ate_rmse_m,
                    t.end_drift_m,
                    100.0 * t.end_drift_m / t.truth_length_m.max(1e-9)
                )
            };
            s.push_str(&row(&self.label, t));
            for (label, other) in &self.compared {
                s.push_str(&row(label, *other));
            }
            if let Some(raw) = self.trajectory_raw {
                s.push_str(&row("without drift removal", raw));
            }
            s.push_str(&format!("\n{} poses compared over {:.1} m of true path.\n", t.matched, t.truth_length_m));
        }
        s
    }
}
