//! `kestrel demo [--out DIR]`: what kestrel does, in one command and on any machine.
//!
//! 1. simulates an IMU held still in many orientations and calibrates it (`sim static-poses`,
//!    `calibrate --recording`);
//! 2. simulates the paper's walk along a corridor with a 90° turn and four stops
//!    (`sim corridor`), the same simulated IMU on a backpack with a 2D LiDAR;
//! 3. plays it through the real multi-process pipeline in shared memory, as fast as it
//!    goes: `kestrel run` supervises kestrel-recorder, kestrel-mapper and kestrel-estimator,
//!    `kestrel replay --max` publishes the recording, nothing is dropped (blocking delivery);
//! 4. takes the corrected trajectory and the world points from what the recorder wrote,
//!    checks them against `kestrel process` on the same recording (the same code, offline:
//!    they must be identical) and evaluates them against the ground truth (`kestrel eval`);
//! 5. prints a table like the paper's;
//! 6. beyond the paper (with the corridor): simulates the same corridor walked without
//!    stopping and processes it with the standstill and the scan-matching correction
//!    (`kestrel process --correction`), each evaluated against the truth, in a second table
//!    (`nonstop/*/eval/trajectories.png` draws both).
//!
//! Every step is a real `kestrel` command run as a child process, exactly as a user would
//! run it; their output is kept in `DIR/logs/`.
//!
//! With `--view`, `kestrel run` also starts kestrel-viewer (on `--bind`, default
//! 127.0.0.1:8765) and the walk is replayed at its recorded pace, so that Foxglove or
//! Lichtblick can watch the experiment; on a terminal the demo waits for Enter before it
//! stops the pipeline, so the finished map can be looked at.

use std::fmt::Write as _;
use std::io::IsTerminal as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use kestrel_recording::{Recording, Sample};
use kestrel_runtime::Bus;
use kestrel_types::{Pose, Topic, WorldPoint};

use crate::process;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Directory for everything the demo writes (replaced if it holds an earlier demo).
    #[arg(long, default_value = "kestrel-demo", value_name = "DIR")]
    out: PathBuf,
    /// Noise seed of the simulated runs (the calibration run uses SEED, the walk SEED + 1).
    #[arg(long, default_value_t = 1, value_name = "N")]
    seed: u64,
    /// The simulated walk: `corridor` (the paper's experiment) or `loop`.
    #[arg(long, default_value = "corridor", value_name = "NAME")]
    scenario: String,
    /// Keep kestrel-viewer up while the walk is replayed at its recorded pace: connect
    /// Foxglove or Lichtblick to ws://ADDR (layout: config/foxglove-layout.json).
    #[arg(long)]
    view: bool,
    /// With --view: the viewer's ADDR:PORT.
    #[arg(long, default_value = "127.0.0.1:8765", value_name = "ADDR:PORT", requires = "view")]
    bind: String,
    /// With --view: how fast the walk is replayed (1: its recorded pace, 2: twice as fast).
    #[arg(long, default_value_t = 1.0, value_name = "X", requires = "view")]
    pace: f64,
}

/// Runs `kestrel <args>` to completion, its output into `logs/<name>.log`; fails with the
/// log's tail when the command fails.
fn kestrel(out: &Path, name: &str, args: &[&str]) -> Result<String> {
    let exe = std::env::current_exe()?;
    let output = Command::new(&exe)
        .args(args)
        .stdin(Stdio::null())
        .output()
        .with_context(|| format!("running kestrel {name}"))?;
    let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    let log = out.join("logs").join(format!("{name}.log"));
    std::fs::write(&log, format!("$ kestrel {}\n{stdout}{stderr}", args.join(" ")))?;
    if !output.status.success() {
        let tail: Vec<&str> = stderr.lines().rev().take(15).collect();
        bail!(
            "`kestrel {}` failed ({}):\n{}",
            args.join(" "),
            output.status,
            tail.into_iter().rev().collect::<Vec<_>>().join("\n")
        );
    }
    Ok(stdout)
}

