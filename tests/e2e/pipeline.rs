//! The live pipeline as real processes: `kestrel run` supervising the five daemons on the
//! simulator, a daemon killed with SIGKILL and restarted, the demo (live pipeline equal to
//! `kestrel process`), a Python consumer of the live estimator, clean SIGTERM and
//! configuration errors of every daemon.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use kestrel_tests::*;
use serde_json::Value;

const DAEMONS: [&str; 8] = ["imu", "lidar", "range", "estimator", "mapper", "recorder", "viewer", "bridge"];

/// The shipped config/ files with the prefix, the recorder's directory and the mapper's
/// exit file moved into `dir`.
pub(crate) fn pipeline_configs(dir: &Path, prefix: &str) -> PathBuf {
    for name in DAEMONS.iter().map(|d| format!("{d}.toml")).chain(["kestrel.toml".to_string()]) {
        let text = std::fs::read_to_string(repo_root().join("config").join(&name)).expect("shipped config");
        let mut text = text.replace("prefix = \"kestrel\"", &format!("prefix = \"{prefix}\""));
        if name == "recorder.toml" {
            text = text.replace("dir = \"recordings\"", &format!("dir = \"{}\"", dir.join("recordings").display()));
        }
        if name == "estimator.toml" {
            text = text.replace("dir = \"\"", &format!("dir = \"{}\"", dir.display()));
        }
        if name == "mapper.toml" {
            text =
                text.replace("save_on_exit = \"\"", &format!("save_on_exit = \"{}\"", dir.join("map.ply").display()));
        }
        std::fs::write(dir.join(&name), text).expect("write config");
    }
    dir.join("kestrel.toml")
}

pub(crate) fn kestrel(config: &Path) -> Command {
    let mut c = Command::new(bin("kestrel"));
    c.arg("--config").arg(config);
    c
}

pub(crate) fn recordings(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir.join("recordings"))
        .map(|d| {
            d.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.extension().is_some_and(|x| x == "mcap")).collect()
        })
        .unwrap_or_default();
    files.sort();
    files
}

/// `kestrel info --json` of a recording: channel topic -> (messages, seq gaps missed).
pub(crate) fn info(file: &Path) -> Value {
    let (status, out, err) = run(Command::new(bin("kestrel")).arg("info").arg("--json").arg(file));
    assert!(status.success(), "kestrel info: {err}");
    serde_json::from_str(&out).unwrap_or_else(|e| panic!("info JSON: {e}\n{out}"))
}

pub(crate) fn channel<'a>(info: &'a Value, topic: &str) -> &'a Value {
    info["channels"]
        .as_array()
        .and_then(|cs| cs.iter().find(|c| c["topic"] == topic))
        .unwrap_or_else(|| panic!("no channel {topic} in {info}"))
}

fn vertex_count(ply: &Path) -> usize {
    let bytes = std::fs::read(ply).unwrap_or_else(|e| panic!("{}: {e}", ply.display()));
    let head = String::from_utf8_lossy(&bytes[..bytes.len().min(1024)]).into_owned();
    head.lines()
        .find_map(|l| l.strip_prefix("element vertex "))
        .and_then(|n| n.trim().parse().ok())
        .expect("vertex count")
}

/// Changes `[run]` settings of the run file `config`: each (from, to) line replaced.
pub(crate) fn edit_run_file(config: &Path, edits: &[(&str, &str)]) {
    let mut text = std::fs::read_to_string(config).expect("run file");
    for (from, to) in edits {
        assert!(text.contains(from), "`{from}` not in the run file");
        text = text.replace(from, to);
    }
    std::fs::write(config, text).expect("write run file");
}

/// The pid of the running `kestrel-<daemon>` that reads its file from `dir`.
fn daemon_pid(dir: &Path, daemon: &str) -> Option<i32> {
    let (_, out, _) = run(Command::new("pgrep")
        .arg("-f")
        .arg(format!("kestrel-{daemon} --config {}", dir.join(format!("{daemon}.toml")).display())));
    out.lines().next().and_then(|l| l.trim().parse().ok())
}

/// `kestrel run` on the run file `config`, once it says all its daemons were started.
pub(crate) fn ready_pipeline(config: &Path) -> Proc {
    ready_pipeline_with(config, &[])
}

/// [`ready_pipeline`] with `env` added to its environment.
fn ready_pipeline_with(config: &Path, env: &[(&str, &std::ffi::OsStr)]) -> Proc {
    let supervisor = Proc::spawn("kestrel run", kestrel(config).arg("run").envs(env.iter().copied()));
    let ready = wait_for(Duration::from_secs(30), || supervisor.stderr().contains("daemons ready").then_some(()));
    assert!(ready.is_some(), "kestrel run not ready:\n{}", supervisor.stderr());
    supervisor
}

/// Live poses arrive (two of them).
fn assert_pose_flows(config: &Path, supervisor: &Proc) {
    let (status, out, err) = run(kestrel(config).args(["echo", "pose/live", "--json", "-n", "2"]));
    assert!(status.success() && out.lines().count() == 2, "pose/live: {err}\n{}", supervisor.stderr());
}

