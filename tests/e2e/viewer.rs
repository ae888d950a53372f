//! kestrel-viewer with real Foxglove WebSocket clients (`tests/python/foxglove_client.py`:
//! the `websockets` library, subprotocol `foxglove.sdk.v1`, protobuf decoded with the
//! descriptors the server advertises): every channel and schema, `/pose` against what
//! `pose/live` carried, `/imu` and `/range` against the replayed drone's samples, `/map` against `kestrel map save` for a client that was there from
//! the start, one that connects once the map is built and one of a viewer started after the
//! mapper (which asks the mapper for its map); and three clients, one that never
//! reads, beside a pipeline that loses nothing while the stalled client's drops are counted.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use kestrel_recording::{Recording, Sample};
use kestrel_tests::*;
use serde_json::Value;

use crate::pipeline::{
    channel, edit_run_file, info, kestrel, pipeline_configs, ready_pipeline, recordings, stop_cleanly,
};

/// The channels and their schemas, as a Foxglove client sees them advertised.
const CHANNELS: [(&str, &str, &str); 10] = [
    ("/tf", "protobuf", "foxglove.FrameTransforms"),
    ("/pose", "protobuf", "foxglove.PoseInFrame"),
    ("/path", "protobuf", "foxglove.PosesInFrame"),
    ("/scan", "protobuf", "foxglove.LaserScan"),
    ("/points", "protobuf", "foxglove.PointCloud"),
    ("/map", "protobuf", "foxglove.PointCloud"),
    ("/motion", "protobuf", "foxglove.Log"),
    ("/health", "json", "kestrel.ViewerHealth"),
    ("/imu", "json", "kestrel.Imu"),
    ("/range", "json", "kestrel.Range"),
];

/// The port the viewer said it listens on (`ws://127.0.0.1:PORT` in its log, or in that of
/// `kestrel run`, which passes it on).
fn viewer_port(p: &Proc) -> u16 {
    let port = wait_for(Duration::from_secs(20), || {
        let log = p.stderr();
        let rest = log.split("ws://127.0.0.1:").nth(1)?;
        rest.chars().take_while(char::is_ascii_digit).collect::<String>().parse().ok()
    });
    port.unwrap_or_else(|| panic!("no viewer address in the log of {}:\n{}", p.name, p.stderr()))
}

/// A Python Foxglove client; `args` after `--url` and `--out`.
fn client(name: &str, port: u16, out: &Path, args: &[&str]) -> Proc {
    let script = repo_root().join("tests/python/foxglove_client.py");
    Proc::spawn(
        name,
        Command::new(python())
            .arg(script)
            .arg("--url")
            .arg(format!("ws://127.0.0.1:{port}"))
            .arg("--out")
            .arg(out)
            .args(args),
    )
}

fn until_subscribed(p: &Proc, ready: &Path) {
    let ok = wait_for(Duration::from_secs(20), || ready.is_file().then_some(()));
    assert!(ok.is_some(), "{} did not subscribe:\n{}", p.name, p.stderr());
}