/// "mean ± std" after `label` in the calibrate report, e.g. `|a| after:  9.8066 ± 0.0027`.
fn figure(report: &str, label: &str) -> Option<(f64, f64)> {
    let line = report.lines().find(|l| l.trim_start().starts_with(label))?;
    let rest = line.trim_start().strip_prefix(label)?;
    let mut parts = rest.split('±');
    let mean = parts.next()?.trim().parse().ok()?;
    let std = parts.next()?.split_whitespace().next()?.parse().ok()?;
    Some((mean, std))
}

/// The configuration files of the demo's pipeline, all on their own prefix; with a viewer
/// on `view` when given.
fn write_pipeline_configs(dir: &Path, prefix: &str, calibration: &Path, map: &Path, view: Option<&str>) -> Result<()> {
    std::fs::create_dir_all(dir)?;
    let bus = format!("[bus]\nprefix = \"{prefix}\"\n");
    let viewer = if view.is_some() { "\"viewer\", " } else { "" };
    std::fs::write(
        dir.join("kestrel.toml"),
        format!(
            "{bus}\n[run]\ndaemons = [{viewer}\"recorder\", \"mapper\", \"estimator\"]\n# A demo that fails should fail, not retry.\nrestart_initial_ms = 600000\nrestart_max_ms = 600000\n"
        ),
    )?;
    if let Some(bind) = view {
        std::fs::write(dir.join("viewer.toml"), format!("{bus}\n[server]\nbind = \"{bind}\"\n"))?;
    }
    std::fs::write(
        dir.join("estimator.toml"),
        format!(
            "{bus}\n[calibration]\nfile = \"{}\"\n\n[outputs]\n# Replayed as fast as it goes: wait for slow consumers instead of dropping.\ndelivery = \"blocking\"\nblocking_timeout_ms = 30000\n\n[estimator.standstill]\nmode = \"lidar\"\n\n[checkpoint]\n# One replay, nothing to go on from.\ninterval_ms = 0\n",
            calibration.display()
        ),
    )?;
    std::fs::write(dir.join("mapper.toml"), format!("{bus}\n[mapper]\nsave_on_exit = \"{}\"\n", map.display()))?;
    std::fs::write(
        dir.join("recorder.toml"),
        format!(
            "{bus}\n[record]\ntopics = [\"pose/live\", \"pose/corrected\", \"motion\", \"points\"]\nros2 = [\"pose/corrected\", \"points\"]\n\n[output]\ndir = \"{}\"\nname = \"pipeline\"\n",
            dir.join("recordings").display()
        ),
    )?;
    Ok(())
}