/// Ctrl-C, and the supervisor stops everything and exits 0.
pub(crate) fn stop_cleanly(mut supervisor: Proc) {
    supervisor.signal(libc::SIGINT);
    assert!(supervisor.wait_timeout(Duration::from_secs(30)).is_some_and(|s| s.success()), "{}", supervisor.stderr());
}

#[test]
fn the_whole_pipeline_on_the_simulator_loses_nothing_and_writes_the_map() {
    let dir = scratch_dir("pipeline");
    let config = pipeline_configs(&dir, &unique_prefix("pipeline"));
    let mut supervisor = Proc::spawn("kestrel run", kestrel(&config).arg("run"));
    // About 25 s of the looping walk: several stops, so corrected points exist.
    std::thread::sleep(Duration::from_secs(25));
    supervisor.signal(libc::SIGINT);
    let status = supervisor.wait_timeout(Duration::from_secs(30)).expect("kestrel run stops");
    let log = supervisor.stderr();
    assert!(status.success(), "kestrel run: {status}\n{log}");
    assert!(!log.contains("restarting"), "a daemon died:\n{log}");

    let files = recordings(&dir);
    assert_eq!(files.len(), 1, "{files:?}");
    let info = info(&files[0]);
    let imu = channel(&info, "/kestrel/imu/raw")["messages"].as_u64().expect("count");
    let live = channel(&info, "/kestrel/pose/live")["messages"].as_u64().expect("count");
    assert!(imu > 20 * 240, "{imu} IMU samples in 25 s");
    // Every IMU sample the recorder saw has its live pose (the estimator may have taken the
    // last few after the recorder stopped listening... it stops last, so none).
    assert_eq!(live, imu, "a pose/live for every IMU sample");
    for c in info["channels"].as_array().expect("channels") {
        if c["message_encoding"] == "kestrel-repr-c" {
            assert_eq!(c["seq_gaps"]["missed"].as_u64().unwrap_or(0), 0, "seq gaps on {}", c["topic"]);
        }
    }
    let points = channel(&info, "/kestrel/points")["messages"].as_u64().expect("count");
    assert!(points > 0, "no corrected points in 25 s:\n{log}");
    assert!(vertex_count(&dir.join("map.ply")) > 1000, "map.ply");
}

#[test]
fn a_killed_lidar_daemon_is_restarted_and_the_pose_never_stops() {
    let _cores = cores();
    let dir = scratch_dir("pipeline_kill");
    let config = pipeline_configs(&dir, &unique_prefix("pipeline_kill"));
    edit_run_file(&config, &[("restart_initial_ms = 500", "restart_initial_ms = 300")]);
    let supervisor = Proc::spawn("kestrel run", kestrel(&config).arg("run"));
    let lidar_pid = || daemon_pid(&dir, "lidar");
    let first = wait_for(Duration::from_secs(20), lidar_pid).expect("kestrel-lidar is running");
    // Scans flow before the kill.
    let (status, _, err) = run(kestrel(&config).args(["echo", "lidar/scan", "--json", "-n", "2"]));
    assert!(status.success(), "{err}");

    // Watch pose/live across the kill.
    let watcher = Proc::spawn("hz pose/live", kestrel(&config).args(["hz", "pose/live", "--json", "--duration", "6"]));
    // And the scans: their publisher's restart is counted, not hidden (its seq starts at 0).
    let scan_watcher =
        Proc::spawn("hz lidar/scan", kestrel(&config).args(["hz", "lidar/scan", "--json", "--duration", "6"]));
    std::thread::sleep(Duration::from_millis(1500));
    // SAFETY: kill(2) on the daemon's pid.
    unsafe { libc::kill(first, libc::SIGKILL) };
    let restarted = wait_for(Duration::from_secs(20), || lidar_pid().filter(|&p| p != first));
    assert!(restarted.is_some(), "kestrel-lidar was not restarted:\n{}", supervisor.stderr());

    let reports: Vec<Value> =
        watcher.lines_until_eof(Duration::from_secs(20)).iter().filter_map(|l| serde_json::from_str(l).ok()).collect();
    // The simulated IMU runs at 250 Hz. Every one-second window keeps at least half of that
    // (CI runs the other e2e tests beside this one on two cores: a window has dipped to 196
    // Hz there), and over the whole watch at least 90 % arrived.
    let rates: Vec<f64> = reports.iter().filter_map(|r| r["rate_hz"].as_f64()).collect();
    assert!(rates.len() >= 4 && rates.iter().all(|&r| r > 125.0), "pose/live while the LiDAR was down: {reports:?}");
    let mean = rates.iter().sum::<f64>() / rates.len() as f64;
    assert!(mean > 225.0, "pose/live while the LiDAR was down: {reports:?}");
    let scan_lines = scan_watcher.lines_until_eof(Duration::from_secs(20));
    let summary: Value = scan_lines
        .iter()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .find(|v| v.get("total").is_some())
        .expect("kestrel hz prints a summary");
    assert_eq!(summary["restarts"], 1, "{summary}");

    // Scans flow again from the restarted daemon (a new publisher: seq from 0).
    let (status, out, err) = run(kestrel(&config).args(["echo", "lidar/scan", "--json", "-n", "2"]));
    assert!(status.success(), "{err}");
    let scan: Value = serde_json::from_str(out.lines().next().expect("a scan")).expect("JSON");
    assert!(scan["seq"].as_u64().is_some_and(|s| s < 100), "{scan}");
    let log = supervisor.stderr();
    assert!(log.contains("kestrel-lidar was killed by signal 9; restarting"), "{log}");
    stop_cleanly(supervisor);
}

