//! kestrel-mavlink against an independent decoder and a scripted autopilot (pymavlink,
//! `tests/python/mavlink_oracle.py`): poses published through real shared memory by this
//! test (a scripted motion whose every axis is known) or by the simulated pipeline under
//! `kestrel run`; what arrives over UDP or a pseudo-terminal is decoded by pymavlink and
//! checked here.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use kestrel_runtime::{Bus, Delivery};
use kestrel_tests::*;
use kestrel_types::{LinkHealth, MotionState, Pose, clock};
use serde_json::Value;

/// A UDP port nobody listens on now.
fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0").and_then(|s| s.local_addr()).map(|a| a.port()).expect("free port")
}

fn oracle(args: &[&str]) -> Proc {
    let script = repo_root().join("tests/python/mavlink_oracle.py");
    let p = Proc::spawn("mavlink_oracle", Command::new(python()).arg(script).args(args));
    let ready = p.line(Duration::from_secs(20));
    assert!(ready.as_deref().is_some_and(|l| l.starts_with("ready")), "oracle: {ready:?}\n{}", p.stderr());
    p
}

fn mavlink_daemon(dir: &Path, prefix: &str, extra: &str, args: &[&str]) -> Proc {
    let config = dir.join("mavlink.toml");
    std::fs::write(&config, format!("[bus]\nprefix = \"{prefix}\"\n[link]\nheartbeat_timeout_ms = 1000\n{extra}"))
        .expect("write config");
    Proc::spawn("kestrel-mavlink", Command::new(bin("kestrel-mavlink")).arg("--config").arg(&config).args(args))
}

/// The oracle's JSON lines once it ended: the ODOMETRY messages and the summary.
fn decoded(p: &Proc, timeout: Duration) -> (Vec<Value>, Value) {
    let (odometry, summary, _) = decoded_with_events(p, timeout);
    (odometry, summary)
}

/// [`decoded`], and the oracle's clock (`CLOCK_MONOTONIC`) when the autopilot vanished and
/// when it came back.
fn decoded_with_events(p: &Proc, timeout: Duration) -> (Vec<Value>, Value, Option<(u64, u64)>) {
    let lines = p.lines_until_eof(timeout);
    let values: Vec<Value> = lines.iter().filter_map(|l| serde_json::from_str(l).ok()).collect();
    let when = |kind: &str| values.iter().find(|v| v["type"] == kind).and_then(|v| v["mono_ns"].as_u64());
    let events = when("vanished").zip(when("reappeared"));
    let odometry: Vec<Value> = values.iter().filter(|v| v["type"] == "odometry").cloned().collect();
    let summary = values
        .iter()
        .find(|v| v["type"] == "summary")
        .cloned()
        .unwrap_or_else(|| panic!("no summary from the oracle:\n{}\n{}", lines.join("\n"), p.stderr()));
    (odometry, summary, events)
}

fn f(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("{key} in {v}"))
}

fn u(v: &Value, key: &str) -> u64 {
    v[key].as_u64().unwrap_or_else(|| panic!("{key} in {v}"))
}

/// Messages per second between the first and the last message of `msgs`, by arrival.
fn rate_hz(msgs: &[&Value]) -> f64 {
    let (first, last) = (u(msgs[0], "recv_ns"), u(msgs[msgs.len() - 1], "recv_ns"));
    (msgs.len() - 1) as f64 / ((last - first) as f64 * 1e-9)
}

/// Every ODOMETRY is one pymavlink accepted (CRC and all), from component 197, in the frames
/// ArduPilot takes.
fn assert_wire_format(odometry: &[Value], summary: &Value) {
    assert_eq!(summary["bad_data"], 0, "frames pymavlink refused: {summary}");
    assert_eq!(summary["senders"], serde_json::json!([[1, 197]]), "{summary}");
    for o in odometry {
        assert_eq!((u(o, "frame_id"), u(o, "child_frame_id"), u(o, "estimator_type")), (20, 12, 3), "{o}");
    }
    let hb = &summary["heartbeats"][0];
    assert_eq!((u(hb, "type"), u(hb, "autopilot"), u(hb, "component")), (18, 8, 197), "{summary}");
}

/// One phase of the scripted motion: the IMU upright (x forward, z up) in kestrel's NWU
/// world.
struct Phase {
    until_s: f64,
    state: MotionState,
    epoch: u32,
    velocity_world: [f64; 3],
    /// Yaw rate about world z (negative: to the right) and roll rate about the IMU's x
    /// (positive: right side down), rad/s.
    yaw_rate: f64,
    roll_rate: f64,
    /// A jump of the position when the phase begins (a correction), m.
    jump_world: [f64; 3],
}

