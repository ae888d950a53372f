//! `kestrel eval --cloud A.ply --truth B.ply --out DIR`: how far a cloud (and a trajectory)
//! is from the ground truth, as the paper's section 7 measures it.
//!
//! Registers the cloud onto the truth with point-to-plane ICP from the identity, prints the
//! Markdown table of nearest-neighbour deviation percentiles (and, with trajectories, ATE and
//! end drift) and writes `eval.md`, `eval.json`, `deviation_histogram.png`,
//! `cloud_deviation.ply` and, with trajectories, `trajectories.png` into DIR. `--compare
//! NAME=T.csv` sets other estimates of the same run (the other correction mode) beside the
//! trajectory, in the table and the figure.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use kestrel_eval::{EvalInputs, IcpSettings, evaluate};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The cloud to evaluate (PLY, or legacy VTK ASCII).
    #[arg(long, value_name = "A.ply")]
    cloud: PathBuf,
    /// The ground-truth cloud.
    #[arg(long, value_name = "B.ply")]
    truth: PathBuf,
    /// The estimated trajectory (`t_s,x,y,z,qw,qx,qy,qz`, after drift removal).
    #[arg(long, value_name = "T.csv", requires = "truth_trajectory")]
    trajectory: Option<PathBuf>,
    /// The true trajectory, same columns and clock.
    #[arg(long, value_name = "G.csv", requires = "trajectory")]
    truth_trajectory: Option<PathBuf>,
    /// The estimated trajectory without drift removal, for comparison.
    #[arg(long, value_name = "R.csv", requires = "trajectory")]
    trajectory_raw: Option<PathBuf>,
    /// The estimated trajectory's name in the table and the figure.
    #[arg(long, default_value = kestrel_eval::DEFAULT_LABEL, value_name = "NAME", requires = "trajectory")]
    label: String,
    /// Another estimate of the same run to set beside it (e.g. the other correction mode),
    /// as `NAME=T.csv`; repeatable.
    #[arg(long, value_name = "NAME=T.csv", requires = "trajectory", value_parser = parse_compare)]
    compare: Vec<(String, PathBuf)>,
    /// Directory for the report and figures (created if missing).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Fraction of the closest point pairs ICP fits to.
    #[arg(long, default_value_t = IcpSettings::default().trim_ratio, value_name = "R")]
    icp_trim: f64,
}

fn parse_compare(text: &str) -> Result<(String, PathBuf), String> {
    match text.split_once('=') {
        Some((name, path)) if !name.is_empty() && !path.is_empty() => Ok((name.to_string(), PathBuf::from(path))),
        _ => Err(format!("must be NAME=T.csv, e.g. scan-matching=run/trajectory.csv, got {text:?}")),
    }
}

pub fn run(args: Args) -> Result<()> {
    if !(args.icp_trim > 0.0 && args.icp_trim <= 1.0) {
        bail!("--icp-trim must be in (0, 1], got {}", args.icp_trim);
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let inputs = EvalInputs {
        cloud: args.cloud,
        truth: args.truth,
        trajectories: args.trajectory.zip(args.truth_trajectory),
        trajectory_raw: args.trajectory_raw,
        label: args.label,
        compare: args.compare,
        icp: IcpSettings { trim_ratio: args.icp_trim, ..IcpSettings::default() },
    };
    let report = evaluate(&inputs, &args.out)?;
    let mut out = std::io::stdout().lock();
    write!(out, "{}\nwritten to {}\n", report.markdown(), args.out.display()).context("cannot write to stdout")?;
    Ok(())
}