#[test]
fn a_killed_estimator_goes_on_from_its_checkpoint_not_from_the_origin() {
    killed_estimator_resumes("pipeline_resume", "standstill");
}

#[test]
fn a_killed_estimator_with_scan_matching_goes_on_from_its_kalman_filter_s_checkpoint() {
    // The live daemon in this mode: the whole pipeline on the simulated loop, killed while
    // walking, resumed where the filter was.
    killed_estimator_resumes("pipeline_resume_matching", "scan-matching");
}

/// The shipped pipeline with `[estimator] correction`; the estimator SIGKILLed while
/// walking once it has a checkpoint; the restarted one goes on from it.
fn killed_estimator_resumes(test: &str, correction: &str) {
    let _cores = cores();
    let dir = scratch_dir(test);
    let prefix = unique_prefix(test);
    let config = pipeline_configs(&dir, &prefix);
    edit_run_file(&config, &[("restart_initial_ms = 500", "restart_initial_ms = 300")]);
    edit_run_file(
        &dir.join("estimator.toml"),
        &[("correction = \"standstill\"", &format!("correction = \"{correction}\""))],
    );
    let supervisor = Proc::spawn("kestrel run", kestrel(&config).arg("run"));
    let file = dir.join(format!("kestrel-estimator.{prefix}.checkpoint"));
    let read = || -> Option<Value> { serde_json::from_str(&std::fs::read_to_string(&file).ok()?).ok() };
    // A checkpoint exists once the estimator has seen a standstill; kill it while walking.
    let walking = wait_for(Duration::from_secs(60), || {
        let c = read()?;
        let v = &c["checkpoint"]["velocity_m_s"];
        let speed = (0..3).map(|i| v[i].as_f64().unwrap_or(0.0).powi(2)).sum::<f64>().sqrt();
        (speed > 0.3).then_some(())
    });
    assert!(walking.is_some(), "no checkpoint under motion in 60 s:\n{}", supervisor.stderr());
    let first = daemon_pid(&dir, "estimator").expect("kestrel-estimator is running");
    // SAFETY: kill(2) on the daemon's pid.
    unsafe { libc::kill(first, libc::SIGKILL) };
    let left = read().expect("the checkpoint the killed estimator left");
    let restarted = wait_for(Duration::from_secs(20), || daemon_pid(&dir, "estimator").filter(|&p| p != first));
    assert!(restarted.is_some(), "kestrel-estimator was not restarted:\n{}", supervisor.stderr());

    let (status, out, err) = run(kestrel(&config).args(["echo", "pose/live", "--json", "-n", "1"]));
    assert!(status.success(), "{err}");
    let pose: Value = serde_json::from_str(out.lines().next().expect("a pose")).expect("JSON");
    assert_eq!(pose["motion_state"], "degraded", "{pose}\n{}", supervisor.stderr());
    let apart = (0..3)
        .map(|i| {
            (pose["position_m"][i].as_f64().unwrap() - left["checkpoint"]["position_m"][i].as_f64().unwrap()).powi(2)
        })
        .sum::<f64>()
        .sqrt();
    // The IMU went on while no estimator ran (about half a second at walking speed), and
    // the restarted one does not extrapolate across that; it is not back at the origin.
    assert!(apart < 1.0, "restarted {apart} m from where it was killed: {pose} / {left}");
    assert_eq!(pose["correction_epoch"], left["checkpoint"]["correction_epoch"], "{pose}");
    let log = supervisor.stderr();
    assert!(log.contains("resumed from the last checkpoint"), "{log}");
    stop_cleanly(supervisor);
}

/// The supervisor's start order (consumers first).
const START_ORDER: [&str; 5] = ["recorder", "mapper", "estimator", "lidar", "imu"];

/// `kestrel list --json` now: service path (after the prefix) -> (publishers, subscribers).
fn port_counts(config: &Path) -> std::collections::HashMap<String, (u64, u64)> {
    let (status, out, err) = run(kestrel(config).args(["list", "--json"]));
    assert!(status.success(), "kestrel list: {err}");
    out.lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter_map(|v| {
            let service = v["service"].as_str()?;
            let topic = service.split_once('/').map_or(service, |(_, t)| t).to_string();
            Some((topic, (v["publishers"].as_u64()?, v["subscribers"].as_u64()?)))
        })
        .collect()
}