const SCRIPT: [Phase; 6] = [
    Phase {
        until_s: 1.0,
        state: MotionState::Initialising,
        epoch: 0,
        velocity_world: [0.0; 3],
        yaw_rate: 0.0,
        roll_rate: 0.0,
        jump_world: [0.0; 3],
    },
    Phase {
        until_s: 2.0,
        state: MotionState::Standstill,
        epoch: 1,
        velocity_world: [0.0; 3],
        yaw_rate: 0.0,
        roll_rate: 0.0,
        jump_world: [0.0; 3],
    },
    // North at 1 m/s.
    Phase {
        until_s: 4.0,
        state: MotionState::Moving,
        epoch: 1,
        velocity_world: [1.0, 0.0, 0.0],
        yaw_rate: 0.0,
        roll_rate: 0.0,
        jump_world: [0.0; 3],
    },
    // A correction pulls the position back 0.1 m.
    Phase {
        until_s: 5.0,
        state: MotionState::Standstill,
        epoch: 2,
        velocity_world: [0.0; 3],
        yaw_rate: 0.0,
        roll_rate: 0.0,
        jump_world: [-0.1, 0.0, 0.0],
    },
    // East (world −y) and up at once, turning right.
    Phase {
        until_s: 7.0,
        state: MotionState::Moving,
        epoch: 2,
        velocity_world: [0.0, -1.0, 0.5],
        yaw_rate: -0.5,
        roll_rate: 0.0,
        jump_world: [0.0; 3],
    },
    // Rolling right, standing.
    Phase {
        until_s: 8.0,
        state: MotionState::Moving,
        epoch: 2,
        velocity_world: [0.0; 3],
        yaw_rate: 0.0,
        roll_rate: 0.3,
        jump_world: [0.0; 3],
    },
];

fn phase_at(t_s: f64) -> usize {
    SCRIPT.iter().position(|p| t_s < p.until_s).unwrap_or(SCRIPT.len() - 1)
}

/// Publishes the script on `pose/live` at 250 Hz; returns each pose's (stamp, epoch,
/// phase).
fn publish_script(prefix: &str) -> Vec<(u64, u32, usize)> {
    use nalgebra::{UnitQuaternion, Vector3};
    let bus = Bus::new(&format!("kt-mavlink-poses-{}", std::process::id()), prefix).expect("bus");
    let out = bus.publisher(kestrel_types::POSE_LIVE, Delivery::Lossy).expect("pose/live publisher");
    let period = Duration::from_millis(4);
    let start = Instant::now();
    // Each pose is stamped with its scheduled time, the time its values are computed for (as
    // an estimator stamps a pose with its IMU sample's time), not with when this thread woke
    // up to publish it: a late wake-up must not read as motion.
    let start_ns = clock::monotonic_ns();
    let mut q = UnitQuaternion::identity();
    let mut p = Vector3::zeros();
    let mut last_phase = 0;
    let mut published = Vec::new();
    for seq in 0u32.. {
        let t = seq as f64 * 0.004;
        if t >= SCRIPT[SCRIPT.len() - 1].until_s {
            break;
        }
        if let Some(wait) = (start + period * seq).checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let i = phase_at(t);
        let ph = &SCRIPT[i];
        if i != last_phase {
            p += Vector3::from(ph.jump_world);
            last_phase = i;
        }
        p += Vector3::from(ph.velocity_world) * 0.004;
        q = UnitQuaternion::from_euler_angles(0.0, 0.0, ph.yaw_rate * 0.004)
            * q
            * UnitQuaternion::from_euler_angles(ph.roll_rate * 0.004, 0.0, 0.0);
        let stamp_ns = start_ns + u64::from(seq) * 4_000_000;
        let pose = Pose {
            stamp_ns,
            seq: u64::from(seq),
            imu_seq: u64::from(seq),
            world_from_body: [q.w, q.i, q.j, q.k],
            position_m: p.into(),
            velocity_m_s: ph.velocity_world,
            source_stamp_ns: stamp_ns,
            motion_state: ph.state as u32,
            correction_epoch: ph.epoch,
        };
        out.publish(&pose).expect("publish");
        published.push((stamp_ns, ph.epoch, i));
    }
    published
}

/// The published pose an ODOMETRY message came from: time_usec is its stamp in µs.
fn source_pose(published: &[(u64, u32, usize)], time_usec: u64) -> Option<(usize, u32, usize)> {
    published
        .iter()
        .enumerate()
        .find_map(|(k, &(stamp, epoch, phase))| (stamp / 1000 == time_usec).then_some((k, epoch, phase)))
}

/// The shipped pipeline configuration on `prefix` in `dir`, running `daemons` (a TOML list,
/// e.g. `["mavlink", "estimator"]`); returns the run file.
fn pipeline_running(dir: &Path, prefix: &str, daemons: &str) -> std::path::PathBuf {
    let config = crate::pipeline::pipeline_configs(dir, prefix);
    crate::pipeline::edit_run_file(
        &config,
        &[("daemons = [\"recorder\", \"mapper\", \"estimator\", \"lidar\", \"imu\"]", &format!("daemons = {daemons}"))],
    );
    config
}

/// The shipped `config/mavlink.toml` on `prefix`, sending to 127.0.0.1:`port`, with each
/// (from, to) of `edits` replaced, written into `dir`.
pub(crate) fn write_mavlink_config(dir: &Path, prefix: &str, port: u16, edits: &[(&str, &str)]) {
    let mut text = std::fs::read_to_string(repo_root().join("config/mavlink.toml")).expect("config/mavlink.toml");
    let udp_out = format!("udp_out = \"127.0.0.1:{port}\"");
    let prefix = format!("prefix = \"{prefix}\"");
    for (from, to) in [("prefix = \"kestrel\"", prefix.as_str()), ("udp_out = \"127.0.0.1:14550\"", udp_out.as_str())]
        .iter()
        .chain(edits)
    {
        assert!(text.contains(from), "`{from}` not in config/mavlink.toml");
        text = text.replace(from, to);
    }
    std::fs::write(dir.join("mavlink.toml"), text).expect("write mavlink.toml");
}

