//! `kestrel sim --scenario NAME --out DIR`: a simulated run with ground truth, for trying
//! kestrel without hardware and for measuring how good it is.
//!
//! Writes `recording.mcap` (what live acquisition would have recorded: `imu/raw` and
//! `lidar/scan`), `truth_trajectory.csv`, `truth_cloud.ply` and `truth_calibration.toml`.
//! For `kestrel calibrate` use `--scenario static-poses`: it starts with 40 s still, more
//! than calibrate's default `--init-static 30`.
//!
//! The sensor models and the scenarios' shape come from the `[sim]` section of `--config`
//! (`kestrel_sim::SimSettings`: `[sim.imu]`, `[sim.lidar]`, `[sim.device_errors]`,
//! `[sim.scenario]`, `[sim.scenario.walk]`, `[sim.scenario.drone]`); every key has a
//! default. `--lidar ld06` is `[sim.lidar] model = "ld06"`.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use kestrel_runtime::config::{ConfigError, Validate};
use kestrel_sim::lidar::LidarModel;
use kestrel_sim::output::{self, RecordingCounts};
use kestrel_sim::{Scenario, ScenarioName, SimConfig, SimSettings, Simulation};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// `corridor` (the paper's walk: an L-shaped corridor, 4 stops), `loop` (a closed walk,
    /// a stop every 4 m), `drone` (a multirotor flying the corridor: take-off, hover, tilted
    /// forward flight, yaw turns, landing at the end; never still in the air) or
    /// `static-poses` (24 held orientations, for `kestrel calibrate`).
    #[arg(long, value_name = "NAME", value_parser = |s: &str| s.parse::<ScenarioName>())]
    scenario: ScenarioName,
    /// Directory for the files (created if missing).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Stops along `corridor` (default 4, the paper's; 0: walked without stopping).
    #[arg(long, value_name = "N")]
    stops: Option<usize>,
    /// People walking the route back and forth beside its line, alternately with and
    /// against the walk (`corridor`, `loop`, `drone`; `[sim.scenario] people`, default 0):
    /// what scan matching must not take for the building.
    #[arg(long, value_name = "N")]
    people: Option<usize>,
    /// The LiDAR model: `x2` (YDLIDAR X2, the default) or `ld06` (LDROBOT LD06); keys of
    /// `[sim.lidar]` in `--config` change its figures.
    #[arg(long, value_name = "MODEL", value_parser = |s: &str| s.parse::<LidarModel>())]
    lidar: Option<LidarModel>,
    /// A downward rangefinder (a TFmini Plus, `[sim.rangefinder]`): `on` or `off`; unset:
    /// the drone carries one, the walks do not.
    #[arg(long, value_name = "on|off", value_parser = on_off)]
    rangefinder: Option<bool>,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 0, value_name = "N")]
    seed: u64,
    /// Which simulated IMU (its misalignment, scale and bias errors), independent of the
    /// seed: calibrate a device on one run and use the calibration on another.
    #[arg(long, default_value_t = 1, value_name = "N")]
    device: u64,
    /// Spacing of the ground-truth cloud's samples, m.
    #[arg(long, default_value_t = 0.02, value_name = "M")]
    truth_spacing: f64,
    /// Replace the files of an earlier run in DIR.
    #[arg(long)]
    force: bool,
}

fn on_off(s: &str) -> std::result::Result<bool, String> {
    match s {
        "on" => Ok(true),
        "off" => Ok(false),
        _ => Err(format!("`{s}`: on or off")),
    }
}

const FILES: [&str; 4] = ["recording.mcap", "truth_trajectory.csv", "truth_cloud.ply", "truth_calibration.toml"];