#[test]
fn kestrel_run_starts_each_daemon_once_the_one_before_is_ready_and_then_says_ready() {
    use std::os::unix::net::UnixDatagram;
    let dir = scratch_dir("pipeline_ready");
    let config = pipeline_configs(&dir, &unique_prefix("pipeline_ready"));
    let socket_path = dir.join("notify.sock");
    let socket = UnixDatagram::bind(&socket_path).expect("bind notify socket");
    socket.set_read_timeout(Some(Duration::from_secs(30))).expect("timeout");
    let mut supervisor = Proc::spawn("kestrel run", kestrel(&config).arg("run").env("NOTIFY_SOCKET", &socket_path));
    let mut buf = [0u8; 512];
    let received = |buf: &mut [u8]| -> String {
        let n = socket
            .recv(buf)
            .unwrap_or_else(|e| panic!("no notification from kestrel run ({e}):\n{}", supervisor.stderr()));
        String::from_utf8_lossy(&buf[..n]).into_owned()
    };
    let mut first = received(&mut buf);
    while !first.contains("READY=1") {
        first = received(&mut buf);
    }
    // At READY every daemon has opened its ports: a consumer started after this sees the
    // whole pipeline, and no producer published before its consumers subscribed.
    let counts = port_counts(&config);
    let at_least = |topic: &str, publishers: u64, subscribers: u64| {
        let c = counts.get(topic).copied().unwrap_or_default();
        assert!(
            c.0 >= publishers && c.1 >= subscribers,
            "{topic}: {c:?} at READY=1 (want {publishers} pub, {subscribers} sub): {counts:?}"
        );
    };
    at_least("imu/raw", 1, 2); // estimator, recorder
    at_least("lidar/scan", 1, 2);
    at_least("pose/live", 1, 1); // recorder
    at_least("points", 1, 2); // mapper, recorder
    at_least("pose/corrected", 1, 1);

    let log = supervisor.stderr();
    let at = |needle: &str| log.find(needle).unwrap_or_else(|| panic!("`{needle}` not in the log:\n{log}"));
    for pair in START_ORDER.windows(2) {
        assert!(at(&format!("kestrel-{} ready", pair[0])) < at(&format!("started kestrel-{}", pair[1])), "{log}");
    }

    supervisor.signal(libc::SIGINT);
    let mut stopping = received(&mut buf);
    while !stopping.contains("STOPPING=1") {
        stopping = received(&mut buf);
    }
    assert!(supervisor.wait_timeout(Duration::from_secs(30)).is_some_and(|s| s.success()), "{}", supervisor.stderr());
}

#[test]
fn a_hung_daemon_is_aborted_by_the_watchdog_and_restarted() {
    let dir = scratch_dir("pipeline_hung");
    let config = pipeline_configs(&dir, &unique_prefix("pipeline_hung"));
    edit_run_file(
        &config,
        &[("watchdog_ms = 5000", "watchdog_ms = 2000"), ("restart_initial_ms = 500", "restart_initial_ms = 200")],
    );
    let supervisor = ready_pipeline(&config);
    let estimator_pid = || daemon_pid(&dir, "estimator");
    let first = estimator_pid().expect("kestrel-estimator runs");
    // Hung as a deadlock would leave it: alive, but its loop does not turn.
    // SAFETY: kill(2) on the daemon's pid.
    unsafe { libc::kill(first, libc::SIGSTOP) };
    let restarted = wait_for(Duration::from_secs(20), || estimator_pid().filter(|&p| p != first));
    let log = supervisor.stderr();
    assert!(restarted.is_some(), "the hung estimator was not replaced:\n{log}");
    assert!(log.contains("kestrel-estimator sent no watchdog ping for"), "{log}");
    assert!(log.contains("kestrel-estimator was killed by signal 6; restarting"), "{log}");
    // And the pose flows again, from the new estimator.
    assert_pose_flows(&config, &supervisor);
    stop_cleanly(supervisor);
}

#[test]
fn a_full_speed_replay_keeps_every_daemon_inside_a_short_watchdog() {
    let _cores = cores();
    // Busy is not hung: a replay with --max keeps the estimator's input full for as long
    // as it plays, its blocking outputs wait for recorder and mapper, and each output
    // waits once for its subscribers to attach. Each of these had kept the estimator from
    // pinging for more than 0.5 s, and it was aborted as hung on every replay.
    let dir = scratch_dir("pipeline_flood");
    let config = pipeline_configs(&dir, &unique_prefix("pipeline_flood"));
    edit_run_file(
        &config,
        &[
            (
                "daemons = [\"recorder\", \"mapper\", \"estimator\", \"lidar\", \"imu\"]",
                "daemons = [\"recorder\", \"mapper\", \"estimator\"]",
            ),
            ("watchdog_ms = 5000", "watchdog_ms = 500"),
        ],
    );
    let estimator = dir.join("estimator.toml");
    let text = std::fs::read_to_string(&estimator).expect("estimator.toml");
    assert!(text.contains("delivery = \"lossy\""), "{text}");
    std::fs::write(&estimator, text.replace("delivery = \"lossy\"", "delivery = \"blocking\"")).expect("write");
    let (status, _, err) = run(Command::new(bin("kestrel"))
        .args(["sim", "--scenario", "corridor", "--seed", "1", "--out"])
        .arg(dir.join("sim")));
    assert!(status.success(), "{err}");

    let supervisor = ready_pipeline(&config);
    let (status, _, err) = run(kestrel(&config).arg("replay").arg(dir.join("sim/recording.mcap")).args([
        "--max",
        "--topics",
        "imu/raw,lidar/scan",
    ]));
    assert!(status.success(), "{err}");
    std::thread::sleep(Duration::from_millis(500));
    let log = supervisor.stderr();
    assert!(!log.contains("watchdog") && !log.contains("restarting"), "{log}");
    stop_cleanly(supervisor);

    // And nothing was lost on the way: a live pose for every replayed IMU sample.
    let files = recordings(&dir);
    assert_eq!(files.len(), 1, "{files:?}");
    let info = info(&files[0]);
    let imu = channel(&info, "/kestrel/imu/raw")["messages"].as_u64();
    let live = channel(&info, "/kestrel/pose/live")["messages"].as_u64();
    assert!(imu.is_some_and(|n| n > 10_000) && imu == live, "imu/raw {imu:?}, pose/live {live:?}");
}