#[test]
fn mavlink_odometry_over_udp_has_the_signs_rate_resets_and_covariance_mavlink_requires() {
    let _cores = cores();
    let dir = scratch_dir("mavlink_udp");
    let prefix = unique_prefix("mavlink_udp");
    let port = free_udp_port().to_string();
    // The autopilot's clock, far from ours (a companion up for days would not reach it).
    let offset_s = 1_000_000.0;
    // The autopilot vanishes (no heartbeat, no answers) 4 s in, for 2 s.
    let autopilot = oracle(&[
        "udp",
        "--port",
        &port,
        "--duration",
        "11",
        "--clock-offset-s",
        "1000000",
        "--vanish-at",
        "4",
        "--vanish-for",
        "2",
    ]);
    // time_usec on our clock, so that every message names its pose exactly (the autopilot's
    // clock is checked in the pseudo-terminal test and through the health's offset).
    let time = "[time]\nbase = \"companion\"\n";
    let mut daemon = mavlink_daemon(&dir, &prefix, time, &["--udp-out", &format!("127.0.0.1:{port}"), "--rate", "30"]);
    let bus = Bus::new(&format!("kt-mavlink-health-{}", std::process::id()), &prefix).expect("bus");
    let health = bus.subscriber(kestrel_types::MAVLINK_HEALTH).expect("health subscriber");
    let up = wait_for(Duration::from_secs(20), || {
        bus.port_counts(kestrel_types::Topic::PoseLive).ok().flatten().filter(|c| c.subscribers > 0)
    });
    assert!(up.is_some(), "kestrel-mavlink did not subscribe:\n{}", daemon.stderr());
    let published = publish_script(&prefix);
    // Health after the autopilot came back.
    std::thread::sleep(Duration::from_millis(1500));
    let mut last: Option<LinkHealth> = None;
    while let Ok(Some(h)) = health.receive() {
        last = Some(*h.payload());
    }
    // The log while the autopilot is still there (it stops at the end of its script).
    let log = daemon.stderr();
    let (odometry, summary) = decoded(&autopilot, Duration::from_secs(20));
    daemon.signal(libc::SIGTERM);
    assert!(daemon.wait_timeout(Duration::from_secs(10)).is_some_and(|s| s.success()), "{}", daemon.stderr());

    assert_wire_format(&odometry, &summary);
    assert_eq!(summary["seq_gaps"], 0, "UDP on loopback loses nothing: {summary}");
    for kind in ["HEARTBEAT", "TIMESYNC", "SET_GPS_GLOBAL_ORIGIN"] {
        assert!(summary["counts"][kind].as_u64().is_some_and(|n| n > 0), "no {kind}: {summary}");
    }
    assert_eq!(summary["origin"]["target_system"], 1, "{summary}");

    // Each message comes from one published pose; the reset counter is the number of epoch
    // changes up to it, exactly.
    let offset_ns = (offset_s * 1e9) as i64;
    let mut by_phase: BTreeMap<usize, Vec<&Value>> = BTreeMap::new();
    let mut previous_t = 0;
    for o in &odometry {
        let t = u(o, "time_usec");
        assert!(t > previous_t, "time_usec not increasing: {previous_t} then {t}");
        previous_t = t;
        let (k, epoch, phase) = source_pose(&published, t).unwrap_or_else(|| panic!("no pose for {o}"));
        let changes = published[..=k].windows(2).filter(|w| w[0].1 != w[1].1).count() as u64;
        assert_eq!(u(o, "reset_counter"), changes, "epoch {epoch}: {o}");
        by_phase.entry(phase).or_default().push(o);
    }
    let all: Vec<&Value> = odometry.iter().collect();
    let rate = rate_hz(&all);
    assert!((rate - 30.0).abs() < 1.5, "{rate} Hz over {} messages", all.len());

    // Initialising: refused by quality; standing: full quality, the floor's covariance.
    assert!(by_phase[&0].iter().all(|o| o["quality"] == -1), "initialising");
    for phase in [1, 3] {
        for o in &by_phase[&phase] {
            assert_eq!(o["quality"], 100, "{o}");
            assert!((o["pose_covariance"][0].as_f64().expect("cov") - 0.0025).abs() < 1e-6, "{o}");
        }
    }
    // Moving: the covariance grows (and the quality falls) from message to message.
    for phase in [2, 4] {
        let msgs = &by_phase[&phase];
        for w in msgs.windows(2) {
            let (a, b) = (&w[0]["pose_covariance"], &w[1]["pose_covariance"]);
            for i in [0, 6, 11, 15, 18, 20] {
                assert!(b[i].as_f64() >= a[i].as_f64(), "pose_covariance[{i}] fell: {a} then {b}");
            }
            assert!(b[0].as_f64() > a[0].as_f64() && w[1]["quality"].as_i64() <= w[0]["quality"].as_i64());
            assert!(w[1]["velocity_covariance"][0].as_f64() > w[0]["velocity_covariance"][0].as_f64());
        }
    }
    // North: +x, forward. East and up, turning right: +y, −z, a positive yaw rate. Rolling
    // right: a positive roll rate.
    let mid = |phase: usize| by_phase[&phase][by_phase[&phase].len() / 2];
    let north = mid(2);
    assert!(f(north, "x") > 0.5 && f(north, "y").abs() < 1e-3 && (f(north, "vx") - 1.0).abs() < 1e-3, "{north}");
    let east = by_phase[&4].last().expect("east");
    let start_east = by_phase[&4][0];
    assert!(f(east, "y") - f(start_east, "y") > 1.5, "{start_east}\n{east}");
    assert!(f(east, "z") - f(start_east, "z") < -0.75, "{start_east}\n{east}");
    // The rates are differentiated from the poses' stamps over kestrel-mavlink's window; the
    // stamps are the schedule's (they carried this thread's wake-up jitter once: a 6.5 ms late
    // wake-up read 0.565 rad/s in CI), the magnitude within 5 %, the axes that do not turn
    // exactly 0.
    assert!((f(east, "yawspeed") - 0.5).abs() < 0.025 && f(east, "rollspeed").abs() < 1e-3, "{east}");
    let roll = mid(5);
    assert!((f(roll, "rollspeed") - 0.3).abs() < 0.015 && f(roll, "yawspeed").abs() < 1e-3, "{roll}");
    // The correction's jump is in the first message of the new epoch, with its counter.
    let before = by_phase[&2].last().expect("before");
    let after = by_phase[&3][0];
    assert!(f(after, "x") < f(before, "x") - 0.05, "{before}\n{after}");

    // Time: each pose leaves within a few ms of its IMU sample. kestrel-mavlink's answers to
    // the autopilot's TIMESYNC requests are on its own clock.
    for o in &odometry {
        let age_ms = (u(o, "recv_ns") as f64 - u(o, "time_usec") as f64 * 1e3) * 1e-6;
        assert!((0.0..100.0).contains(&age_ms), "a pose {age_ms} ms old: {o}");
    }
    let answers = summary["timesync_answers"].as_array().expect("answers");
    assert!(!answers.is_empty(), "{summary}");
    for a in answers {
        let ts1 = a["ts1"].as_f64().expect("ts1") - offset_s * 1e9;
        let mid = (ts1 + a["recv_ap_ns"].as_f64().expect("recv") - offset_s * 1e9) / 2.0;
        assert!((a["tc1"].as_f64().expect("tc1") - mid).abs() < 5e6, "{a}");
    }

    // The autopilot vanished once and came back; the link says so.
    let h = last.expect("a mavlink/health report");
    assert_eq!(h.autopilot_losses, 1, "{h:?}");
    assert_eq!(h.health_state(), Some(kestrel_types::HealthState::Ok), "{h:?}");
    assert_eq!(h.base(), Some(kestrel_types::TimeBase::Companion), "as configured: {h:?}");
    assert!((h.time_offset_ns - offset_ns).abs() < 2_000_000, "offset {} ns", h.time_offset_ns);
    assert_eq!((h.poses_refused, h.write_errors), (0, 0), "{h:?}");
    assert_eq!(log.matches("autopilot lost").count(), 1, "{log}");
}

