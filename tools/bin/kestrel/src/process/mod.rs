//! `kestrel process`: the estimator run offline over recorded data, with the very code the
//! live estimator daemon runs. Writes `trajectory.csv` (corrected) and `trajectory_raw.csv`
//! (no drift removal), `t_s,x,y,z,qw,qx,qy,qz`, the figure `trajectories.png` (both from
//! above), and prints path length and end-point distance from the start. With scan matching
//! the standstill correction of the same input is run too and set beside it
//! (`trajectory_standstill.csv`, the figure, the summary).
//!
//! Input is a kestrel recording (`kestrel process FILE.mcap`: IMU samples and scans, see
//! [`recording`], which also writes `cloud.ply` and `summary.txt`), a ROS bag
//! (`kestrel process BAG`: a ROS 1 `.bag`, a rosbag2 MCAP or its directory, see [`bag`],
//! read by `kestrel-bags`, then as a recording) or an IMU CSV (`--imu-csv`: IMU-only dead
//! reckoning, e.g. a foot-mounted IMU). All hand their samples to [`estimate::estimate`],
//! which drives the method's input stage for any source.
//!
//! Without `--standstill` the LiDAR decides when the input has scans, else the IMU; the
//! summary says which.
//!
//! Estimator settings come from the `[estimator]` section of `--config` (the same table the
//! daemon reads), then the flags below override single keys.

pub mod bag;
mod csv;
pub mod estimate;
pub mod recording;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use kestrel_config::Validate;
use kestrel_method::estimator::Correction;
use kestrel_method::filter::GainScaling;
use kestrel_method::standstill::{ImuTest, StandstillMode};
use kestrel_method::{Calibration, EstimatorConfig};

use crate::bag_cli::BagArgs;

/// Which detector decides standstills.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Standstill {
    /// Gyro and accelerometer variance (no LiDAR needed).
    Imu,
    /// LiDAR scans (eq. 8–9).
    Lidar,
    /// Both must agree.
    Both,
}

/// How drift is corrected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CorrectionArg {
    /// The paper's: velocity drift removed at each standstill.
    Standstill,
    /// Each scan matched against a submap and fused in a Kalman filter, standstills as
    /// zero-velocity updates.
    ScanMatching,
}

/// The IMU standstill test.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ImuTestArg {
    /// The stance hypothesis optimal detector over a few samples.
    Shoe,
    /// Spread over a 0.1 s window.
    Variance,
    /// Still while either says so.
    Either,
}

/// Run the estimator offline and write the trajectories.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A kestrel MCAP recording (its lossless IMU and scan channels), or a ROS bag: a ROS 1
    /// `.bag`, a rosbag2 MCAP file or a rosbag2 directory (`sensor_msgs/Imu`, `LaserScan`
    /// or `MultiEchoLaserScan`).
    #[arg(value_name = "FILE|DIR", required_unless_present = "imu_csv")]
    recording: Option<PathBuf>,
    /// IMU CSV `t_s,gx,gy,gz,ax,ay,az` (rad/s, m/s²; degrees and g when the header says so
    /// or the unit flags do), instead of a recording.
    #[arg(long = "imu-csv", value_name = "FILE", conflicts_with = "recording")]
    imu_csv: Option<PathBuf>,
    /// Use the complete part of a recording that is cut short (recorder killed).
    #[arg(long)]
    allow_truncated: bool,
    /// Standstill detector (default: lidar when the input has scans, else imu).
    #[arg(long, value_enum)]
    standstill: Option<Standstill>,
    /// How drift is corrected (default: `[estimator] correction`, else standstill).
    #[arg(long, value_enum)]
    correction: Option<CorrectionArg>,
    /// Output directory (created if missing).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Calibration TOML from `kestrel calibrate` (else none is applied).
    #[arg(long, value_name = "FILE")]
    calibration: Option<PathBuf>,
    /// How to read a ROS bag (and the units of a CSV).
    #[command(flatten)]
    bag: BagArgs,
    /// Valenti accelerometer gain, per sample at the reference rate (100 Hz).
    #[arg(long = "gain-acc", value_name = "GAIN")]
    gain_acc: Option<f64>,
    /// Use the gain per sample whatever the rate (as ROS does) instead of scaling it by dt.
    #[arg(long = "per-sample-gain")]
    per_sample_gain: bool,
    /// Adaptive accelerometer gain (true/false).
    #[arg(long = "adaptive-gain", value_name = "BOOL")]
    adaptive_gain: Option<bool>,
    /// The filter's steady-state gyro-bias estimation (true/false).
    #[arg(long = "bias-estimation", value_name = "BOOL")]
    bias_estimation: Option<bool>,
    /// Factor on the accelerometer gain while moving (0: gyro only between standstills).
    #[arg(long = "moving-gain-factor", value_name = "F")]
    moving_gain_factor: Option<f64>,
    /// IMU standstill: the test (shoe: a few samples, for a run's short stances; variance: a
    /// 0.1 s window; either: still while either says so).
    #[arg(long = "imu-test", value_enum)]
    imu_test: Option<ImuTestArg>,
    /// IMU standstill, variance test: window length, s.
    #[arg(long = "imu-window", value_name = "SECONDS")]
    imu_window: Option<f64>,
    /// IMU standstill, variance test: accelerometer spread threshold, m/s².
    #[arg(long = "accel-std", value_name = "M_S2")]
    accel_std: Option<f64>,
    /// IMU standstill, every test: RMS rate threshold, rad/s.
    #[arg(long = "gyro-rms", value_name = "RAD_S")]
    gyro_rms: Option<f64>,
    /// LiDAR standstill: ε, m.
    #[arg(long = "lidar-epsilon", value_name = "M")]
    lidar_epsilon: Option<f64>,
    /// LiDAR standstill: threshold on m.
    #[arg(long = "lidar-threshold", value_name = "M")]
    lidar_threshold: Option<f64>,
    /// LiDAR standstill: revolutions i.
    #[arg(long = "lidar-revolutions", value_name = "I")]
    lidar_revolutions: Option<usize>,
    /// Date the LiDAR's standstill begin and end with the IMU (true/false; false: the
    /// detector's own times, as in the paper).
    #[arg(long = "refine-timing", value_name = "BOOL")]
    refine_timing: Option<bool>,
    /// Filter the samples since a transition's time again with the new state's gains
    /// (true/false; false: as in the paper).
    #[arg(long = "refilter", value_name = "BOOL")]
    refilter: Option<bool>,
}

