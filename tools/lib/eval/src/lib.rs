//! How good is a kestrel run? Compares a point cloud (and trajectories) with ground truth,
//! the way the paper's section 7 does.
//!
//! - [`icp`]: rigid point-to-plane ICP (normals from the k nearest neighbours, `kiddo`
//!   k-d trees), trimmed and with a tightening distance cap, from the identity;
//! - [`deviation`]: each point's nearest-neighbour distance to the truth, percentiles
//!   50/70/90/95 and a histogram;
//! - [`trajectory`]: absolute trajectory error after the best rigid alignment, and end-point
//!   drift from a common start pose;
//! - [`plot`]: the paper's figures as PNG (histogram with colour scale, Fig. 7;
//!   trajectories with and without drift removal, Fig. 4/5); [`cloud_io`] writes the cloud
//!   coloured by deviation (Fig. 6) and reads PLY and legacy VTK clouds;
//! - [`evaluate`]: all of it for `kestrel eval`, with [`EvalReport`] as Markdown and JSON.
//!
//! Not for: producing clouds or trajectories (the estimator and `kestrel process` do), or
//! simulating ground truth (`kestrel-sim`).
//!
//! ## Adding a metric
//! A function over clouds or trajectories in its module, tested against an independent
//! oracle (a published figure or a Python package in `.venv`), a field in [`EvalReport`] and
//! its line in the Markdown and JSON forms.

/// Point-cloud files (the shared `kestrel-cloud` crate).
pub use kestrel_cloud as cloud_io;
pub mod colormap;
pub mod deviation;
pub mod icp;
pub mod kdtree;
pub mod normals;
pub mod plot;
pub mod report;
pub mod trajectory;

use std::path::{Path, PathBuf};

use nalgebra::Isometry3;

pub use icp::IcpSettings;
pub use report::{EvalReport, TrajectoryFigures};

/// The files and settings of one evaluation.
#[derive(Debug, Clone)]
pub struct EvalInputs {
    /// The cloud to evaluate (PLY or VTK).
    pub cloud: PathBuf,
    /// The ground-truth cloud.
    pub truth: PathBuf,
    /// The estimated trajectory (with drift removal) and the true one.
    pub trajectories: Option<(PathBuf, PathBuf)>,
    /// The estimated trajectory without drift removal.
    pub trajectory_raw: Option<PathBuf>,
    /// The name of the estimated trajectory in the figures (`with drift removal`).
    pub label: String,
    /// Other estimates of the same run to set beside it (another correction mode), named.
    pub compare: Vec<(String, PathBuf)>,
    /// ICP settings.
    pub icp: IcpSettings,
}

/// The name of the estimated trajectory unless [`EvalInputs::label`] says another.
pub const DEFAULT_LABEL: &str = "with drift removal";

/// Fewest points in a cloud (and in the truth) that [`evaluate`] takes: ICP fits 6 degrees
/// of freedom to its closest pairs, with normals from neighbours, and the 95th percentile
/// of a deviation needs a few dozen points to mean anything; a handful of points would
/// give percentiles that look like a result.
pub const MIN_POINTS: usize = 100;

/// Fewest point pairs a registration must keep: six unknowns, and some redundancy.
const MIN_PAIRS: usize = 12;

/// The files [`evaluate`] writes into its output directory.
pub const OUTPUT_FILES: [&str; 5] =
    ["eval.md", "eval.json", "deviation_histogram.png", "cloud_deviation.ply", "trajectories.png"];