#[test]
fn a_daemon_that_never_gets_ready_is_restarted_and_does_not_hold_up_the_others() {
    let dir = scratch_dir("pipeline_never_ready");
    let config = pipeline_configs(&dir, &unique_prefix("pipeline_never_ready"));
    edit_run_file(&config, &[("ready_timeout_ms = 30000", "ready_timeout_ms = 3000")]);
    // The real daemons, except a recorder stuck in its start-up (a process that never says
    // READY=1: no real daemon can be made to hang there on purpose).
    let bin_dir = dir.join("bin");
    std::fs::create_dir_all(&bin_dir).expect("bin dir");
    for d in START_ORDER.iter().filter(|&&d| d != "recorder") {
        std::os::unix::fs::symlink(bin(&format!("kestrel-{d}")), bin_dir.join(format!("kestrel-{d}")))
            .expect("symlink");
    }
    let stuck = bin_dir.join("kestrel-recorder");
    std::fs::write(&stuck, "#!/bin/sh\nexec sleep 600\n").expect("script");
    std::fs::set_permissions(&stuck, std::os::unix::fs::PermissionsExt::from_mode(0o755)).expect("chmod");

    let supervisor = Proc::spawn("kestrel run", kestrel(&config).arg("run").arg("--bin-dir").arg(&bin_dir));
    // The restart may come before the last daemons are started (on a loaded machine the
    // stuck recorder's 3 s pass while the others start): wait for both.
    let restarted = wait_for(Duration::from_secs(30), || {
        let log = supervisor.stderr();
        (log.contains("restarted kestrel-recorder") && log.contains("kestrel run: 4 of 5 daemons ready")).then_some(())
    });
    let log = supervisor.stderr();
    assert!(restarted.is_some(), "{log}");
    assert!(log.contains("kestrel-recorder did not report ready within 3.0 s: aborting it (SIGABRT)"), "{log}");
    assert!(log.contains("kestrel-recorder was killed by signal 6; restarting"), "{log}");
    // The rest of the pipeline started and runs.
    assert!(log.contains("kestrel run: 4 of 5 daemons ready"), "{log}");
    assert_pose_flows(&config, &supervisor);
    stop_cleanly(supervisor);
}

#[test]
fn a_second_pipeline_on_the_same_prefix_is_refused_and_the_first_runs_on() {
    let _cores = cores();
    let dir = scratch_dir("pipeline_twice");
    let config = pipeline_configs(&dir, &unique_prefix("pipeline_twice"));
    let supervisor = ready_pipeline(&config);

    // A second `kestrel run` stops before it starts anything.
    let (status, _, err) = run(kestrel(&config).arg("run"));
    assert!(!status.success(), "a second kestrel run on the prefix started");
    // (The mapper is the first of the configured daemons with an output.)
    assert!(
        err.contains("kestrel-mapper cannot start")
            && err.contains("map is already published by the live process(es) kestrel-mapper-"),
        "{err}"
    );
    assert!(!err.contains("started kestrel-"), "{err}");
    // A daemon started by hand (as a systemd unit would be) refuses with exit code 2, which
    // kestrel run and `RestartPreventExitStatus=2` take as "restarting cannot help".
    let (status, _, err) = run(Command::new(bin("kestrel-estimator")).arg("--config").arg(dir.join("estimator.toml")));
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(err.contains("is already published by the live process(es) kestrel-estimator-"), "{err}");
    let (status, _, err) = run(Command::new(bin("kestrel-imu")).arg("--config").arg(dir.join("imu.toml")));
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(err.contains("imu/raw is already published by the live process(es) kestrel-imu-"), "{err}");

    // The first pipeline never noticed.
    assert_pose_flows(&config, &supervisor);
    let (status, out, err) = run(kestrel(&config).args(["hz", "pose/live", "--json", "--duration", "2"]));
    assert!(status.success(), "{err}");
    let rates: Vec<f64> = out
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter_map(|r| r["rate_hz"].as_f64())
        .collect();
    // 250 Hz from one IMU in every window; two mixed would show about twice that.
    assert!(!rates.is_empty() && rates.iter().all(|&r| r > 125.0 && r < 300.0), "pose/live: {rates:?}");
    assert!(!supervisor.stderr().contains("restarting"), "{}", supervisor.stderr());
    stop_cleanly(supervisor);
}