#[test]
fn mavlink_over_a_pseudo_terminal_survives_the_port_vanishing() {
    let dir = scratch_dir("mavlink_pty");
    let prefix = unique_prefix("mavlink_pty");
    let link = dir.join("ttyFC");
    let link_s = link.display().to_string();
    // The port itself goes away 3 s in (the terminal closed, the link removed) and comes
    // back 2 s later behind the same link, as a replugged flight controller's by-id link.
    // Its clock runs 10⁶ s ahead of ours; with the default time base (`auto`) time_usec is
    // on it once our TIMESYNC is answered.
    let autopilot = oracle(&[
        "pty",
        "--link",
        &link_s,
        "--duration",
        "10",
        "--clock-offset-s",
        "1000000",
        "--vanish-at",
        "3",
        "--vanish-for",
        "2",
    ]);
    let mut daemon = mavlink_daemon(&dir, &prefix, "", &["--serial", &link_s, "--baud", "921600", "--rate", "30"]);
    let bus = Bus::new(&format!("kt-mavlink-pty-{}", std::process::id()), &prefix).expect("bus");
    let out = bus.publisher(kestrel_types::POSE_LIVE, Delivery::Lossy).expect("pose/live publisher");
    let up = wait_for(Duration::from_secs(20), || {
        bus.port_counts(kestrel_types::Topic::PoseLive).ok().flatten().filter(|c| c.subscribers > 0)
    });
    assert!(up.is_some(), "{}", daemon.stderr());
    // Standing still with a bad pose among the good ones: skipped, counted, no crash.
    let start = Instant::now();
    let mut seq = 0u64;
    while start.elapsed() < Duration::from_secs(9) {
        let stamp_ns = clock::monotonic_ns();
        let mut pose = Pose {
            stamp_ns,
            seq,
            imu_seq: seq,
            world_from_body: [1.0, 0.0, 0.0, 0.0],
            position_m: [0.0; 3],
            velocity_m_s: [0.0; 3],
            source_stamp_ns: stamp_ns,
            motion_state: MotionState::Standstill as u32,
            correction_epoch: 1,
        };
        if seq == 100 {
            pose.position_m[0] = f64::NAN;
        }
        out.publish(&pose).expect("publish");
        seq += 1;
        std::thread::sleep(Duration::from_millis(4));
    }
    let (odometry, summary, events) = decoded_with_events(&autopilot, Duration::from_secs(20));
    daemon.signal(libc::SIGTERM);
    assert!(daemon.wait_timeout(Duration::from_secs(10)).is_some_and(|s| s.success()), "{}", daemon.stderr());
    let log = daemon.stderr();
    assert_wire_format(&odometry, &summary);
    let (gone, back) = events.expect("the port vanished and came back");
    let before: Vec<&Value> = odometry.iter().filter(|o| u(o, "recv_ns") < gone).collect();
    let after: Vec<&Value> = odometry.iter().filter(|o| u(o, "recv_ns") > back).collect();
    assert!(
        before.len() > 40 && after.len() > 40,
        "{} before, {} after the port vanished:\n{log}",
        before.len(),
        after.len()
    );
    for msgs in [&before, &after] {
        let r = rate_hz(&msgs[5..]);
        assert!((r - 30.0).abs() < 1.5, "{r} Hz");
    }
    assert!(odometry.iter().all(|o| o["quality"] == 100 && o["reset_counter"] == 0), "standing still, one epoch");
    // On the autopilot's clock after the first exchange, and never back on ours (not even
    // while the port was gone): time_usec only grows.
    let on_autopilot_clock = |o: &&Value| u(o, "time_usec") > 1_000_000_000_000;
    assert!(
        before[10..].iter().all(on_autopilot_clock) && after.iter().all(on_autopilot_clock),
        "{:?}",
        before.first()
    );
    for w in odometry.windows(2) {
        assert!(u(&w[1], "time_usec") > u(&w[0], "time_usec"), "{}\n{}", w[0], w[1]);
    }
    for o in before[10..].iter().chain(&after) {
        let age_ms = (u(o, "ap_recv_ns") as f64 - u(o, "time_usec") as f64 * 1e3) * 1e-6;
        assert!((-10.0..100.0).contains(&age_ms), "a pose {age_ms} ms old on the autopilot's clock: {o}");
    }
    assert!(log.contains("reopening with backoff"), "{log}");
    assert_eq!(log.matches("serial port open").count(), 2, "{log}");
    assert_eq!(log.matches("pose/live sample skipped").count(), 1, "{log}");
    assert!(log.contains("autopilot lost"), "{log}");
}