/// The `[estimator]` section of `path`, or the defaults.
fn estimator_config(path: Option<&Path>) -> Result<EstimatorConfig> {
    let Some(path) = path else {
        return Ok(EstimatorConfig::default());
    };
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let table: toml::Table = toml::from_str(&text).with_context(|| format!("configuration file {}", path.display()))?;
    match table.get("estimator") {
        None => Ok(EstimatorConfig::default()),
        Some(section) => {
            let text = toml::to_string(section).context("re-serialising [estimator]")?;
            EstimatorConfig::from_toml(&text)
                .with_context(|| format!("configuration file {}, [estimator]", path.display()))
        }
    }
}

impl Args {
    fn apply(&self, c: &mut EstimatorConfig) {
        let set = |slot: &mut f64, v: Option<f64>| {
            if let Some(v) = v {
                *slot = v;
            }
        };
        if let Some(v) = self.correction {
            c.correction = match v {
                CorrectionArg::Standstill => Correction::Standstill,
                CorrectionArg::ScanMatching => Correction::ScanMatching,
            };
        }
        set(&mut c.filter.gain_acc, self.gain_acc);
        if self.per_sample_gain {
            c.filter.gain_scaling = GainScaling::PerSample;
        }
        if let Some(v) = self.adaptive_gain {
            c.filter.adaptive_gain = v;
        }
        if let Some(v) = self.bias_estimation {
            c.filter.bias_estimation = v;
        }
        set(&mut c.filter.moving_gain_factor, self.moving_gain_factor);
        if let Some(test) = self.imu_test {
            c.standstill.imu.test = match test {
                ImuTestArg::Shoe => ImuTest::Shoe,
                ImuTestArg::Variance => ImuTest::Variance,
                ImuTestArg::Either => ImuTest::Either,
            };
        }
        set(&mut c.standstill.imu.window_s, self.imu_window);
        set(&mut c.standstill.imu.accel_std_m_s2, self.accel_std);
        set(&mut c.standstill.imu.gyro_rms_rad_s, self.gyro_rms);
        set(&mut c.standstill.lidar.epsilon_m, self.lidar_epsilon);
        set(&mut c.standstill.lidar.threshold, self.lidar_threshold);
        if let Some(v) = self.lidar_revolutions {
            c.standstill.lidar.revolutions = v;
        }
        if let Some(v) = self.refine_timing {
            c.standstill.timing.refine = v;
        }
        if let Some(v) = self.refilter {
            c.filter.refilter_transitions = v;
        }
    }
}

impl Standstill {
    fn mode(self) -> StandstillMode {
        match self {
            Standstill::Imu => StandstillMode::Imu,
            Standstill::Lidar => StandstillMode::Lidar,
            Standstill::Both => StandstillMode::Both,
        }
    }

    fn name(self) -> &'static str {
        match self {
            Standstill::Imu => "imu",
            Standstill::Lidar => "lidar",
            Standstill::Both => "both",
        }
    }
}

/// Sets the standstill detector: the one chosen, else the LiDAR's when the input has
/// scans, else the IMU's. Returns the summary's line.
pub fn choose_standstill(chosen: Option<Standstill>, scans: usize, config: &mut EstimatorConfig) -> String {
    let (s, why) = match chosen {
        Some(s) => (s, "--standstill"),
        None if scans > 0 => {
            (Standstill::Lidar, "the default: the input has scans; --standstill imu|lidar|both chooses")
        }
        None => (Standstill::Imu, "the default: the input has no scans; --standstill chooses"),
    };
    config.standstill.mode = s.mode();
    format!("standstill: {} ({why})", s.name())
}