#[test]
fn daemons_stop_when_their_supervisor_is_killed() {
    let dir = scratch_dir("pipeline_orphans");
    let config = pipeline_configs(&dir, &unique_prefix("pipeline_orphans"));
    // Where kestrel run keeps its daemons' notify sockets (as systemd's RuntimeDirectory=).
    let runtime = dir.join("runtime");
    std::fs::create_dir(&runtime).expect("runtime dir");
    let mut supervisor = Proc::spawn("kestrel run", kestrel(&config).arg("run").env("RUNTIME_DIRECTORY", &runtime));
    let sockets = runtime.join(format!("kestrel-run-{}", supervisor.child.id()));
    let daemons = || -> usize {
        let (_, out, _) =
            run(Command::new("pgrep").arg("-f").arg(format!("kestrel-[a-z]+ --config {}/", dir.display())));
        out.lines().count()
    };
    assert!(wait_for(Duration::from_secs(20), || (daemons() == 5).then_some(())).is_some(), "{}", supervisor.stderr());
    supervisor.kill9();
    // The kernel tells every daemon (PR_SET_PDEATHSIG); each stops as on SIGTERM.
    let gone = wait_for(Duration::from_secs(15), || (daemons() == 0).then_some(()));
    assert!(gone.is_some(), "{} daemons outlived their supervisor", daemons());

    // SIGKILL left the socket directory behind; the next kestrel run removes it, and says so.
    assert!(sockets.is_dir(), "no {} after kill -9", sockets.display());
    let next = ready_pipeline_with(&config, &[("RUNTIME_DIRECTORY", runtime.as_os_str())]);
    assert!(!sockets.exists(), "{} outlived the next kestrel run's start", sockets.display());
    assert!(
        next.stderr().contains("removed 1 socket directories of earlier runs that were killed"),
        "{}",
        next.stderr()
    );
    stop_cleanly(next);
    let left: Vec<_> = std::fs::read_dir(&runtime).expect("runtime").collect();
    assert!(left.is_empty(), "a clean stop left {left:?}");
}

#[test]
fn the_demo_runs_the_live_pipeline_identically_to_kestrel_process() {
    let _cores = cores();
    let dir = scratch_dir("demo");
    let out = dir.join("demo");
    let started = Instant::now();
    let (status, stdout, stderr) = run(Command::new(bin("kestrel")).arg("demo").arg("--out").arg(&out));
    assert!(status.success(), "kestrel demo failed:\n{stdout}\n{stderr}");
    assert!(stdout.contains("gave identical trajectories"), "{stdout}");
    for f in [
        "cloud.ply",
        "map.ply",
        "trajectory.csv",
        "trajectory_raw.csv",
        "eval.json",
        "eval.md",
        "deviation_histogram.png",
        "trajectories.png",
        "demo.md",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let eval: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("eval.json")).expect("eval.json")).expect("JSON");
    // Regression bounds, well above what the method reaches (seeds 1-3: 70 % < 2.1 cm, 90 %
    // < 3.4 cm, end drift < 8 cm, ATE < 4 cm) and well below what the paper's detector
    // times without a second filter pass give (seed 1: 12 cm, 31 cm, 3.5 m, 0.72 m) or an
    // uncalibrated run (26 cm, 65 cm, 6.5 m, 1.35 m).
    assert!(eval["p70"].as_f64().is_some_and(|v| v < 0.05), "{eval}");
    assert!(eval["p90"].as_f64().is_some_and(|v| v < 0.10), "{eval}");
    assert!(eval["end_drift"].as_f64().is_some_and(|v| v < 0.5), "{eval}");
    assert!(eval["ate_rmse"].as_f64().is_some_and(|v| v < 0.2), "{eval}");
    // Beyond the paper: the corridor without stops, both corrections evaluated, each figure
    // drawing the other. Regression bounds well above what scan matching reaches (seed 2:
    // 70 / 90 % below 1.7 / 2.3 cm, end drift 0.19 m on 2026-12-24, 0.47 m before the
    // matcher checked its pairs' lines) and below the standstill correction's 23 cm, 3.4 m;
    // 90 % < 10 cm and end drift < 1 % of the 44.4 m walk are issue 15's goals.
    let nonstop = |c: &str| -> Value {
        let text = std::fs::read_to_string(out.join(format!("nonstop/{c}/eval/eval.json"))).expect("eval.json");
        serde_json::from_str(&text).expect("JSON")
    };
    let (standstill, matching) = (nonstop("standstill"), nonstop("scan-matching"));
    assert!(matching["p70"].as_f64().is_some_and(|v| v < 0.05), "{matching}");
    assert!(matching["p90"].as_f64().is_some_and(|v| v < 0.10), "{matching}");
    assert!(matching["end_drift"].as_f64().is_some_and(|v| v < 0.444), "{matching}");
    assert_eq!(matching["compared"][0]["label"], "standstill", "{matching}");
    assert_eq!(matching["compared"][0]["end_drift"], standstill["end_drift"], "{matching} / {standstill}");
    assert!(out.join("nonstop/scan-matching/eval/trajectories.png").is_file());
    assert!(stdout.contains("The corridor walked without stopping"), "{stdout}");
    eprintln!("kestrel demo took {:.1} s", started.elapsed().as_secs_f64());
    // The live pipeline's recording, with every output topic, exports to a rosbag2.
    let recording = std::fs::read_dir(out.join("pipeline/recordings"))
        .expect("the pipeline's recordings")
        .map(|e| e.expect("entry").path())
        .find(|p| p.extension().is_some_and(|e| e == "mcap"))
        .expect("a recording");
    crate::export::check_pipeline_export(&recording, &dir.join("pipeline_bag"));
}