#[test]
fn mavlink_in_kestrel_run_sends_the_simulated_pipelines_pose_with_a_reset_at_each_correction() {
    let _cores = cores();
    let dir = scratch_dir("mavlink_run");
    let prefix = unique_prefix("mavlink_run");
    let config = pipeline_running(&dir, &prefix, "[\"mavlink\", \"estimator\", \"lidar\", \"imu\"]");
    let port = free_udp_port();
    write_mavlink_config(&dir, &prefix, port, &[]);
    // A passive decoder: no autopilot answers, so time_usec is the companion's clock.
    let decoder = oracle(&["udp", "--port", &port.to_string(), "--duration", "30", "--autopilot", "none"]);
    let bus = Bus::new(&format!("kt-mavlink-run-{}", std::process::id()), &prefix).expect("bus");
    let motion = bus.subscriber(kestrel_types::MOTION).expect("motion subscriber");
    let supervisor = crate::pipeline::ready_pipeline(&config);
    let mut corrections = Vec::new();
    // Long enough to hold a correction wherever in the looping walk the clock puts the run:
    // across a repetition's boundary the walk is still for 10 s (its end and its start),
    // walks 4 m to its first stop and the LiDAR decides it 1.4 s later, 16.5 s in all (with
    // 16 s watched it failed when the run began there: "no standstill correction").
    let until = Instant::now() + Duration::from_secs(26);
    while Instant::now() < until {
        while let Ok(Some(e)) = motion.receive() {
            if e.payload().event_kind() == Some(kestrel_types::MotionEventKind::StandstillBegan) {
                corrections.push(e.payload().stamp_ns);
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    // Corrections are known up to here; later messages are not checked for them.
    let watched_until = clock::monotonic_ns() - 100_000_000;
    let (odometry, summary) = decoded(&decoder, Duration::from_secs(20));
    let log = supervisor.stderr();
    crate::pipeline::stop_cleanly(supervisor);
    assert!(!log.contains("restarting"), "a daemon died:\n{log}");
    assert_wire_format(&odometry, &summary);
    assert!(odometry.len() > 300, "{} messages:\n{log}", odometry.len());
    let all: Vec<&Value> = odometry.iter().collect();
    // Messages go out with arriving poses: where the simulated pipeline stalls on this loaded
    // 2-core machine, none are made up. The 5 % rate is the scripted tests'; here the rate
    // is only never above the configured one.
    let rate = rate_hz(&all[1..]);
    assert!(rate > 20.0 && rate < 31.5, "{rate} Hz");
    for w in odometry.windows(2) {
        assert!(u(&w[1], "time_usec") > u(&w[0], "time_usec"), "{}\n{}", w[0], w[1]);
    }
    // The counter rises between the last message before a correction was decided and the
    // first after it, and nowhere else.
    let t = |o: &Value| u(o, "time_usec") * 1000;
    let (first, last) = (t(&odometry[0]), t(&odometry[odometry.len() - 1]));
    // The watched messages: after the first 100 ms, before the corrections stopped being
    // collected.
    let lo = odometry.iter().position(|o| t(o) > first + 100_000_000).expect("messages");
    let hi = odometry.iter().position(|o| t(o) >= last.min(watched_until)).unwrap_or(odometry.len());
    // The first message at or after a correction carries it; one stamped exactly at it may
    // have gone out just before (the scan that decided it arrived after that IMU sample's
    // pose), and then the next one does (seen once in CI). So each correction may raise the
    // counter at one of these.
    let may_rise = |c: u64| -> Vec<usize> {
        match odometry.iter().position(|o| t(o) >= c) {
            Some(at) if t(&odometry[at]) == c => vec![at, at + 1],
            Some(at) => vec![at],
            None => vec![],
        }
    };
    let mut rises = Vec::new();
    for i in lo + 1..hi {
        let rise = u(&odometry[i], "reset_counter").wrapping_sub(u(&odometry[i - 1], "reset_counter")) % 256;
        assert!(rise <= 1, "{}\n{}", odometry[i - 1], odometry[i]);
        if rise == 1 {
            rises.push(i);
        }
    }
    // Every rise has its correction, and every correction well inside has its rise.
    for &i in &rises {
        assert!(
            corrections.iter().any(|&c| may_rise(c).contains(&i)),
            "the counter rose at {} without a correction (corrections at {corrections:?})",
            odometry[i]
        );
    }
    let inside: Vec<u64> =
        corrections.iter().copied().filter(|&c| may_rise(c).iter().all(|&i| i > lo && i + 1 < hi)).collect();
    assert!(!inside.is_empty(), "no standstill correction in the run:\n{log}");
    for &c in &inside {
        assert!(
            may_rise(c).iter().filter(|i| rises.contains(i)).count() == 1,
            "correction at {c}: no rise of the counter at its message (rises at {rises:?})"
        );
    }
}

/// `t_s,x,y,z,qw,qx,qy,qz` rows of a trajectory CSV, by stamp in ns.
fn trajectory(path: &Path) -> BTreeMap<u64, ([f64; 3], nalgebra::UnitQuaternion<f64>)> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|c| c.parse().expect("number")).collect();
            let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(v[4], v[5], v[6], v[7]));
            ((v[0] * 1e9).round() as u64, ([v[1], v[2], v[3]], q))
        })
        .collect()
}