fn finish(mut p: Proc, out: &Path) -> Value {
    let status = p.wait_timeout(Duration::from_secs(30)).unwrap_or_else(|| panic!("{} did not end", p.name));
    assert!(status.success(), "{}: {status}\n{}", p.name, p.stderr());
    let text = std::fs::read_to_string(out).unwrap_or_else(|e| panic!("{}: {e}", out.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", out.display()))
}

/// The voxels of a map PLY as the mapper writes it: `x y z intensity` float32 and `count`
/// uint32, little-endian.
fn read_map_ply(path: &Path) -> Vec<[f32; 4]> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let end = bytes.windows(11).position(|w| w == b"end_header\n").expect("PLY header") + 11;
    let head = String::from_utf8_lossy(&bytes[..end]);
    let n: usize = head
        .lines()
        .find_map(|l| l.strip_prefix("element vertex "))
        .and_then(|v| v.trim().parse().ok())
        .expect("count");
    assert!(head.contains("binary_little_endian") && head.contains("property uint count"), "{head}");
    let f = |b: &[u8]| f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
    (0..n)
        .map(|i| {
            let r = &bytes[end + i * 20..end + i * 20 + 20];
            [f(&r[0..]), f(&r[4..]), f(&r[8..]), f(&r[12..])]
        })
        .collect()
}

/// A client's `/map` as `x y z intensity` rows (the client writes each float32's bits).
fn client_map(seen: &Value) -> Vec<[f32; 4]> {
    seen["map"]
        .as_array()
        .expect("map")
        .iter()
        .map(|p| {
            let v: Vec<f32> = p
                .as_array()
                .expect("point")
                .iter()
                .map(|c| f32::from_bits(c.as_u64().and_then(|b| u32::try_from(b).ok()).expect("bits")))
                .collect();
            [v[0], v[1], v[2], v[3]]
        })
        .collect()
}

fn sorted(mut v: Vec<[f32; 4]>) -> Vec<[f32; 4]> {
    v.sort_by(|a, b| {
        a.iter().zip(b).map(|(x, y)| x.total_cmp(y)).find(|o| o.is_ne()).unwrap_or(std::cmp::Ordering::Equal)
    });
    v
}

/// The shipped configuration with the viewer in the run and listening on a free port.
fn viewer_pipeline(dir: &Path, prefix: &str, daemons: &str, viewer_extra: &[(&str, &str)]) -> PathBuf {
    let config = pipeline_configs(dir, prefix);
    edit_run_file(&config, &[("daemons = [\"recorder\", \"mapper\", \"estimator\", \"lidar\", \"imu\"]", daemons)]);
    let viewer = dir.join("viewer.toml");
    let mut text = std::fs::read_to_string(&viewer).expect("viewer.toml");
    for (from, to) in [("bind = \"127.0.0.1:8765\"", "bind = \"127.0.0.1:0\"")].iter().chain(viewer_extra) {
        assert!(text.contains(from), "{from} not in viewer.toml");
        text = text.replace(from, to);
    }
    std::fs::write(&viewer, text).expect("write viewer.toml");
    config
}

#[test]
fn viewer_serves_every_channel_pose_as_pose_live_and_the_whole_map_to_early_and_late_clients() {
    let _cores = cores();
    let dir = scratch_dir("viewer");
    let prefix = unique_prefix("viewer");
    // The paper's corridor walk with its four stops, replayed through the pipeline as fast
    // as it goes (nothing lost: blocking delivery); the map is complete when it ends.
    let (status, _, err) = run(Command::new(bin("kestrel"))
        .args(["sim", "--scenario", "corridor", "--seed", "3", "--out"])
        .arg(dir.join("sim")));
    assert!(status.success(), "kestrel sim: {err}");
    let config = viewer_pipeline(
        &dir,
        &prefix,
        "daemons = [\"viewer\", \"recorder\", \"mapper\", \"mavlink\", \"bridge\", \"estimator\"]",
        &[],
    );
    // kestrel-mavlink sends to a UDP port nobody reads, and kestrel-bridge to a Zenoh network
    // of one: their reports are what /health shows.
    let port = std::net::UdpSocket::bind("127.0.0.1:0").and_then(|s| s.local_addr()).expect("free port").port();
    crate::mavlink::write_mavlink_config(&dir, &prefix, port, &[]);
    let estimator = dir.join("estimator.toml");
    let text = std::fs::read_to_string(&estimator).expect("estimator.toml");
    std::fs::write(
        &estimator,
        text.replace("delivery = \"lossy\"", "delivery = \"blocking\"")
            .replace("blocking_timeout_ms = 2000", "blocking_timeout_ms = 30000"),
    )
    .expect("write");
    // The mapper's voxels are 10 cm, the viewer's configured edge stays 5 cm: the viewer
    // files the map by the edge the mapper's updates carry (the clients, as a user's would,
    // know the mapper's).
    let mapper = dir.join("mapper.toml");
    let text = std::fs::read_to_string(&mapper).expect("mapper.toml");
    assert!(text.contains("voxel_m = 0.05\n"), "{text}");
    std::fs::write(&mapper, text.replace("voxel_m = 0.05\n", "voxel_m = 0.1\n")).expect("write");
    let supervisor = ready_pipeline(&config);
    let port = viewer_port(&supervisor);

    let early_out = dir.join("early.json");
    let early_ready = dir.join("early.ready");
    let stop = dir.join("stop");
    let early = client(
        "early client",
        port,
        &early_out,
        &[
            "--until-file",
            stop.to_str().expect("utf-8"),
            "--ready-file",
            early_ready.to_str().expect("utf-8"),
            "--voxel-m",
            "0.1",
        ],
    );
    until_subscribed(&early, &early_ready);
    // Bad input from the network never stops the viewer (the clients here are served on).
    let rogue_out = dir.join("rogue.json");
    let rogue = finish(client("rogue client", port, &rogue_out, &["--rogue"]), &rogue_out);
    assert_eq!(rogue["refused_old_protocol"], true, "the server took foxglove.websocket.v1");
    let (status, _, err) = run(kestrel(&config).arg("replay").arg(dir.join("sim/recording.mcap")).args([
        "--max",
        "--topics",
        "imu/raw,lidar/scan",
        "--give-up-s",
        "30",
    ]));
    assert!(status.success(), "replay: {err}\n{}", supervisor.stderr());
    // The mapper publishes changed voxels every 500 ms: let the last ones out, then ask it
    // for its map.
    std::thread::sleep(Duration::from_secs(2));
    let saved = dir.join("saved.ply");
    let (status, out, err) = run(kestrel(&config).args(["map", "save"]).arg(&saved));
    assert!(status.success(), "map save: {out}{err}");
    // A client that comes now gets the whole map on subscribing.
    let late_out = dir.join("late.json");
    let late = client("late client", port, &late_out, &["--topics", "/map", "--seconds", "3", "--voxel-m", "0.1"]);
    let late = finish(late, &late_out);
    // A viewer that starts now (restarted, or started after the pipeline) asks the mapper for
    // the map it has, and serves it whole too.
    let second_config = dir.join("viewer2.toml");
    std::fs::write(&second_config, format!("[bus]\nprefix = \"{prefix}\"\n[server]\nbind = \"127.0.0.1:0\"\n"))
        .expect("write");
    let second = Proc::spawn("second viewer", Command::new(bin("kestrel-viewer")).arg("--config").arg(&second_config));
    let filled =
        wait_for(Duration::from_secs(20), || second.stderr().contains("took the map the mapper had").then_some(()));
    assert!(filled.is_some(), "the second viewer did not take the mapper's map:\n{}", second.stderr());
    let second_port = viewer_port(&second);
    let restarted_out = dir.join("restarted.json");
    let restarted = client(
        "client of the second viewer",
        second_port,
        &restarted_out,
        &["--topics", "/map", "--seconds", "3", "--voxel-m", "0.1"],
    );
    let restarted = finish(restarted, &restarted_out);
    second.signal(libc::SIGTERM);
    std::fs::write(&stop, "").expect("stop file");
    let early = finish(early, &early_out);
    let log = supervisor.stderr();
    assert!(!log.contains("restarting"), "a daemon died:\n{log}");
    stop_cleanly(supervisor);

    // The handshake, serverInfo and the advertisement.
    assert_eq!(early["subprotocol"], "foxglove.sdk.v1");
    assert_eq!(early["server_info"]["op"], "serverInfo");
    assert_eq!(early["server_info"]["name"], "kestrel");
    let mut advertised: Vec<(String, String, String)> = early["channels"]
        .as_array()
        .expect("channels")
        .iter()
        .map(|c| {
            (
                c["topic"].as_str().unwrap_or("").into(),
                c["encoding"].as_str().unwrap_or("").into(),
                c["schemaName"].as_str().unwrap_or("").into(),
            )
        })
        .collect();
    advertised.sort();
    let mut expected: Vec<(String, String, String)> =
        CHANNELS.iter().map(|(t, e, s)| ((*t).into(), (*e).into(), (*s).into())).collect();
    expected.sort();
    assert_eq!(advertised, expected);
    for c in early["channels"].as_array().expect("channels") {
        let encoding = if c["encoding"] == "json" { "jsonschema" } else { "protobuf" };
        assert_eq!(c["schemaEncoding"], encoding, "{c}");
        assert!(c["schema_bytes"].as_u64().is_some_and(|n| n > 100), "no schema: {c}");
    }
    assert_eq!(early["errors"].as_array().map(Vec::len), Some(0), "decoding errors: {}", early["errors"]);
    // The corridor walker carries no rangefinder: /range is the drone's test below.
    for (topic, _, _) in CHANNELS.iter().filter(|c| c.0 != "/range") {
        assert!(early["counts"][topic].as_u64().is_some_and(|n| n > 0), "no {topic} message: {}", early["counts"]);
    }
    assert_eq!(early["counts"].get("/range"), None, "a /range message without a rangefinder");

    // /pose: each one is a pose/live sample, exactly.
    let files = recordings(&dir);
    let mut live = HashMap::new();
    for file in &files {
        for m in Recording::open(file).expect("recording").messages().expect("messages") {
            if let Sample::PoseLive(p) = m.expect("message").sample {
                live.insert(p.stamp_ns, p);
            }
        }
    }
    let poses = early["poses"].as_array().expect("poses");
    assert!(poses.len() >= 10, "{} /pose messages", poses.len());
    for p in poses {
        let stamp = p[0].as_u64().expect("stamp");
        let want = live.get(&stamp).unwrap_or_else(|| panic!("/pose at {stamp} ns is no pose/live sample"));
        let got: Vec<f64> = (1..8).map(|i| f64::from_bits(p[i].as_u64().expect("bits"))).collect();
        assert_eq!(&got[..3], &want.position_m[..], "position at {stamp}");
        let [w, x, y, z] = want.world_from_body;
        for (g, e) in got[3..].iter().zip([x, y, z, w]) {
            assert!((g - e).abs() < 1e-12, "orientation at {stamp}: {got:?} against {:?}", want.world_from_body);
        }
        assert_eq!(p[8], "world");
    }

    // /imu: each one is an imu/raw sample of the replayed recording, exactly.
    let imu = raw_imu(&dir.join("sim/recording.mcap"));
    let plotted = early["imu"].as_array().expect("imu");
    assert!(plotted.len() >= 10, "{} /imu messages", plotted.len());
    plotted.iter().for_each(|m| check_imu_json(m, &imu));

    // The other channels, decoded.
    let tf = early["tf"].as_array().expect("tf");
    assert_eq!((tf[0]["parent"].as_str(), tf[0]["child"].as_str()), (Some("world"), Some("body")));
    assert_eq!((tf[1]["parent"].as_str(), tf[1]["child"].as_str()), (Some("body"), Some("lidar")));
    assert!(live.contains_key(&tf[0]["stamp_ns"].as_u64().expect("stamp")), "/tf is a pose/live sample's");
    for s in early["scans"].as_array().expect("scans") {
        assert_eq!((s["frame"].as_str(), s["bins"].as_u64()), (Some("lidar"), Some(720)), "{s}");
        assert!(s["returns"].as_u64().is_some_and(|n| n > 100), "{s}");
    }
    let points = &early["points_first"];
    assert_eq!((points["frame"].as_str(), points["stride"].as_u64()), (Some("world"), Some(16)), "{points}");
    assert_eq!(points["fields"], serde_json::json!(["x", "y", "z", "intensity"]));
    let motion: Vec<&str> =
        early["motion"].as_array().expect("motion").iter().filter_map(|m| m["message"].as_str()).collect();
    assert!(motion.iter().filter(|m| m.starts_with("standstill began")).count() >= 3, "{motion:?}");
    assert!(early["path"]["poses"].as_u64().is_some_and(|n| n > 100), "{}", early["path"]);
    let health = &early["health"];
    assert!(health["topics"]["pose_live"]["received"].as_u64().is_some_and(|n| n > 1000), "{health}");
    assert_eq!(health["topics"]["pose_live"]["missed"].as_u64(), Some(0), "{health}");
    // The sources' and the autopilot link's own reports.
    let autopilot = &health["sources"]["mavlink"];
    assert!(autopilot["link"].as_str().is_some_and(|l| l.starts_with("udpout:")), "{health}");
    // How many depends on how long the link has run when this report was taken (10 once, on
    // a loaded machine, against a bound of > 10): that it counts is the point.
    assert!(autopilot["odometry_sent"].as_u64().is_some_and(|n| n > 0), "{health}");
    let bridge = &health["sources"]["bridge"];
    assert!(bridge["source"].as_str().is_some_and(|s| s.starts_with("bridge:")), "{health}");
    assert!(bridge["carried"].as_u64().is_some_and(|n| n > 10), "{health}");
    assert_eq!(bridge["refused"].as_u64(), Some(0), "{health}");
    // The estimator's and the mapper's own: what they took, and nothing lost (blocking
    // delivery, a replay the estimator keeps up with).
    let estimator = &health["sources"]["estimator"];
    assert!(estimator["taken"].as_u64().is_some_and(|n| n > 1000), "{health}");
    assert_eq!((estimator["refused"].as_u64(), estimator["lost"].as_u64()), (Some(0), Some(0)), "{health}");
    let mapper = &health["sources"]["mapper"];
    assert!(mapper["taken"].as_u64().is_some_and(|n| n > 10), "{health}");
    assert_eq!(mapper["lost"].as_u64(), Some(0), "{health}");
    let recorder = &health["sources"]["recorder"];
    assert!(recorder["received"].as_u64().is_some_and(|n| n > 1000), "{health}");
    assert_eq!(recorder["write_errors"].as_u64(), Some(0), "{health}");

    // /map: the early client accumulated the updates, the late one got the whole map at once;
    // both are the mapper's map.
    let truth = sorted(read_map_ply(&saved));
    assert!(truth.len() > 1000, "{} voxels", truth.len());
    let recording = info(&files[0]);
    assert!(channel(&recording, "/kestrel/map")["messages"].as_u64().is_some_and(|n| n > 0));
    for (name, seen) in [("early", &early), ("late", &late), ("second viewer's", &restarted)] {
        let map = sorted(client_map(seen));
        assert_eq!(map.len(), truth.len(), "{name} client's /map voxels");
        assert!(map == truth, "{name} client's /map differs from `kestrel map save`");
    }
    assert!(late["map_messages"].as_u64().is_some_and(|n| n >= 1), "{}", late["map_messages"]);
    assert!(log.contains("filing voxels by the mapper's voxel edge"), "{log}");
    // The copy itself holds the mapper's voxels, one per cell (by a 5 cm edge it held
    // several of one 10 cm voxel, which a client that keys them hides and Foxglove shows).
    let viewer = &health["viewer"];
    assert_eq!((viewer["map_voxel_m"].as_f64(), viewer["map_evicted"].as_u64()), (Some(0.1), Some(0)), "{health}");
    assert_eq!(viewer["map_voxels"].as_u64(), Some(truth.len() as u64), "{health}");
}

/// The `imu/raw` samples of a recording by stamp.
fn raw_imu(recording: &Path) -> HashMap<u64, kestrel_types::ImuSample> {
    let mut out = HashMap::new();
    for m in Recording::open(recording).expect("recording").messages().expect("messages") {
        if let Sample::ImuRaw(s) = m.expect("message").sample {
            out.insert(s.stamp_ns, s);
        }
    }
    out
}

/// A `/imu` message is the `imu/raw` sample of its stamp, every value exactly.
fn check_imu_json(m: &Value, imu: &HashMap<u64, kestrel_types::ImuSample>) {
    let stamp = m["stamp_ns"].as_u64().expect("stamp_ns");
    let s = imu.get(&stamp).unwrap_or_else(|| panic!("/imu at {stamp} ns is no imu/raw sample: {m}"));
    let v = |key: &str| -> Vec<f64> { m[key].as_array().expect(key).iter().map(|x| x.as_f64().expect(key)).collect() };
    assert_eq!((v("gyro_rad_s"), v("accel_m_s2")), (s.gyro_rad_s.to_vec(), s.accel_m_s2.to_vec()), "{m}");
    assert_eq!(m["seq"].as_u64(), Some(s.seq), "{m}");
    assert_eq!(m["gyro_saturated"], false, "{m}");
}

#[test]
fn the_viewer_plots_every_rangefinder_sample_and_the_imu_of_a_replayed_drone() {
    let dir = scratch_dir("viewer_drone");
    let prefix = unique_prefix("viewer_drone");
    let (status, _, err) = run(Command::new(bin("kestrel"))
        .args(["sim", "--scenario", "drone", "--lidar", "ld06", "--seed", "6", "--truth-spacing", "0.5", "--out"])
        .arg(dir.join("sim")));
    assert!(status.success(), "kestrel sim: {err}");
    let recording = dir.join("sim/recording.mcap");
    let config = viewer_pipeline(&dir, &prefix, "daemons = [\"viewer\"]", &[]);
    let supervisor = ready_pipeline(&config);
    let port = viewer_port(&supervisor);
    let (out, ready, stop) = (dir.join("client.json"), dir.join("client.ready"), dir.join("stop"));
    let c = client(
        "plot client",
        port,
        &out,
        &[
            "--topics",
            "/imu,/range",
            "--until-file",
            stop.to_str().expect("utf-8"),
            "--ready-file",
            ready.to_str().expect("utf-8"),
        ],
    );
    until_subscribed(&c, &ready);
    // Ten times the recorded pace: range/down at 1 kHz, imu/raw at 2.5 kHz into the viewer,
    // which polls every 20 ms.
    let (status, _, err) =
        run(kestrel(&config).arg("replay").arg(&recording).args(["--rate", "10", "--topics", "imu/raw,range/down"]));
    assert!(status.success(), "replay: {err}\n{}", supervisor.stderr());
    std::thread::sleep(Duration::from_millis(500));
    std::fs::write(&stop, "").expect("stop file");
    let seen = finish(c, &out);
    stop_cleanly(supervisor);

    // /range: every range/down sample, in order, its distance exactly, null where not valid.
    let mut ranges = Vec::new();
    for m in Recording::open(&recording).expect("recording").messages().expect("messages") {
        if let Sample::RangeDown(r) = m.expect("message").sample {
            ranges.push(r);
        }
    }
    let plotted = seen["range"].as_array().expect("range");
    assert!(ranges.len() > 6_000, "{} range/down samples", ranges.len());
    assert_eq!(plotted.len(), ranges.len(), "/range messages against range/down samples");
    let mut invalid = 0;
    for (m, r) in plotted.iter().zip(&ranges) {
        assert_eq!((m["stamp_ns"].as_u64(), m["seq"].as_u64()), (Some(r.stamp_ns), Some(r.seq)), "{m}");
        assert_eq!(m["valid"], r.is_valid(), "{m}");
        if r.is_valid() {
            assert_eq!(m["distance_m"].as_f64().map(|d| d as f32), Some(r.distance_m), "{m}");
        } else {
            assert!(m["distance_m"].is_null(), "{m}");
            invalid += 1;
        }
        assert_eq!(m["min_range_m"].as_f64().map(|d| d as f32), Some(r.min_range_m), "{m}");
    }
    assert!(invalid > 0, "the landed drone's rangefinder is below its minimum at the start");
    // /imu: at most imu_hz (100 Hz) of the 2.5 kHz, each an imu/raw sample exactly.
    let imu = raw_imu(&recording);
    let plotted = seen["imu"].as_array().expect("imu");
    assert!((100..=1_000).contains(&plotted.len()), "{} /imu messages in ~7 s at 100 Hz", plotted.len());
    plotted.iter().for_each(|m| check_imu_json(m, &imu));
}

#[test]
fn three_clients_one_stalled_the_pipeline_loses_nothing_and_the_stalled_client_s_drops_are_counted() {
    let _cores = cores();
    let dir = scratch_dir("viewer_stall");
    let prefix = unique_prefix("viewer_stall");
    // Every pose/live sample to each client, scans of 16384 bins (256 KB each) and a short
    // queue: the kernel's socket buffers (up to 4 MB) and then the stalled client's queue
    // fill within seconds.
    let config = viewer_pipeline(
        &dir,
        &prefix,
        "daemons = [\"viewer\", \"recorder\", \"mapper\", \"estimator\", \"range\", \"lidar\", \"imu\"]",
        &[
            ("pose_hz = 50.0", "pose_hz = 0.0"),
            ("queue_messages = 1024", "queue_messages = 64"),
            ("scan_bins = 720", "scan_bins = 16384"),
        ],
    );
    let supervisor = ready_pipeline(&config);
    let port = viewer_port(&supervisor);
    let stop = dir.join("stop");
    let stop_arg = stop.to_str().expect("utf-8");
    let mut clients = Vec::new();
    for (name, stall) in [("reader 1", false), ("reader 2", false), ("stalled", true)] {
        let out = dir.join(format!("{}.json", name.replace(' ', "_")));
        let ready = dir.join(format!("{}.ready", name.replace(' ', "_")));
        let mut args = vec!["--until-file", stop_arg, "--ready-file", ready.to_str().expect("utf-8")];
        if stall {
            args.push("--stall");
        }
        let p = client(name, port, &out, &args);
        until_subscribed(&p, &ready);
        clients.push((p, out));
    }
    std::thread::sleep(Duration::from_secs(15));
    std::fs::write(&stop, "").expect("stop file");
    let seen: Vec<Value> = clients.into_iter().map(|(p, out)| finish(p, &out)).collect();
    stop_cleanly(supervisor);

    // The pipeline lost nothing: a live pose for every IMU sample, no gap anywhere.
    let files = recordings(&dir);
    assert_eq!(files.len(), 1, "{files:?}");
    let info = info(&files[0]);
    let imu = channel(&info, "/kestrel/imu/raw")["messages"].as_u64().expect("count");
    let live = channel(&info, "/kestrel/pose/live")["messages"].as_u64().expect("count");
    assert!(imu > 15 * 200, "{imu} IMU samples");
    assert_eq!(live, imu, "a pose/live for every IMU sample");
    for c in info["channels"].as_array().expect("channels") {
        if c["message_encoding"] == "kestrel-repr-c" {
            assert_eq!(c["seq_gaps"]["missed"].as_u64().unwrap_or(0), 0, "seq gaps on {}", c["topic"]);
        }
    }
    // The readers kept reading; the viewer's report says what each client's queue dropped.
    let received: Vec<u64> = seen[..2].iter().map(|s| s["counts"]["/pose"].as_u64().unwrap_or(0)).collect();
    assert!(received.iter().all(|&n| n > 10 * 200), "/pose messages read: {received:?}");
    let report = &seen[0]["health"]["viewer"];
    let per_client = report["per_client"].as_array().expect("per_client");
    assert_eq!(per_client.len(), 3, "{report}");
    // Clients are numbered as they connect: the stalled one came last.
    let stalled = per_client.iter().max_by_key(|c| c["id"].as_u64()).expect("a client");
    let stalled_drops = stalled["dropped"].as_u64().expect("dropped");
    let reader_drops: u64 =
        per_client.iter().filter(|c| c["id"] != stalled["id"]).map(|c| c["dropped"].as_u64().unwrap_or(0)).sum();
    // Everything sent to it after its socket and its 64-message queue filled was dropped:
    // most of what a reader received in the same time.
    eprintln!("stalled client: {stalled_drops} messages dropped; readers: {reader_drops}; /pose read: {received:?}");
    assert!(
        stalled_drops > received[0] / 2,
        "stalled client dropped {stalled_drops} of about {} messages: {report}",
        received[0]
    );
    assert!(reader_drops < stalled_drops / 10, "readers dropped {reader_drops}: {report}");
    assert_eq!(stalled["queued"].as_u64(), Some(64), "the stalled client's queue is full: {report}");
    // Every acquisition source's own report is among the sources, the rangefinder's too.
    let sources = &seen[0]["health"]["sources"];
    for name in ["imu", "lidar", "range"] {
        assert_eq!(sources[name]["source"].as_str(), Some("sim:loop"), "{name}: {sources}");
        assert!(sources[name]["frames_ok"].as_u64().is_some_and(|n| n > 0), "{name}: {sources}");
    }
}

#[test]
fn kestrel_demo_view_serves_the_walk_while_it_is_replayed() {
    let _cores = cores();
    let dir = scratch_dir("demo_view");
    let port = std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).expect("free port").port();
    let bind = format!("127.0.0.1:{port}");
    let mut demo = Proc::spawn(
        "kestrel demo --view",
        Command::new(bin("kestrel"))
            .args(["demo", "--view", "--bind", &bind, "--pace", "4", "--out"])
            .arg(dir.join("demo"))
            .stdin(std::process::Stdio::null()),
    );
    let serving =
        wait_for(Duration::from_secs(120), || demo.stderr().contains("serves the walk on ws://").then_some(()));
    assert!(serving.is_some(), "the demo never said where the viewer is:\n{}", demo.stderr());
    assert!(demo.stderr().contains(&format!("ws://{bind}")), "{}", demo.stderr());
    // A client watching for a few seconds of the walk (at four times its pace).
    let out = dir.join("watched.json");
    let seen = finish(client("demo client", port, &out, &["--seconds", "6"]), &out);
    assert_eq!(seen["errors"].as_array().map(Vec::len), Some(0), "decoding errors: {}", seen["errors"]);
    for topic in ["/tf", "/pose", "/scan", "/points", "/health"] {
        assert!(seen["counts"][topic].as_u64().is_some_and(|n| n > 0), "no {topic}: {}", seen["counts"]);
    }
    // The demo goes on to its end and its table, and the viewer with the pipeline stops.
    let status = demo.wait_timeout(Duration::from_secs(240)).expect("the demo did not end");
    assert!(status.success(), "{}", demo.stderr());
    let report = std::fs::read_to_string(dir.join("demo/demo.md")).expect("demo.md");
    assert!(report.contains("after calibration"), "{report}");
}