#[test]
fn a_python_consumer_receives_the_live_pose_of_every_imu_sample() {
    let example = repo_root().join("tools/clients/python/examples/print_pose.py");
    live_pose_consumer("python_pose", "print_pose.py", |prefix| {
        let mut c = Command::new(python());
        c.arg(&example).args(["--prefix", prefix, "--csv", "--count", "400"]);
        c
    });
}

#[test]
fn the_rust_example_consumer_receives_the_live_pose_of_every_imu_sample() {
    live_pose_consumer("rust_pose", "examples/print_pose", |prefix| {
        let mut c = Command::new(bin("examples/print_pose"));
        c.args(["--prefix", prefix, "--csv", "--count", "400"]);
        c
    });
}

#[test]
fn the_c_example_consumer_receives_the_live_pose_of_every_imu_sample() {
    let (_c_dir, built) = build_c_example("print_pose");
    live_pose_consumer("c_pose", "print_pose (C)", |prefix| {
        let mut c = Command::new(&built[0]);
        c.args(["--prefix", prefix, "--csv", "--count", "400"]);
        c
    });

    // Ctrl-C while it waits for a pipeline that is not there: a clean exit, not an error.
    let prefix = unique_prefix("c_pose_idle");
    let dir = scratch_dir("c_pose_idle");
    let config = bus_config(&dir, &prefix, "");
    let mut idle = Proc::spawn("print_pose (C, idle)", Command::new(&built[0]).args(["--prefix", &prefix]));
    let waiting = wait_for(Duration::from_secs(10), || {
        let (_, out, _) = run(kestrel(&config).args(["list", "--json"]));
        out.contains(&format!("{prefix}/pose/live")).then_some(())
    });
    assert!(waiting.is_some(), "{}", idle.stderr());
    idle.signal(libc::SIGINT);
    let status = idle.wait_timeout(Duration::from_secs(5));
    assert!(status.is_some_and(|s| s.success()), "{status:?}: {}", idle.stderr());
    assert_eq!(idle.stderr().trim(), "0 poses printed; 0 missed");
}

/// tools/clients/c-client/examples/`name`.c against libkestrel_client.so and the two headers,
/// compiled as C and as C++ (warnings are errors) the way a user's program would be: the
/// directory they are in (keep it while they run) and the two executables.
pub(crate) fn build_c_example(name: &str) -> (ScratchDir, Vec<PathBuf>) {
    let lib = bin("libkestrel_client.so");
    let lib_dir = lib.parent().expect("target dir").to_path_buf();
    let dir = scratch_dir(&format!("c_build_{name}"));
    let root = repo_root();
    let mut built = Vec::new();
    for (compiler, lang) in [("gcc", "c"), ("g++", "c++")] {
        let exe = dir.join(format!("{name}_{lang}"));
        let (status, out, err) = run(Command::new(compiler)
            .args(["-O2", "-Wall", "-Wextra", "-Werror", "-x", lang])
            .arg(root.join(format!("tools/clients/c-client/examples/{name}.c")))
            .arg("-I")
            .arg(root.join("shared_types/include"))
            .arg("-I")
            .arg(root.join("tools/clients/c-client/include"))
            .arg("-L")
            .arg(&lib_dir)
            .arg("-lkestrel_client")
            .arg(format!("-Wl,-rpath,{}", lib_dir.display()))
            .arg("-o")
            .arg(&exe));
        assert!(status.success(), "{compiler} {name}.c: {out}{err}");
        built.push(exe);
    }
    (dir, built)
}

#[test]
fn the_c_chunk_example_reads_points_and_the_live_mappers_map() {
    let (_c_dir, built) = build_c_example("print_points");
    let dir = scratch_dir("c_points");
    let prefix = unique_prefix("c_points");
    let config = bus_config(&dir, &prefix, "[mapper]\nupdate_interval_ms = 100\n");
    let _mapper = Proc::spawn("mapper", Command::new(bin("kestrel-mapper")).arg("--config").arg(&config));
    // The C build reads the published chunks, the C++ build the mapper's map updates.
    let points =
        Proc::spawn("print_points (C)", Command::new(&built[0]).args(["--prefix", &prefix, "--csv", "--count", "5"]));
    let map = Proc::spawn(
        "print_points (C++)",
        Command::new(&built[1]).args(["--prefix", &prefix, "--topic", "map", "--csv", "--count", "1"]),
    );
    let subscribed = wait_for(Duration::from_secs(20), || {
        let counts = port_counts(&config);
        (counts.get("points").is_some_and(|c| c.1 >= 2) && counts.get("map").is_some_and(|c| c.1 >= 1)).then_some(())
    });
    assert!(subscribed.is_some(), "{}\n{}", points.stderr(), map.stderr());
    // 1 000 points a chunk: more than the example's first buffer (256), so it grows it.
    let (status, _, err) =
        run(kestrel(&config).args(["pub", "points", "-n", "5", "--points", "1000", "--rate", "20", "--reliable"]));
    assert!(status.success(), "{err}");
    let lines = points.lines_until_eof(Duration::from_secs(20));
    assert_eq!(lines.len(), 5, "{}", points.stderr());
    for (i, line) in lines.iter().enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!((f[0], f[1]), (i.to_string().as_str(), "1000"), "{line}");
        // `kestrel pub points` lifts chunk n to z = 0.01 n m.
        let z: f64 = f[5].parse().expect("z");
        assert!((z - 0.01 * i as f64).abs() < 1e-6, "{line}");
    }
    assert!(points.stderr().contains("5 chunks printed; 0 missed"), "{}", points.stderr());
    let map_lines = map.lines_until_eof(Duration::from_secs(20));
    assert_eq!(map_lines.len(), 1, "{}", map.stderr());
    let voxels: usize = map_lines[0].split(',').nth(1).and_then(|n| n.parse().ok()).expect("element count");
    // The room's wall at 5 cm voxels: hundreds of voxels from 5 000 points.
    assert!(voxels > 100, "map update with {voxels} voxels: {}", map_lines[0]);
}