#[test]
fn mavlink_odometry_of_a_simulated_walk_converted_back_is_the_truth_within_the_estimators_error() {
    use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
    let _cores = cores();
    let dir = scratch_dir("mavlink_truth");
    let prefix = unique_prefix("mavlink_truth");
    let (status, _, err) = run(Command::new(bin("kestrel"))
        .args(["sim", "--scenario", "corridor", "--seed", "3", "--truth-spacing", "0.5", "--out"])
        .arg(dir.join("sim")));
    assert!(status.success(), "{err}");
    let calibration = dir.join("sim/truth_calibration.toml");
    let truth = trajectory(&dir.join("sim/truth_trajectory.csv"));

    let config = pipeline_running(&dir, &prefix, "[\"recorder\", \"mavlink\", \"estimator\"]");
    let estimator = dir.join("estimator.toml");
    let text = std::fs::read_to_string(&estimator).expect("estimator.toml");
    assert!(text.contains("[calibration]\n") && text.contains("file = \"\""), "{text}");
    std::fs::write(&estimator, text.replacen("file = \"\"", &format!("file = \"{}\"", calibration.display()), 1))
        .expect("write estimator.toml");
    // A mounting that is not the identity, and a lever arm, so that orientation and position
    // are coupled in what goes out.
    let lever = Vector3::new(0.2, 0.1, -0.3);
    let port = free_udp_port();
    let lever_arm = format!("imu_in_vehicle_m = [{}, {}, {}]", lever.x, lever.y, lever.z);
    write_mavlink_config(&dir, &prefix, port, &[("imu_in_vehicle_m = [0.0, 0.0, 0.0]", &lever_arm)]);
    let written = std::fs::read_to_string(dir.join("mavlink.toml")).expect("mavlink.toml");
    // The default mounting, which the conversion below assumes.
    assert!(written.contains("vehicle_from_imu_wxyz = [0.0, 1.0, 0.0, 0.0]"), "{written}");
    let decoder = oracle(&["udp", "--port", &port.to_string(), "--duration", "30", "--autopilot", "none"]);
    let supervisor = crate::pipeline::ready_pipeline(&config);
    let (status, _, err) = run(crate::pipeline::kestrel(&config)
        .arg("replay")
        .arg(dir.join("sim/recording.mcap"))
        .args(["--rate", "4", "--topics", "imu/raw,lidar/scan"]));
    assert!(status.success(), "{err}");
    std::thread::sleep(Duration::from_millis(300));
    let log = supervisor.stderr();
    crate::pipeline::stop_cleanly(supervisor);
    let (odometry, summary) = decoded(&decoder, Duration::from_secs(30));
    assert!(!log.contains("restarting"), "a daemon died:\n{log}");
    assert_wire_format(&odometry, &summary);
    // What the estimator published, as the recorder kept it.
    let files = crate::pipeline::recordings(&dir);
    assert_eq!(files.len(), 1, "{files:?}");
    let mut estimate = BTreeMap::new();
    for m in kestrel_recording::Recording::open(&files[0]).expect("recording").messages().expect("messages") {
        if let kestrel_recording::Sample::PoseLive(p) = m.expect("message").sample {
            let [w, x, y, z] = p.world_from_body;
            let q = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
            estimate.insert(p.stamp_ns, (p.position_m, q, Vector3::from(p.velocity_m_s)));
        }
    }

    // Converted back by hand, without the daemon's code: MAVLink's local frame is x north,
    // y east, z down and kestrel's world x north, y west, z up, so both flips are D; the
    // default mounting (IMU x forward, z up; vehicle FRD) is D too.
    let d = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0));
    let cos_between = |a: &Matrix3<f64>, b: &Matrix3<f64>| ((a.transpose() * b).trace().clamp(-1.0, 3.0) - 1.0) / 2.0;
    let rot = |q: &UnitQuaternion<f64>| q.to_rotation_matrix().into_inner();
    let (mut checked, mut moving, mut turning) = (0, 0, 0);
    let (mut worst_position, mut worst_excess, mut worst_rate, mut worst_error) = (0.0f64, f64::MIN, 0.0f64, 0.0f64);
    for o in &odometry {
        let stamp = u(o, "time_usec") * 1000;
        // Poses before the estimator is initialised are not checked (quality -1).
        if o["quality"].as_i64() == Some(-1) {
            continue;
        }
        let (Some(&(p_est, q_est, v_est)), Some(&(p_true, q_true))) = (estimate.get(&stamp), truth.get(&stamp)) else {
            // The replay keeps the recording's stamps: every pose is an IMU sample's.
            panic!("ODOMETRY at {stamp} ns is no published pose of the run: {o}");
        };
        let q = o["q"].as_array().expect("q");
        let q: Vec<f64> = q.iter().map(|c| c.as_f64().expect("q")).collect();
        let r_lv = rot(&UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3])));
        let r_wb = d * r_lv * d;
        let vehicle_local = Vector3::new(f(o, "x"), f(o, "y"), f(o, "z"));
        let imu_world = d * (vehicle_local + r_lv * lever);
        // The autopilot gets the published pose: to float precision.
        let off = (imu_world - Vector3::from(p_est)).norm();
        assert!(off < 2e-3, "{off} m from the published pose at {stamp}: {o}");
        assert!(cos_between(&r_wb, &rot(&q_est)) > (0.1f64.to_radians()).cos(), "attitude at {stamp}: {o}");
        // And the estimate is the truth within the estimator's own error, in the truth's
        // frame (the run starts at the truth's origin and heading): a sign or an axis wrong
        // anywhere would put it metres off once the walk has turned its corner.
        let error = (Vector3::from(p_est) - Vector3::from(p_true)).norm();
        let back = (imu_world - Vector3::from(p_true)).norm();
        worst_error = worst_error.max(error);
        worst_excess = worst_excess.max(back - error);
        worst_position = worst_position.max(back);
        assert!(back <= error + 2e-3, "{back} m from the truth where the estimate is {error} m off, at {stamp}");
        let attitude_error = cos_between(&rot(&q_est), &rot(&q_true)).clamp(-1.0, 1.0).acos();
        let attitude_back = cos_between(&r_wb, &rot(&q_true)).clamp(-1.0, 1.0).acos();
        assert!(attitude_back <= attitude_error + 0.1f64.to_radians(), "attitude at {stamp}");
        // Velocity (vehicle origin, FRD) back to the IMU's velocity in the world, against the
        // truth's motion over ±20 ms. The angular rate (FRD) is the turn of the poses over the
        // last 20 ms (`rate_window_ms`): against the published poses' and the truth's turn
        // over the same window.
        let window = 20_000_000;
        let (Some(before), Some(after), Some(published_before)) =
            (truth.get(&(stamp - window)), truth.get(&(stamp + window)), estimate.get(&(stamp - window)))
        else {
            continue;
        };
        let true_velocity = (Vector3::from(after.0) - Vector3::from(before.0)) / 0.04;
        let true_rate = (before.1.inverse() * q_true).scaled_axis() / 0.02;
        let published_rate = (published_before.1.inverse() * q_est).scaled_axis() / 0.02;
        let rate_vehicle = Vector3::new(f(o, "rollspeed"), f(o, "pitchspeed"), f(o, "yawspeed"));
        let velocity_vehicle = Vector3::new(f(o, "vx"), f(o, "vy"), f(o, "vz"));
        let velocity_world = d * r_lv * (velocity_vehicle + rate_vehicle.cross(&lever));
        let rate_body = d * rate_vehicle;
        worst_rate = worst_rate.max((rate_body - published_rate).norm());
        assert!(
            (rate_body - published_rate).norm() < 0.02,
            "rate {rate_body:?}, poses' {published_rate:?} at {stamp}: {o}"
        );
        assert!(
            (rate_body - true_rate).norm() <= (published_rate - true_rate).norm() + 0.02,
            "rate {rate_body:?}, poses' {published_rate:?}, truth {true_rate:?} at {stamp}: {o}"
        );
        if true_rate.z.abs() > 0.3 {
            // A turn to the right is a positive yaw rate in FRD.
            assert_eq!(rate_vehicle.z > 0.0, true_rate.z < 0.0, "yaw rate {rate_vehicle:?}, truth {true_rate:?}: {o}");
            turning += 1;
        }
        assert!((velocity_world - v_est).norm() < 2e-3, "velocity {velocity_world:?}, published {v_est:?}: {o}");
        assert!(
            (velocity_world - true_velocity).norm() <= (v_est - true_velocity).norm() + 2e-3,
            "velocity {velocity_world:?}, published {v_est:?}, truth {true_velocity:?} at {stamp}: {o}"
        );
        if true_velocity.norm() > 0.5 && v_est.norm() > 0.5 {
            moving += 1;
            let cos = velocity_world.dot(&true_velocity) / (velocity_world.norm() * true_velocity.norm());
            assert!(cos > 0.9, "velocity {velocity_world:?}, truth {true_velocity:?} at {stamp}: {o}");
        }
        checked += 1;
    }
    println!(
        "{checked} ODOMETRY messages against the truth ({moving} walking, {turning} turning): at most {worst_position:.3} m \
         from the truth (the published pose at most {worst_error:.3} m), at most {worst_excess:.4} m worse than the \
         published pose, rate within {worst_rate:.4} rad/s of the poses' turn"
    );
    // The estimator's own error on this walk is centimetres to decimetres; metres would be
    // a frame that does not match the truth's.
    assert!(worst_error < 0.5, "the live pose is {worst_error} m off the truth");
    assert!(checked > 200 && moving > 50 && turning > 5, "{checked} checked, {moving} walking, {turning} turning");
}