/// The `[sim]` section of the configuration file (or none), with `lidar` as its
/// `[sim.lidar] model`.
fn settings(path: Option<&Path>, lidar: Option<LidarModel>) -> Result<SimSettings> {
    let shown = path.unwrap_or(Path::new("--lidar"));
    let mut sim = match path {
        None => toml::Table::new(),
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|source| ConfigError::Read { path: path.to_path_buf(), source })?;
            let mut table: toml::Table = toml::from_str(&text)
                .map_err(|e| ConfigError::Parse { path: path.to_path_buf(), message: e.to_string() })?;
            match table.remove("sim") {
                None => toml::Table::new(),
                Some(toml::Value::Table(sim)) => sim,
                Some(_) => bail!("{}: [sim] must be a table", path.display()),
            }
        }
    };
    if let Some(model) = lidar {
        let name = toml::Value::String(model.as_str().into());
        let section = sim.entry("lidar").or_insert_with(|| toml::Value::Table(toml::Table::new()));
        let Some(section) = section.as_table_mut() else { bail!("{}: [sim.lidar] must be a table", shown.display()) };
        if let Some(given) = section.get("model").filter(|given| **given != name) {
            bail!("--lidar {model} but {} says [sim.lidar] model = {given}: give one", shown.display());
        }
        section.insert("model".into(), name);
    }
    let settings: SimSettings = toml::Value::Table(sim).try_into().map_err(|e: toml::de::Error| {
        ConfigError::Parse { path: shown.to_path_buf(), message: format!("in [sim]: {e}") }
    })?;
    settings.validate().map_err(|i| ConfigError::Invalid {
        path: shown.to_path_buf(),
        key: i.key,
        message: i.message,
    })?;
    Ok(settings)
}

pub fn run(args: Args, config: Option<&Path>) -> Result<()> {
    let settings = settings(config, args.lidar)?;
    if !(args.truth_spacing >= 0.005 && args.truth_spacing <= 1.0) {
        bail!("--truth-spacing must be in [0.005, 1] m, got {}", args.truth_spacing);
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    for name in FILES {
        let path = args.out.join(name);
        if path.exists() {
            if !args.force {
                bail!("{} exists: choose another --out or pass --force to replace it", path.display());
            }
            std::fs::remove_file(&path).with_context(|| format!("cannot remove {}", path.display()))?;
        }
    }
    let mut options = settings.scenario.clone();
    if let Some(n) = args.stops {
        if args.scenario != ScenarioName::Corridor {
            bail!("--stops is for --scenario corridor");
        }
        options.corridor_stops = n;
        options.validate().map_err(|i| anyhow::anyhow!("--stops: {}", i.message))?;
    }
    if let Some(n) = args.people {
        if args.scenario == ScenarioName::StaticPoses {
            bail!("--people is for --scenario corridor, loop or drone");
        }
        options.people = n;
        options.validate().map_err(|i| anyhow::anyhow!("--people: {}", i.message))?;
    }
    let scenario = Scenario::with_options(args.scenario, &options);
    let sim = Simulation::new(
        scenario,
        SimConfig {
            seed: args.seed,
            device: args.device,
            imu: settings.imu,
            device_errors: settings.device_errors,
            lidar: settings.lidar,
            rangefinder: kestrel_sim::RangefinderParams {
                enabled: args.rangefinder.or(settings.rangefinder.enabled),
                ..settings.rangefinder
            },
            ..SimConfig::default()
        },
    );
    let [recording, trajectory, cloud, calibration] = FILES.map(|f| args.out.join(f));
    let RecordingCounts { imu_samples, scans, points, ranges } = output::write_recording(&sim, &recording)?;
    let ranges = if ranges > 0 { format!(", {ranges} rangefinder samples") } else { String::new() };
    output::write_truth_trajectory(&sim, &trajectory)?;
    let truth_points = output::write_truth_cloud(&sim, args.truth_spacing, &cloud)?;
    output::write_truth_calibration(&sim, &calibration)?;
    let summary = format!(
        "kestrel sim {}: {:.1} s, seed {}, device {}, LiDAR {}\n  {}: {imu_samples} IMU samples, {scans} scans ({points} points){ranges}\n  {}\n  {}: {truth_points} points\n  {}\n",
        args.scenario,
        sim.scenario().duration_s(),
        args.seed,
        args.device,
        sim.config().lidar.model,
        recording.display(),
        trajectory.display(),
        cloud.display(),
        calibration.display()
    );
    std::io::stdout().lock().write_all(summary.as_bytes()).context("cannot write to stdout")?;
    Ok(())
}