/// Runs `kestrel process`.
pub fn run(args: Args, config: Option<&Path>) -> Result<()> {
    let mut estimator_config = estimator_config(config)?;
    args.apply(&mut estimator_config);
    estimator_config.validate().map_err(kestrel_method::estimator::ConfigError::from)?;
    let calibration = match &args.calibration {
        Some(path) => {
            let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
            Calibration::from_toml(&text).with_context(|| format!("calibration {}", path.display()))?
        }
        None => Calibration::identity(),
    };
    match (&args.recording, &args.imu_csv) {
        (Some(input), _) if bag::is_bag(input) => bag::run(&args, input, estimator_config, &calibration),
        (Some(recording), _) => recording::run(&args, recording, estimator_config, &calibration),
        (None, Some(csv)) => csv::run(&args, csv, estimator_config, &calibration),
        (None, None) => bail!("give a recording FILE.mcap or --imu-csv FILE"),
    }
}

#[cfg(test)]
mod tests {
    use super::estimate::write_trajectory;
    use super::*;
    use kestrel_types::Pose;

    fn shared(rel: &str) -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../../shared/data").join(rel)
    }

    #[test]
    fn a_trajectory_with_a_non_finite_pose_is_not_written() {
        let dir = tempfile::tempdir().expect("dir");
        let path = dir.path().join("trajectory.csv");
        let pose = Pose::INITIAL;
        let mut poses = vec![pose; 3];
        poses[2].position_m[1] = f64::NAN;
        poses[2].imu_seq = 2;
        let e = write_trajectory(&path, &poses).expect_err("nan");
        assert!(e.to_string().contains("IMU seq 2"), "{e}");
        assert!(!path.exists());
    }

    /// `kestrel process --imu-csv` of the x-io walk into `out`, with the IMU detector.
    fn foot_walk_args(out: PathBuf) -> Args {
        Args {
            recording: None,
            imu_csv: Some(shared("xio_gait_short/short_walk.csv")),
            allow_truncated: false,
            standstill: Some(Standstill::Imu),
            correction: None,
            out,
            calibration: None,
            bag: BagArgs {
                imu_topic: None,
                scan_topic: None,
                range_topic: None,
                urdf: None,
                imu_frame: None,
                scan_frame: None,
                lidar_time_offset: None,
                gyro_unit: crate::imu_files::GyroUnit::Auto,
                accel_unit: crate::imu_files::AccelUnit::Auto,
            },
            gain_acc: None,
            per_sample_gain: false,
            adaptive_gain: None,
            bias_estimation: None,
            moving_gain_factor: None,
            imu_test: None,
            imu_window: None,
            accel_std: None,
            gyro_rms: None,
            lidar_epsilon: None,
            lidar_threshold: None,
            lidar_revolutions: None,
            refine_timing: None,
            refilter: None,
        }
    }

    #[test]
    fn processes_the_foot_mounted_walk_into_two_trajectories() {
        let dir = tempfile::tempdir().expect("dir");
        let out = dir.path().join("out");
        let args = foot_walk_args(out.clone());
        run(args, None).expect("processes");
        let figure = std::fs::read(out.join("trajectories.png")).expect("the figure");
        assert!(figure.starts_with(b"\x89PNG\r\n\x1a\n") && figure.len() > 10_000, "{} bytes", figure.len());
        for name in ["trajectory.csv", "trajectory_raw.csv"] {
            let text = std::fs::read_to_string(out.join(name)).expect("written");
            let mut lines = text.lines();
            assert_eq!(lines.next(), Some("t_s,x,y,z,qw,qx,qy,qz"));
            let rows: Vec<Vec<f64>> =
                lines.map(|l| l.split(',').map(|v| v.parse().expect("number")).collect()).collect();
            assert_eq!(rows.len(), 16_334, "{name}: every distinct stamp once");
            let (first, last) = (&rows[0], &rows[rows.len() - 1]);
            let end =
                ((last[1] - first[1]).powi(2) + (last[2] - first[2]).powi(2) + (last[3] - first[3]).powi(2)).sqrt();
            if name == "trajectory.csv" {
                assert!(end < 0.15, "corrected end {end}");
            } else {
                assert!(end > 5.0, "raw end {end}");
            }
        }
    }

    #[test]
    fn a_figure_that_cannot_be_drawn_does_not_cost_the_trajectories() {
        let dir = tempfile::tempdir().expect("dir");
        let out = dir.path().join("out");
        // A directory where the figure would go: the PNG cannot be written.
        std::fs::create_dir_all(out.join("trajectories.png")).expect("dir");
        run(foot_walk_args(out.clone()), None).expect("processes all the same");
        for name in ["trajectory.csv", "trajectory_raw.csv"] {
            assert!(std::fs::metadata(out.join(name)).expect(name).len() > 100_000, "{name}");
        }
        assert!(out.join("trajectories.png").is_dir());
    }
}