/// Why an evaluation could not be done.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A cloud could not be read or written.
    #[error(transparent)]
    Cloud(#[from] cloud_io::CloudError),
    /// A cloud has too few points to be registered and measured.
    #[error("{}: {points} points, fewer than the {MIN_POINTS} an evaluation needs: no figures are computed", path.display())]
    TooFewPoints {
        /// The cloud.
        path: PathBuf,
        /// Its points.
        points: usize,
    },
    /// ICP found too few point pairs within its distance caps: the clouds do not overlap.
    #[error("{}: ICP kept {pairs} point pairs within its distance caps (at least {MIN_PAIRS} needed): the cloud does not overlap the truth", path.display())]
    NoRegistration {
        /// The cloud.
        path: PathBuf,
        /// Pairs kept in the last iteration.
        pairs: usize,
    },
    /// A cloud is empty or too large.
    #[error("{}: {source}", path.display())]
    Tree {
        /// The cloud.
        path: PathBuf,
        /// Why.
        source: kdtree::TreeError,
    },
    /// A trajectory could not be read or compared.
    #[error(transparent)]
    Trajectory(#[from] trajectory::TrajectoryError),
    /// A figure could not be drawn.
    #[error(transparent)]
    Plot(#[from] plot::PlotError),
    /// A report file could not be written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

fn figures(c: &trajectory::TrajectoryComparison) -> TrajectoryFigures {
    TrajectoryFigures {
        ate_rmse_m: c.ate_rmse_m,
        end_drift_m: c.end_drift_m,
        truth_length_m: c.truth_length_m,
        matched: c.matched,
    }
}

/// Registers the cloud onto the truth from the identity, measures its deviations, compares
/// the trajectories, and writes [`OUTPUT_FILES`] into `out_dir` (which must exist).
pub fn evaluate(inputs: &EvalInputs, out_dir: &Path) -> Result<EvalReport, EvalError> {
    let cloud = cloud_io::read_cloud(&inputs.cloud)?;
    let truth = cloud_io::read_cloud(&inputs.truth)?;
    for (path, points) in [(&inputs.cloud, cloud.len()), (&inputs.truth, truth.len())] {
        if points < MIN_POINTS {
            return Err(EvalError::TooFewPoints { path: path.clone(), points });
        }
    }
    let tree_error = |source| EvalError::Tree { path: inputs.truth.clone(), source };
    let mut reference =
        icp::Reference::new(&truth, inputs.icp.reference_voxel_m, inputs.icp.normal_neighbours).map_err(tree_error)?;
    let registration = icp::register(&cloud, &mut reference, Isometry3::identity(), &inputs.icp);
    drop(reference);
    if !(registration.rmse_m.is_finite() && registration.pairs >= MIN_PAIRS) {
        return Err(EvalError::NoRegistration { path: inputs.cloud.clone(), pairs: registration.pairs });
    }
    // Deviations against every truth point, not the thinned ones ICP used.
    let full = kdtree::Tree::new(&truth).map_err(tree_error)?;
    let before = deviation::nearest_distances(&cloud, &Isometry3::identity(), &full);
    let deviations = deviation::nearest_distances(&cloud, &registration.reference_from_cloud, &full);
    let percentiles = deviation::Percentiles::of(&deviations);
    let mut report = EvalReport {
        points: cloud.len(),
        percentiles,
        percentiles_before_icp: deviation::Percentiles::of(&before),
        registration,
        trajectory: None,
        trajectory_raw: None,
        label: inputs.label.clone(),
        compared: Vec::new(),
    };
    let name = |p: &Path| p.file_name().map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into_owned());
    plot::deviation_histogram(
        &out_dir.join("deviation_histogram.png"),
        &deviations,
        &percentiles,
        &format!("{}: deviation from {} after ICP ({} points)", name(&inputs.cloud), name(&inputs.truth), cloud.len()),
    )?;
    let scale = colormap::scale_max(percentiles.p95);
    let colours: Vec<[u8; 3]> = deviations.iter().map(|&d| colormap::colour(d, scale)).collect();
    let moved = deviation::transform(&cloud, &report.registration.reference_from_cloud);
    let xyz: Vec<[f32; 3]> = moved.iter().map(|p| p.map(|c| c as f32)).collect();
    let channel = |k: usize| -> Vec<u8> { colours.iter().map(|c| c[k]).collect() };
    let (red, green, blue) = (channel(0), channel(1), channel(2));
    let deviation: Vec<f32> = deviations.iter().map(|&d| d as f32).collect();
    cloud_io::write_ply(
        &out_dir.join("cloud_deviation.ply"),
        &format!("kestrel eval: registered onto the truth, coloured by deviation, blue 0 m to red {scale:.2} m"),
        &xyz,
        &[
            cloud_io::Column::UChar("red", &red),
            cloud_io::Column::UChar("green", &green),
            cloud_io::Column::UChar("blue", &blue),
            cloud_io::Column::Float("deviation", &deviation),
        ],
    )?;
    if let Some((estimate_path, truth_path)) = &inputs.trajectories {
        let estimate = trajectory::read_trajectory(estimate_path)?;
        let truth_trajectory = trajectory::read_trajectory(truth_path)?;
        let corrected = trajectory::compare(&estimate, &truth_trajectory)?;
        report.trajectory = Some(figures(&corrected));
        let raw = match &inputs.trajectory_raw {
            Some(p) => Some(trajectory::compare(&trajectory::read_trajectory(p)?, &truth_trajectory)?),
            None => None,
        };
        report.trajectory_raw = raw.as_ref().map(figures);
        let mut others = Vec::with_capacity(inputs.compare.len());
        for (label, path) in &inputs.compare {
            let other = trajectory::compare(&trajectory::read_trajectory(path)?, &truth_trajectory)?;
            report.compared.push((label.clone(), figures(&other)));
            others.push((label.as_str(), other.start_aligned));
        }
        let others: Vec<(&str, &trajectory::Trajectory)> = others.iter().map(|(l, t)| (*l, t)).collect();
        plot::trajectories(
            &out_dir.join("trajectories.png"),
            Some(&truth_trajectory),
            (&inputs.label, &corrected.start_aligned),
            &others,
            raw.as_ref().map(|r| &r.start_aligned),
            &format!("{} against the truth, started at the true pose (top view)", name(estimate_path)),
        )?;
    }
    for (file, text) in [("eval.md", report.markdown()), ("eval.json", report.json() + "\n")] {
        let path = out_dir.join(file);
        std::fs::write(&path, text).map_err(|source| EvalError::Io { path, source })?;
    }
    Ok(report)
}