/// The yaw rate of a client's `/pose` messages (`kestrel pub pose/live` turns about z at a
/// constant rate), rad/s: the unwrapped yaw between the first and the last pose.
fn yaw_rate(poses: &[Value]) -> f64 {
    let f = |p: &Value, i: usize| f64::from_bits(p[i].as_u64().expect("bits"));
    let yaw = |p: &Value| 2.0 * f(p, 6).atan2(f(p, 7));
    let stamp = |p: &Value| p[0].as_u64().expect("stamp") as f64 * 1e-9;
    let mut turned = 0.0;
    for w in poses.windows(2) {
        let d = yaw(&w[1]) - yaw(&w[0]);
        turned += (d + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    }
    turned / (stamp(&poses[poses.len() - 1]) - stamp(&poses[0]))
}

#[test]
fn one_ground_station_viewer_shows_two_vehicles_that_the_bridge_brings_in() {
    use crate::bridge::{bridge, bridge_file, free_port, topics, until_logged};
    let _cores = cores();
    let dir = scratch_dir("viewer_fleet");
    let ground = unique_prefix("viewer_fleet_g");
    // Two vehicles, each a prefix of its own with its bridge, turning at different rates so
    // that the test can tell whose poses it sees; the ground station's bridge takes every
    // vehicle's topics in, its viewer shows every vehicle that appears.
    let out = topics(&[("pose/live", "out", "latest"), ("points", "out", "reliable")]);
    let mut vehicles = Vec::new();
    for (name, yaw) in [("v1", "0.2"), ("v2", "-0.5")] {
        let prefix = unique_prefix(&format!("viewer_fleet_{name}"));
        let port = free_port();
        let config = bridge_file(&dir, name, &prefix, name, &out, &format!("listen = [\"tcp/127.0.0.1:{port}\"]\n"));
        let bus_dir = dir.join(name);
        std::fs::create_dir_all(&bus_dir).expect("dir");
        vehicles.push((name, yaw, port, bridge(&format!("{name} bridge"), &config), bus_config(&bus_dir, &prefix, "")));
    }
    let connect: Vec<String> = vehicles.iter().map(|v| format!("\"tcp/127.0.0.1:{}\"", v.2)).collect();
    let ground_bridge = bridge(
        "ground bridge",
        &bridge_file(
            &dir,
            "ground",
            &ground,
            "ground",
            &topics(&[("pose/live", "in", "latest"), ("points", "in", "reliable")]),
            &format!("listen = []\nconnect = [{}]\n", connect.join(", ")),
        ),
    );
    for v in &vehicles {
        until_logged(&v.3, "link up", 1, Duration::from_secs(20));
    }
    let viewer_config = dir.join("viewer.toml");
    std::fs::write(
        &viewer_config,
        format!(
            "[bus]\nprefix = \"{ground}\"\n[server]\nbind = \"127.0.0.1:0\"\n[vehicles]\nlocal = false\nremote = [\"*\"]\n"
        ),
    )
    .expect("viewer.toml");
    let mut viewer = Proc::spawn("viewer", Command::new(bin("kestrel-viewer")).arg("--config").arg(&viewer_config));
    let port = viewer_port(&viewer);
    let mut publishers = Vec::new();
    for (name, yaw, _, _, bus) in &vehicles {
        let yaw_arg = format!("--yaw-rate={yaw}");
        for args in [
            vec!["pub", "pose/live", "--rate", "200", "-n", "6000", &yaw_arg],
            vec!["pub", "points", "--rate", "10", "-n", "300", "--points", "200"],
        ] {
            let mut c = kestrel(bus);
            c.args(&args).args(["--wait-subscribers", "1"]);
            publishers.push(Proc::spawn(&format!("{name} {}", args[1]), &mut c));
        }
    }
    // The client names the vehicles' channels: they are advertised once the viewer finds
    // the vehicles (within a second of their first samples at the ground station).
    let wanted: Vec<String> =
        ["v1", "v2"].iter().flat_map(|v| ["/pose", "/tf", "/points", "/health"].map(|c| format!("/{v}{c}"))).collect();
    let stop = dir.join("stop");
    let ready = dir.join("ready");
    let seen_path = dir.join("seen.json");
    let c = client(
        "client",
        port,
        &seen_path,
        &[
            "--topics",
            &wanted.join(","),
            "--until-file",
            stop.to_str().expect("utf-8"),
            "--ready-file",
            ready.to_str().expect("utf-8"),
        ],
    );
    until_subscribed(&c, &ready);
    std::thread::sleep(Duration::from_secs(6));
    std::fs::write(&stop, "").expect("stop file");
    let seen = finish(c, &seen_path);
    for p in &mut publishers {
        // Still publishing (6000 poses at 200 Hz, 300 chunks at 10 Hz), or done without error.
        let exited = p.child.try_wait().expect("try_wait");
        assert!(exited.is_none_or(|s| s.success()), "{}: {exited:?}\n{}", p.name, p.stderr());
    }
    drop(publishers);
    viewer.signal(libc::SIGTERM);
    let status = viewer.wait_timeout(Duration::from_secs(20)).expect("the viewer ends on SIGTERM");
    let log = viewer.stderr();
    assert!(status.success(), "viewer: {status}\n{log}");
    drop(ground_bridge);

    // Only the vehicles' channels: the ground station runs no pipeline of its own.
    let advertised: Vec<&str> =
        seen["channels"].as_array().expect("channels").iter().filter_map(|c| c["topic"].as_str()).collect();
    assert!(!advertised.contains(&"/pose"), "{advertised:?}");
    for (name, yaw, ..) in &vehicles {
        for (topic, encoding, schema) in CHANNELS {
            let t = format!("/{name}{topic}");
            let c = seen["channels"].as_array().expect("channels").iter().find(|c| c["topic"] == t.as_str());
            let c = c.unwrap_or_else(|| panic!("{t} not advertised: {advertised:?}"));
            assert_eq!((c["encoding"].as_str(), c["schemaName"].as_str()), (Some(encoding), Some(schema)), "{t}");
        }
        let v = &seen["vehicles"][*name];
        let poses = v["poses"].as_array().expect("poses");
        assert!(poses.len() > 100, "{name}: {} poses in 6 s (pose_hz 50)", poses.len());
        assert!(poses.iter().all(|p| p[8] == "world"), "{name}: a pose not in the world frame");
        let expected: f64 = yaw.parse().expect("yaw");
        let rate = yaw_rate(poses);
        assert!(
            (rate - expected).abs() < 1e-3 * expected.abs(),
            "{name}: /{name}/pose turns at {rate} rad/s, its vehicle at {expected}"
        );
        let tf = v["tf"].as_array().expect("tf");
        let frames: Vec<(&str, &str)> =
            tf.iter().map(|t| (t["parent"].as_str().unwrap_or(""), t["child"].as_str().unwrap_or(""))).collect();
        let (body, lidar) = (format!("{name}/body"), format!("{name}/lidar"));
        assert_eq!(frames, [("world", body.as_str()), (body.as_str(), lidar.as_str())], "{name}: /tf");
        assert!(
            v["points_chunks"].as_u64().unwrap_or(0) > 20,
            "{name}: {} point chunks in 6 s at 10 Hz",
            v["points_chunks"]
        );
        let health = &v["health"];
        assert_eq!(health["vehicle"], *name, "{health}");
        assert!(health["topics"]["pose_live"]["received"].as_u64().unwrap_or(0) > 500, "{name}: {health}");
        assert_eq!(health["topics"]["points"]["missed"].as_u64(), Some(0), "{name}: reliable points lost: {health}");
        let found =
            log.lines().any(|l| l.contains("showing a remote vehicle") && l.contains(&format!("/remote/{name}")));
        assert!(found, "{name}: not said in the viewer's log:\n{log}");
    }
    assert_eq!(seen["errors"].as_array().map(Vec::len), Some(0), "{}", seen["errors"]);
}