/// `mode = "lidar"` → `"imu"`, the IMU detector for a pipeline without a LiDAR.
fn imu_standstill(estimator_toml: &Path) {
    let text = std::fs::read_to_string(estimator_toml).expect("estimator.toml");
    assert!(text.contains("mode = \"lidar\""), "{text}");
    std::fs::write(estimator_toml, text.replacen("mode = \"lidar\"", "mode = \"imu\"", 1)).expect("write");
}

#[test]
fn kestrel_imu_and_kestrel_mavlink_share_one_flight_controller_port_through_a_router() {
    let _cores = cores();
    let dir = scratch_dir("mavlink_router");
    let prefix = unique_prefix("mavlink_router");
    // The flight controller on a pseudo-terminal: HIGHRES_IMU at 200 Hz, heartbeats.
    let script = repo_root().join("tests/python/flight_controller.py");
    let fc = Proc::spawn("flight_controller", Command::new(python()).arg(script).args(["--duration", "20"]));
    let ready = fc.line(Duration::from_secs(20)).unwrap_or_default();
    let pty = ready.strip_prefix("ready ").unwrap_or_else(|| panic!("flight controller: {ready}\n{}", fc.stderr()));
    // MAVProxy (PyPI) owns the port: the IMU stream goes out to kestrel-imu, and it listens
    // for kestrel-mavlink, whose messages it passes to the flight controller.
    let (imu_port, mavlink_port) = (free_udp_port(), free_udp_port());
    let router = Proc::spawn(
        "mavproxy",
        Command::new(python())
            .arg(python().with_file_name("mavproxy.py"))
            .arg(format!("--master={pty},115200"))
            .arg(format!("--out=udp:127.0.0.1:{imu_port}"))
            .arg(format!("--out=udpin:127.0.0.1:{mavlink_port}"))
            .args(["--daemon", "--non-interactive", "--state-basedir"])
            .arg(&dir),
    );
    let config = pipeline_running(&dir, &prefix, "[\"mavlink\", \"estimator\", \"imu\"]");
    let imu = dir.join("imu.toml");
    let text = std::fs::read_to_string(&imu).expect("imu.toml");
    assert!(text.contains("source = \"sim\"") && text.contains("listen = \"\""), "{text}");
    let text = text.replacen("source = \"sim\"", "source = \"mavlink\"", 1).replacen(
        "listen = \"\"",
        &format!("listen = \"127.0.0.1:{imu_port}\""),
        1,
    );
    std::fs::write(&imu, text).expect("write imu.toml");
    imu_standstill(&dir.join("estimator.toml"));
    // The flight controller's own IMU is FRD already.
    write_mavlink_config(
        &dir,
        &prefix,
        mavlink_port,
        &[("vehicle_from_imu_wxyz = [0.0, 1.0, 0.0, 0.0]", "vehicle_from_imu_wxyz = [1.0, 0.0, 0.0, 0.0]")],
    );
    let supervisor = crate::pipeline::ready_pipeline(&config);
    let hz = run(crate::pipeline::kestrel(&config).args(["hz", "imu/raw", "--duration", "4"]));
    let summary = fc.lines_until_eof(Duration::from_secs(30));
    let log = supervisor.stderr();
    crate::pipeline::stop_cleanly(supervisor);
    drop(router);
    let summary: Value = summary
        .iter()
        .find_map(|l| serde_json::from_str(l).ok())
        .unwrap_or_else(|| panic!("no summary from the flight controller:\n{}\n{log}", fc.stderr()));
    println!("flight controller: {summary}\nkestrel hz imu/raw: {}", hz.1.lines().next_back().unwrap_or(""));
    assert!(!log.contains("restarting"), "a daemon died:\n{log}");
    // The IMU came through the router at its rate...
    assert!(hz.0.success(), "{}", hz.2);
    let last_report = hz.1.lines().rfind(|l| l.contains(" Hz "));
    let rate: f64 = last_report.and_then(|l| l.split_whitespace().nth(1)?.parse().ok()).unwrap_or(0.0);
    assert!((rate - 200.0).abs() < 10.0, "imu/raw at {rate} Hz:\n{}", hz.1);
    // ...and the pose went back through it to the flight controller, in ArduPilot's frames.
    assert_eq!(summary["bad_data"], 0, "{summary}");
    let odometry = summary["odometry"].as_u64().unwrap_or(0);
    assert!(odometry > 100, "{odometry} ODOMETRY at the flight controller: {summary}\n{log}");
    assert_eq!(summary["frames"], serde_json::json!([[20, 12]]), "{summary}");
    assert!(summary["back"]["1/197/HEARTBEAT"].as_u64().unwrap_or(0) >= 5, "{summary}");
}