/// Waits until the pipeline's daemons have subscribed where the replay will publish and
/// where the estimator will: nothing published is then missed. A viewer subscribes to
/// each of these topics too (`with_viewer`), so it is counted: else it could stand in for
/// an estimator not yet up, which then missed the first sample.
fn wait_for_pipeline(prefix: &str, daemons: &mut Child, with_viewer: bool) -> Result<()> {
    let viewer = usize::from(with_viewer);
    let bus = Bus::new(&format!("kestrel-demo-{}", std::process::id()), prefix)?;
    let deadline = Instant::now() + Duration::from_secs(60);
    let ready = |topic: Topic, subscribers: usize| -> Result<bool> {
        Ok(bus.port_counts(topic)?.is_some_and(|c| c.subscribers >= subscribers))
    };
    loop {
        if ready(Topic::ImuRaw, 1 + viewer)?
            && ready(Topic::LidarScan, 1 + viewer)?
            && ready(Topic::Points, 2 + viewer)?
            && ready(Topic::PoseCorrected, 1 + viewer)?
            && ready(Topic::PoseLive, 1 + viewer)?
        {
            return Ok(());
        }
        if let Some(status) = daemons.try_wait()? {
            bail!("the pipeline stopped before it was ready ({status}); see logs/pipeline.log");
        }
        if Instant::now() > deadline {
            bail!("the pipeline did not subscribe within 60 s; see logs/pipeline.log");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// What the pipeline's recorder wrote.
struct PipelineOutput {
    live_poses: u64,
    corrected: Vec<Pose>,
    cloud: Vec<(WorldPoint, u64)>,
    standstills: u64,
}

fn read_pipeline_recording(dir: &Path) -> Result<PipelineOutput> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    files.sort();
    if files.is_empty() {
        bail!("the recorder wrote no file into {}", dir.display());
    }
    let mut out = PipelineOutput { live_poses: 0, corrected: Vec::new(), cloud: Vec::new(), standstills: 0 };
    for file in files {
        let rec = Recording::open(&file)?;
        for m in rec.messages()? {
            match m?.sample {
                Sample::PoseLive(_) => out.live_poses += 1,
                Sample::PoseCorrected(c) => out.corrected.extend_from_slice(&c.elements),
                Sample::Points(c) => out.cloud.extend(c.elements.iter().map(|p| (*p, c.header.scan_seq))),
                Sample::Motion(e) if e.event_kind() == Some(kestrel_types::MotionEventKind::StandstillBegan) => {
                    out.standstills += 1
                }
                _ => {}
            }
        }
    }
    Ok(out)
}

/// The corridor walked without stopping (`sim --stops 0`, the walk's seed and device),
/// through `kestrel process` with the standstill and the scan-matching correction, each
/// evaluated against the truth (the standstill run's figure sets the other beside it);
/// returns both `eval.json`s.
fn nonstop_corridor(
    out: &Path,
    seed: &str,
    calibration: &str,
    estimator_config: &str,
) -> Result<[serde_json::Value; 2]> {
    let path = |p: &str| out.join(p).display().to_string();
    kestrel(
        out,
        "sim-nonstop",
        &[
            "sim",
            "--scenario",
            "corridor",
            "--stops",
            "0",
            "--out",
            &path("nonstop/sim"),
            "--seed",
            seed,
            "--device",
            "1",
        ],
    )?;
    let mut evals = Vec::new();
    for correction in ["standstill", "scan-matching"] {
        let run = format!("nonstop/{correction}");
        kestrel(
            out,
            &format!("process-nonstop-{correction}"),
            &[
                "--config",
                estimator_config,
                "process",
                &path("nonstop/sim/recording.mcap"),
                "--standstill",
                "lidar",
                "--correction",
                correction,
                "--calibration",
                calibration,
                "--out",
                &path(&run),
            ],
        )?;
    }
    for (correction, other) in [("standstill", "scan-matching"), ("scan-matching", "standstill")] {
        let run = format!("nonstop/{correction}");
        let compare = format!("{other}={}", path(&format!("nonstop/{other}/trajectory.csv")));
        kestrel(
            out,
            &format!("eval-nonstop-{correction}"),
            &[
                "eval",
                "--cloud",
                &path(&format!("{run}/cloud.ply")),
                "--truth",
                &path("nonstop/sim/truth_cloud.ply"),
                "--trajectory",
                &path(&format!("{run}/trajectory.csv")),
                "--label",
                correction,
                "--compare",
                &compare,
                "--truth-trajectory",
                &path("nonstop/sim/truth_trajectory.csv"),
                "--out",
                &path(&format!("{run}/eval")),
            ],
        )?;
        evals.push(serde_json::from_str(&std::fs::read_to_string(out.join(&run).join("eval/eval.json"))?)?);
    }
    let [a, b]: [serde_json::Value; 2] = evals.try_into().map_err(|_| anyhow::anyhow!("two evaluations"))?;
    Ok([a, b])
}

fn cm(v: Option<f64>) -> String {
    v.map_or_else(|| "–".to_string(), |m| format!("{:.2} cm", m * 100.0))
}

fn m(v: Option<f64>) -> String {
    v.map_or_else(|| "–".to_string(), |m| format!("{m:.3} m"))
}

pub fn run(args: Args) -> Result<()> {
    if !(args.pace > 0.0 && args.pace.is_finite()) {
        anyhow::bail!("--pace must be a positive number (1: the recorded pace), not {}", args.pace);
    }
    let out = &args.out;
    if out.join("demo.md").is_file() || out.join("logs").is_dir() {
        std::fs::remove_dir_all(out).with_context(|| format!("clearing the earlier demo in {}", out.display()))?;
    }
    std::fs::create_dir_all(out.join("logs")).with_context(|| format!("creating {}", out.display()))?;
    let out = &out.canonicalize()?;
    let path = |p: &str| out.join(p).display().to_string();
    let seed = args.seed.to_string();
    let walk_seed = (args.seed + 1).to_string();
    let started = Instant::now();
    let steps = if args.scenario == "corridor" { 7 } else { 6 };
    let step = |n: u32, what: &str| {
        let n = n.min(steps);
        eprintln!("kestrel demo [{n}/{steps}] {what} ({:.1} s)", started.elapsed().as_secs_f64());
    };

    step(1, "simulating the IMU in 24 still orientations and calibrating it");
    kestrel(
        out,
        "sim-static-poses",
        &["sim", "--scenario", "static-poses", "--out", &path("calibration_run"), "--seed", &seed, "--device", "1"],
    )?;
    let report = kestrel(
        out,
        "calibrate",
        &["calibrate", "--recording", &path("calibration_run/recording.mcap"), "--out", &path("calibration.toml")],
    )?;
    let before = figure(&report, "|a| before:");
    let after = figure(&report, "|a| after:");

    step(2, &format!("simulating the {} walk (IMU + 2D LiDAR)", args.scenario));
    kestrel(
        out,
        "sim-walk",
        &["sim", "--scenario", &args.scenario, "--out", &path("sim"), "--seed", &walk_seed, "--device", "1"],
    )?;

    step(3, "playing it through kestrel-estimator, kestrel-mapper and kestrel-recorder in shared memory");
    let prefix = format!("kestrel_demo_{}", std::process::id());
    let pipeline = out.join("pipeline");
    let view = args.view.then_some(args.bind.as_str());
    write_pipeline_configs(&pipeline, &prefix, &out.join("calibration.toml"), &out.join("map.ply"), view)?;
    let log = std::fs::File::create(out.join("logs/pipeline.log"))?;
    let mut daemons = Command::new(std::env::current_exe()?)
        .arg("--config")
        .arg(pipeline.join("kestrel.toml"))
        .arg("run")
        .stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log)
        .spawn()
        .context("starting kestrel run")?;
    let played = wait_for_pipeline(&prefix, &mut daemons, args.view).and_then(|()| {
        let config = pipeline.join("kestrel.toml").display().to_string();
        // Watched: at the recorded pace. Else as fast as the pipeline takes it.
        let rate = args.pace.to_string();
        let pace: &[&str] = if args.view { &["--rate", &rate] } else { &["--max"] };
        if args.view {
            eprintln!(
                "kestrel demo: kestrel-viewer serves the walk on ws://{}: open Foxglove or Lichtblick, \"Open connection\", Foxglove WebSocket, that address (layout: config/foxglove-layout.json)",
                args.bind
            );
        }
        let recording = path("sim/recording.mcap");
        let mut replay = vec!["--config", &config, "replay", &recording];
        replay.extend_from_slice(pace);
        replay.extend_from_slice(&["--topics", "imu/raw,lidar/scan", "--give-up-s", "30"]);
        let played = kestrel(out, "replay", &replay);
        if args.view && std::io::stdin().is_terminal() {
            eprintln!("kestrel demo: the walk is over; press Enter to stop the pipeline and the viewer");
            let mut line = String::new();
            let _ = std::io::stdin().read_line(&mut line);
        }
        played
    });
    // SIGINT, as Ctrl-C would: the supervisor stops the estimator (which flushes its last
    // phase), then the mapper (which writes map.ply), then the recorder.
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(daemons.id() as i32, libc::SIGINT) };
    let status = daemons.wait()?;
    played?;
    if !status.success() {
        bail!("the pipeline did not stop cleanly ({status}); see logs/pipeline.log");
    }

    step(4, "reading what the recorder wrote and checking it against `kestrel process`");
    let live = read_pipeline_recording(&pipeline.join("recordings"))?;
    process::estimate::write_trajectory(&out.join("trajectory.csv"), &live.corrected)?;
    crate::process::recording::write_cloud(&out.join("cloud.ply"), &live.cloud)?;
    let calibration = path("calibration.toml");
    let estimator_config = pipeline.join("estimator.toml").display().to_string();
    kestrel(
        out,
        "process",
        &[
            "--config",
            &estimator_config,
            "process",
            &path("sim/recording.mcap"),
            "--standstill",
            "lidar",
            "--calibration",
            &calibration,
            "--out",
            &path("offline"),
        ],
    )?;
    kestrel(
        out,
        "process-uncalibrated",
        &[
            "--config",
            &estimator_config,
            "process",
            &path("sim/recording.mcap"),
            "--standstill",
            "lidar",
            "--out",
            &path("uncalibrated"),
        ],
    )?;
    std::fs::copy(out.join("offline/trajectory_raw.csv"), out.join("trajectory_raw.csv"))?;
    let offline = std::fs::read_to_string(out.join("offline/trajectory.csv"))?;
    let identical = offline == std::fs::read_to_string(out.join("trajectory.csv"))?;
    let imu_samples = kestrel_recording::RecordingInfo::scan(&Recording::open(out.join("sim/recording.mcap"))?)?
        .channels
        .values()
        .filter(|c| c.kestrel_topic == Some(Topic::ImuRaw))
        .map(|c| c.messages)
        .sum::<u64>();

    step(5, "evaluating against the ground truth");
    let truth = |p: &str| path(&format!("sim/{p}"));
    kestrel(
        out,
        "eval",
        &[
            "eval",
            "--cloud",
            &path("cloud.ply"),
            "--truth",
            &truth("truth_cloud.ply"),
            "--trajectory",
            &path("trajectory.csv"),
            "--truth-trajectory",
            &truth("truth_trajectory.csv"),
            "--trajectory-raw",
            &path("trajectory_raw.csv"),
            "--out",
            &path("."),
        ],
    )?;
    kestrel(
        out,
        "eval-uncalibrated",
        &[
            "eval",
            "--cloud",
            &path("uncalibrated/cloud.ply"),
            "--truth",
            &truth("truth_cloud.ply"),
            "--trajectory",
            &path("uncalibrated/trajectory.csv"),
            "--truth-trajectory",
            &truth("truth_trajectory.csv"),
            "--out",
            &path("uncalibrated/eval"),
        ],
    )?;
    let eval: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("eval.json"))?)?;
    let uncal: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("uncalibrated/eval/eval.json"))?)?;
    let raw_eval = kestrel(
        out,
        "eval-raw",
        &[
            "eval",
            "--cloud",
            &path("cloud.ply"),
            "--truth",
            &truth("truth_cloud.ply"),
            "--trajectory",
            &path("trajectory_raw.csv"),
            "--truth-trajectory",
            &truth("truth_trajectory.csv"),
            "--out",
            &path("raw_eval"),
        ],
    );
    let raw: Option<serde_json::Value> = raw_eval
        .ok()
        .and_then(|_| std::fs::read_to_string(out.join("raw_eval/eval.json")).ok())
        .and_then(|t| serde_json::from_str(&t).ok());
    let f = |v: &serde_json::Value, k: &str| v.get(k).and_then(serde_json::Value::as_f64);

    // Beyond the paper (issue 15): the same corridor walked without stopping, where the
    // paper's correction has no standstill to correct at, with both corrections.
    let nonstop = if args.scenario == "corridor" {
        step(6, "simulating the corridor walked without stopping and processing it with both corrections");
        Some(nonstop_corridor(out, &walk_seed, &calibration, &estimator_config)?)
    } else {
        None
    };

    step(7, "done");
    let mut t = String::new();
    let _ = writeln!(t, "# kestrel demo: the paper's experiment, simulated\n");
    let _ = writeln!(t, "| | kestrel (this run) | without calibration | paper |");
    let _ = writeln!(t, "| --- | --- | --- | --- |");
    for (label, key, paper) in [
        ("50 % of points deviate less than", "p50", "–"),
        ("70 %", "p70", "9.77 cm"),
        ("90 %", "p90", "21.46 cm"),
        ("95 %", "p95", "–"),
    ] {
        let _ = writeln!(t, "| {label} | {} | {} | {paper} |", cm(f(&eval, key)), cm(f(&uncal, key)));
    }
    let _ = writeln!(
        t,
        "| end-point drift, with LiDAR drift removal | {} | {} | – |",
        m(f(&eval, "end_drift")),
        m(f(&uncal, "end_drift"))
    );
    let _ = writeln!(
        t,
        "| end-point drift, without drift removal | {} | – | – |",
        m(raw.as_ref().and_then(|r| f(r, "end_drift")))
    );
    let _ = writeln!(
        t,
        "| trajectory error (ATE RMSE), with drift removal | {} | {} | – |",
        m(f(&eval, "ate_rmse")),
        m(f(&uncal, "ate_rmse"))
    );
    let fig = |v: Option<(f64, f64)>| v.map_or_else(|| "–".into(), |(a, b)| format!("{a:.3} ± {b:.3} m/s²"));
    let _ = writeln!(t, "| \\|a\\| at rest, before calibration | {} | | 9.846 ± 0.509 m/s² |", fig(before));
    let _ = writeln!(t, "| \\|a\\| at rest, after calibration | {} | | 9.808 ± 0.017 m/s² |", fig(after));
    if let Some([standstill, matching]) = &nonstop {
        let _ = writeln!(t, "\n## The corridor walked without stopping (`kestrel process`, beyond the paper)\n");
        let _ = writeln!(t, "| | standstill correction (default) | scan-matching correction |");
        let _ = writeln!(t, "| --- | --- | --- |");
        for (label, key) in [("70 % of points deviate less than", "p70"), ("90 %", "p90")] {
            let _ = writeln!(t, "| {label} | {} | {} |", cm(f(standstill, key)), cm(f(matching, key)));
        }
        let _ =
            writeln!(t, "| end-point drift | {} | {} |", m(f(standstill, "end_drift")), m(f(matching, "end_drift")));
        let _ = writeln!(
            t,
            "| trajectory error (ATE RMSE) | {} | {} |",
            m(f(standstill, "ate_rmse")),
            m(f(matching, "ate_rmse"))
        );
    }
    let _ = writeln!(
        t,
        "\nPipeline: {imu_samples} IMU samples replayed through shared memory, {} live poses and {} corrected poses recorded, {} standstills, {} world points; live pipeline and `kestrel process` {}.",
        live.live_poses,
        live.corrected.len(),
        live.standstills,
        live.cloud.len(),
        if identical { "gave identical trajectories" } else { "DIFFER (see offline/trajectory.csv)" }
    );
    let _ = writeln!(
        t,
        "\nFiles in {}: cloud.ply, map.ply, trajectory.csv, trajectory_raw.csv, eval.json, eval.md, deviation_histogram.png, trajectories.png, cloud_deviation.ply; logs/ has every command's output.",
        out.display()
    );
    std::fs::write(out.join("demo.md"), &t)?;
    print!("{t}");
    eprintln!("kestrel demo: {:.1} s", started.elapsed().as_secs_f64());
    if live.live_poses != imu_samples {
        bail!("the pipeline published {} live poses for {imu_samples} IMU samples", live.live_poses);
    }
    if !identical {
        bail!("the live pipeline's corrected trajectory differs from `kestrel process` on the same recording");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_calibration_figures_of_the_calibrate_report() {
        let report =
            "static intervals: 26\n|a| before: 10.0517 ± 0.1630 (input units)\n|a| after:  9.8066 ± 0.0027 m/s²\n";
        assert_eq!(figure(report, "|a| before:"), Some((10.0517, 0.1630)));
        assert_eq!(figure(report, "|a| after:"), Some((9.8066, 0.0027)));
        assert_eq!(figure(report, "|g|:"), None);
    }
}