/// Runs a consumer that prints 400 `pose/live` lines as CSV (`seq,imu_seq,stamp_ns,x,y,z,
/// qw,qx,qy,qz,state`) against a live kestrel-estimator fed 400 IMU samples, and checks it
/// got the pose of every sample, in order, each with a unit quaternion.
fn live_pose_consumer(test: &str, name: &str, consumer: impl FnOnce(&str) -> Command) {
    let dir = scratch_dir(test);
    let prefix = unique_prefix(test);
    let extra = format!("[estimator.standstill]\nmode = \"imu\"\n[checkpoint]\ndir = \"{}\"\n", dir.display());
    let config = bus_config(&dir, &prefix, &extra);
    let _estimator = Proc::spawn("estimator", Command::new(bin("kestrel-estimator")).arg("--config").arg(&config));
    let consumer = Proc::spawn(name, &mut consumer(&prefix));
    // The consumer and the estimator are both subscribed before the first sample.
    let ready = wait_for(Duration::from_secs(20), || {
        let (_, out, _) = run(kestrel(&config).args(["list", "--json"]));
        let subs = |svc: &str| listed_subscribers(&out, &format!("{prefix}/{svc}"));
        (subs("imu/raw") >= 1 && subs("pose/live") >= 1).then_some(())
    });
    assert!(ready.is_some(), "{name}: {}", consumer.stderr());
    let (status, _, err) =
        run(kestrel(&config).args(["pub", "imu/raw", "-n", "400", "--rate", "400", "--yaw-rate", "0.3"]));
    assert!(status.success(), "{err}");
    let lines = consumer.lines_until_eof(Duration::from_secs(30));
    assert_eq!(lines.len(), 400, "{name} stderr: {}", consumer.stderr());
    for (i, line) in lines.iter().enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f[1].parse::<u64>().ok(), Some(i as u64), "imu_seq of pose {i}: {line}");
        let q: Vec<f64> = f[6..10].iter().map(|v| v.parse().expect("quaternion")).collect();
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!((norm - 1.0).abs() < 1e-6, "unit quaternion: {line}");
    }
}

#[test]
fn every_daemon_stops_cleanly_on_sigterm_within_a_second() {
    for daemon in DAEMONS {
        let dir = scratch_dir(&format!("sigterm_{daemon}"));
        let prefix = unique_prefix(&format!("sigterm_{daemon}"));
        let extra = match daemon {
            "recorder" => format!("[output]\ndir = \"{}\"\n", dir.join("rec").display()),
            "viewer" => "[server]\nbind = \"127.0.0.1:0\"\n".to_string(),
            "bridge" => "[zenoh]\nlisten = [\"tcp/127.0.0.1:0\"]\n".to_string(),
            _ => String::new(),
        };
        let config = bus_config(&dir, &prefix, &extra);
        let mut p = Proc::spawn(daemon, Command::new(bin(&format!("kestrel-{daemon}"))).arg("--config").arg(&config));
        // Up: its services exist.
        let up = wait_for(Duration::from_secs(20), || {
            let (_, out, _) = run(kestrel(&config).args(["list", "--json"]));
            (out.lines().count() > 0).then_some(())
        });
        assert!(up.is_some(), "{daemon} did not come up: {}", p.stderr());
        std::thread::sleep(Duration::from_millis(300));
        p.signal(libc::SIGTERM);
        let status = p.wait_timeout(Duration::from_secs(1));
        assert!(status.is_some(), "kestrel-{daemon} still running 1 s after SIGTERM");
        assert!(status.is_some_and(|s| s.success()), "kestrel-{daemon}: {status:?}\n{}", p.stderr());
    }
}

#[test]
fn every_daemon_names_an_unknown_key_and_the_file() {
    for daemon in DAEMONS {
        let dir = scratch_dir(&format!("badkey_{daemon}"));
        let file = dir.join(format!("{daemon}.toml"));
        std::fs::write(&file, "[bus]\nprefix = \"x\"\nbogus_key = 1\n").expect("write");
        let (status, _, err) = run(Command::new(bin(&format!("kestrel-{daemon}"))).arg("--config").arg(&file));
        assert_eq!(status.code(), Some(2), "kestrel-{daemon}: {err}");
        assert!(err.contains("bogus_key") && err.contains(&format!("{daemon}.toml")), "kestrel-{daemon}: {err}");
    }
}
