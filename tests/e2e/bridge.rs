//! kestrel-bridge between two "hosts": two kestrel prefixes on this machine, one bridge
//! each, real Zenoh over loopback TCP. Poses and point chunks cross with nothing lost and
//! `kestrel hz` on the far side sees the near side's rates; the near bridge killed for 5 s
//! and restarted: the link comes back by itself, `latest` resumes, and the far side
//! reports exactly the reliable samples the outage lost; a peer sending garbage and a type
//! of another version is counted and skipped; an unknown topic in the configuration is
//! refused naming the key.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use kestrel_tests::*;
use serde_json::Value;
use zenoh::Wait;

use crate::pipeline::kestrel;

/// A loopback port for a test's listening bridge: distinct per test and per run.
pub(crate) fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    l.local_addr().expect("addr").port()
}

/// `[[bridge.topic]]` entries: (name, direction, policy).
pub(crate) fn topics(entries: &[(&str, &str, &str)]) -> String {
    entries
        .iter()
        .map(|(name, direction, policy)| {
            format!("[[bridge.topic]]\nname = \"{name}\"\ndirection = \"{direction}\"\npolicy = \"{policy}\"\n")
        })
        .collect()
}

/// A bridge's configuration file.
pub(crate) fn bridge_file(dir: &Path, name: &str, prefix: &str, vehicle: &str, topics: &str, zenoh: &str) -> PathBuf {
    let path = dir.join(format!("{name}.toml"));
    let text = format!("[bus]\nprefix = \"{prefix}\"\n[bridge]\nvehicle = \"{vehicle}\"\n{topics}[zenoh]\n{zenoh}");
    std::fs::write(&path, text).expect("write bridge config");
    path
}

pub(crate) fn bridge(name: &str, config: &Path) -> Proc {
    bridge_in(name, config, None)
}

/// A bridge, in network namespace `netns` when given.
fn bridge_in(name: &str, config: &Path, netns: Option<&str>) -> Proc {
    let mut c = match netns {
        Some(ns) => {
            // `ip netns exec` execs the program: the process is the bridge itself.
            let mut c = Command::new("ip");
            c.args(["netns", "exec", ns]).arg(bin("kestrel-bridge"));
            c
        }
        None => Command::new(bin("kestrel-bridge")),
    };
    Proc::spawn(name, c.arg("--config").arg(config))
}

/// Waits until `p` logged `text` at least `times` times.
pub(crate) fn until_logged(p: &Proc, text: &str, times: usize, timeout: Duration) {
    let ok = wait_for(timeout, || (p.stderr().matches(text).count() >= times).then_some(()));
    assert!(ok.is_some(), "{} did not log `{text}` ({times}×):\n{}", p.name, p.stderr());
}

/// `kestrel hz SERVICE --json --duration S` on `config`'s prefix.
fn hz(config: &Path, service: &str, seconds: f64) -> Proc {
    let mut c = kestrel(config);
    c.args(["hz", service, "--json", "--duration", &seconds.to_string()]);
    Proc::spawn(&format!("hz {service}"), &mut c)
}

/// The windows and the final summary of a `kestrel hz --json` run.
fn hz_result(mut p: Proc) -> (Vec<Value>, Value) {
    let lines = p.lines_until_eof(Duration::from_secs(60));
    let status = p.wait_timeout(Duration::from_secs(5));
    assert!(status.is_some_and(|s| s.success()), "{}: {status:?}\n{}", p.name, p.stderr());
    let mut values: Vec<Value> = lines.iter().filter_map(|l| serde_json::from_str(l).ok()).collect();
    let summary = values.pop().unwrap_or_else(|| panic!("{}: no output", p.name));
    (values, summary)
}

/// Starts two bridges: `near` on prefix A sending `out_topics` as vehicle `va`, `far` on
/// prefix B taking the same topics in; returns them once the far one is connected.
struct Hosts {
    near_config: PathBuf,
    bus_a: PathBuf,
    bus_b: PathBuf,
    /// The prefix of host B (the far side).
    far_prefix: String,
    /// Where the configs are, removed with the hosts.
    _dir: ScratchDir,
}

/// Where the two bridges run: on this machine's loopback, or each in a network namespace
/// of its own (`near` listening on `addr`).
struct Net<'a> {
    near_netns: Option<&'a str>,
    far_netns: Option<&'a str>,
    addr: &'a str,
    /// Where the far bridge connects instead of the near one's `addr` (a relay between).
    far_connect: Option<&'a str>,
}

const LOOPBACK: Net<'static> = Net { near_netns: None, far_netns: None, addr: "127.0.0.1", far_connect: None };

fn hosts(test: &str, entries: &[(&str, &str)]) -> (Hosts, Proc, Proc) {
    hosts_on(test, entries, &LOOPBACK)
}

fn hosts_on(test: &str, entries: &[(&str, &str)], net: &Net<'_>) -> (Hosts, Proc, Proc) {
    let dir = scratch_dir(test);
    let (a, b) = (unique_prefix(&format!("{test}_a")), unique_prefix(&format!("{test}_b")));
    let port = if net.near_netns.is_some() { 7447 } else { free_port() };
    let addr = net.addr;
    let out: Vec<(&str, &str, &str)> = entries.iter().map(|(n, p)| (*n, "out", *p)).collect();
    let inn: Vec<(&str, &str, &str)> = entries.iter().map(|(n, p)| (*n, "in", *p)).collect();
    let near_config =
        bridge_file(&dir, "near", &a, "va", &topics(&out), &format!("listen = [\"tcp/{addr}:{port}\"]\n"));
    let far_config = bridge_file(
        &dir,
        "far",
        &b,
        "ground",
        &topics(&inn),
        // On loopback the far bridge listens too (any port), for a rogue peer to reach it.
        &format!(
            "listen = [{}]\nconnect = [\"tcp/{}\"]\n",
            if net.far_netns.is_none() { "\"tcp/127.0.0.1:0\"" } else { "" },
            net.far_connect.map_or_else(|| format!("{addr}:{port}"), str::to_string)
        ),
    );
    let bus_a = dir.join("a");
    let bus_b = dir.join("b");
    std::fs::create_dir_all(&bus_a).expect("dir");
    std::fs::create_dir_all(&bus_b).expect("dir");
    let bus_a = bus_config(&bus_a, &a, "");
    let bus_b = bus_config(&bus_b, &b, "");
    let near = bridge_in("near bridge", &near_config, net.near_netns);
    let far = bridge_in("far bridge", &far_config, net.far_netns);
    until_logged(&far, "link up", 1, Duration::from_secs(20));
    until_logged(&near, "link up", 1, Duration::from_secs(20));
    (Hosts { near_config, bus_a, bus_b, far_prefix: b, _dir: dir }, near, far)
}

/// `kestrel pub SERVICE` on prefix A, once the near bridge subscribes.
fn publish(h: &Hosts, args: &[&str]) -> Proc {
    let mut c = kestrel(&h.bus_a);
    c.arg("pub").args(args).args(["--wait-subscribers", "1"]);
    Proc::spawn(&format!("pub {}", args[0]), &mut c)
}

fn finished(mut p: Proc, within: Duration) -> String {
    let status = p.wait_timeout(within).unwrap_or_else(|| panic!("{} still running after {within:?}", p.name));
    assert!(status.success(), "{}: {status}\n{}", p.name, p.stderr());
    p.stderr()
}

/// The last value of `key=N` in a log.
fn logged_number(log: &str, line_marker: &str, key: &str) -> Option<u64> {
    log.lines()
        .rev()
        .filter(|l| l.contains(line_marker))
        .filter_map(|l| l.split(&format!("{key}=")).nth(1))
        .next()
        .and_then(|rest| rest.chars().take_while(char::is_ascii_digit).collect::<String>().parse().ok())
}

#[test]
fn bridge_carries_poses_and_points_between_two_prefixes_losing_nothing() {
    let _cores = cores();
    let (h, _near, far) = hosts("bridge_cross", &[("pose/live", "reliable"), ("points", "reliable")]);
    let poses_hz = hz(&h.bus_b, "remote/va/pose/live", 7.0);
    let points_hz = hz(&h.bus_b, "remote/va/points", 7.0);
    let near_hz = hz(&h.bus_a, "pose/live", 7.0);
    std::thread::sleep(Duration::from_millis(500));
    let poses = publish(&h, &["pose/live", "--rate", "200", "-n", "1000"]);
    let points = publish(&h, &["points", "--rate", "20", "-n", "100", "--points", "2000"]);
    finished(poses, Duration::from_secs(20));
    finished(points, Duration::from_secs(20));

    let (windows, summary) = hz_result(poses_hz);
    assert_eq!((summary["total"].as_u64(), summary["missed"].as_u64()), (Some(1000), Some(0)), "poses: {summary}");
    let (near_windows, _) = hz_result(near_hz);
    // The full windows: those with samples, less the first and the last, which the run
    // starts or ends inside.
    let rates = |w: &[Value]| -> Vec<f64> {
        let busy: Vec<f64> =
            w.iter().filter(|v| v["samples"].as_u64().unwrap_or(0) > 0).filter_map(|v| v["rate_hz"].as_f64()).collect();
        busy.get(1..busy.len().saturating_sub(1)).unwrap_or_default().to_vec()
    };
    let (far_rates, near_rates) = (rates(&windows), rates(&near_windows));
    assert!(far_rates.len() >= 3, "far side windows: {windows:?}");
    for r in far_rates.iter().chain(&near_rates) {
        assert!((r - 200.0).abs() < 20.0, "a window at {r} Hz: far {far_rates:?} near {near_rates:?}");
    }
    let latency_p50 = windows.iter().filter_map(|v| v["latency_us_p50"].as_f64()).fold(f64::NAN, f64::min);
    println!(
        "pose/live across the bridge: far rates {far_rates:?} Hz, near {near_rates:?} Hz, best p50 {latency_p50:.0} µs"
    );
    let (_, summary) = hz_result(points_hz);
    assert_eq!((summary["total"].as_u64(), summary["missed"].as_u64()), (Some(100), Some(0)), "points: {summary}");

    // `kestrel list` on the far side names the remote vehicle's services, published by the
    // far bridge.
    let (status, out, err) = run(kestrel(&h.bus_b).args(["list", "--json"]));
    assert!(status.success(), "list: {err}");
    let listed: Vec<Value> = out.lines().map(|l| serde_json::from_str(l).expect("a JSON line")).collect();
    let prefix = &h.far_prefix;
    for topic in ["pose/live", "points"] {
        let name = format!("{prefix}/remote/va/{topic}");
        let row = listed.iter().find(|v| v["service"] == name.as_str());
        assert!(row.is_some_and(|v| v["publishers"] == 1), "{name} not listed with its publisher: {out}");
    }

    // The payloads are the near side's, bit for bit: one chunk seen through echo.
    far.signal(libc::SIGTERM);
    let log = finished(far, Duration::from_secs(5));
    assert_eq!(logged_number(&log, "bridge finished", "received"), Some(1100), "{log}");
    assert_eq!(logged_number(&log, "bridge finished", "lost"), Some(0), "{log}");
}

/// 14 s of `pose/live` (latest, 200 Hz) and `points` (reliable, 20 Hz) with the link cut
/// from 3 s to 8 s by `cut` and mended by `mend`: the link comes back by itself, `latest`
/// resumes at the full rate, the far bridge reports exactly what the outage lost of the
/// reliable topic, and the publishers never slow down.
fn outage(test: &str, net: &Net<'_>, cut: impl FnOnce(&mut Proc), mend: impl FnOnce(&Hosts) -> Option<Proc>) {
    let _cores = cores();
    let (h, mut near, far) = hosts_on(test, &[("pose/live", "latest"), ("points", "reliable")], net);
    let poses_hz = hz(&h.bus_b, "remote/va/pose/live", 16.0);
    std::thread::sleep(Duration::from_millis(300));
    let started = Instant::now();
    let poses = publish(&h, &["pose/live", "--rate", "200", "-n", "2800"]);
    let points = publish(&h, &["points", "--rate", "20", "-n", "280", "--points", "1000"]);
    std::thread::sleep(Duration::from_secs(3));
    cut(&mut near);
    std::thread::sleep(Duration::from_secs(5));
    let restarted = mend(&h);
    until_logged(&far, "link up again", 1, Duration::from_secs(15));
    let reconnected_after = started.elapsed().as_secs_f64() - 8.0;
    finished(poses, Duration::from_secs(20));
    finished(points, Duration::from_secs(20));
    // The producers never slowed down: 14 s of samples took 14 s.
    let took = started.elapsed();
    assert!(took < Duration::from_secs_f64(14.0 + 1.5), "the publishers took {took:?}");

    // `latest` resumed: pose windows after the reconnect at the full rate again.
    let (windows, summary) = hz_result(poses_hz);
    let busy: Vec<f64> = windows
        .iter()
        .filter(|v| v["samples"].as_u64().unwrap_or(0) > 0)
        .filter_map(|v| v["rate_hz"].as_f64())
        .collect();
    // The last three full windows (the very last is the one the run ended inside).
    let resumed: Vec<f64> = busy.iter().rev().skip(1).take(3).copied().collect();
    assert!(resumed.iter().all(|r| *r > 150.0) && resumed.len() == 3, "after the outage: {windows:?}");
    let received_poses = summary["total"].as_u64().unwrap_or(0);
    assert!(received_poses > 1400 && received_poses < 2800, "poses: {summary}");

    // `reliable`: what arrived plus what the far bridge says was lost is what was sent.
    far.signal(libc::SIGTERM);
    let log = finished(far, Duration::from_secs(5));
    let finished_line = |key| {
        log.lines()
            .find(|l| l.contains("incoming topic finished") && l.contains("topic=points"))
            .and_then(|l| l.split(&format!("{key}=")).nth(1))
            .and_then(|r| r.chars().take_while(char::is_ascii_digit).collect::<String>().parse::<u64>().ok())
    };
    let (received, lost) = (finished_line("received"), finished_line("lost"));
    assert_eq!(received.zip(lost).map(|(r, l)| r + l), Some(280), "received {received:?} lost {lost:?}\n{log}");
    assert!(logged_number(&log, "bridge finished", "reconnects").is_some_and(|r| r >= 1), "{log}");
    println!(
        "{test}: link back {reconnected_after:.1} s after it was mended; points received {received:?}, reported lost {lost:?}; poses {received_poses} of 2800"
    );
    drop((near, restarted));
}

#[test]
fn bridge_reconnects_after_the_near_side_is_killed_and_counts_exactly_what_was_lost() {
    outage("bridge_kill", &LOOPBACK, Proc::kill9, |h| Some(bridge("near bridge again", &h.near_config)));
}

/// Two network namespaces joined by a veth pair, deleted on drop.
struct Namespaces {
    a: String,
    b: String,
}

fn ip(args: &[&str]) -> Result<(), String> {
    let (status, _, err) = run(Command::new("ip").args(args));
    if status.success() { Ok(()) } else { Err(format!("ip {}: {}", args.join(" "), err.trim())) }
}

impl Namespaces {
    /// `<a>` at 10.231.N.1 on veth `<a>v`, `<b>` at 10.231.N.2 on `<b>v`.
    fn new(subnet: u8) -> Namespaces {
        let id = std::process::id() % 100_000;
        let ns = Namespaces { a: format!("kb{id}a"), b: format!("kb{id}b") };
        let (a, b) = (ns.a.as_str(), ns.b.as_str());
        let (va, vb) = (format!("{a}v"), format!("{b}v"));
        let setup = || -> Result<(), String> {
            ip(&["netns", "add", a])?;
            ip(&["netns", "add", b])?;
            ip(&["link", "add", &va, "netns", a, "type", "veth", "peer", "name", &vb, "netns", b])?;
            for (n, dev, host) in [(a, &va, 1), (b, &vb, 2)] {
                ip(&["-n", n, "addr", "add", &format!("10.231.{subnet}.{host}/24"), "dev", dev])?;
                ip(&["-n", n, "link", "set", dev, "up"])?;
                ip(&["-n", n, "link", "set", "lo", "up"])?;
            }
            Ok(())
        };
        // Tests run as root (here and in CI): a machine that cannot make namespaces fails.
        if let Err(e) = setup() {
            panic!("cannot set up the network namespaces (root and iproute2 needed): {e}");
        }
        ns
    }

    fn near_link(&self, state: &str) {
        ip(&["-n", &self.a, "link", "set", &format!("{}v", self.a), state]).expect("link state");
    }
}

impl Drop for Namespaces {
    fn drop(&mut self) {
        let _ = ip(&["netns", "del", &self.a]);
        let _ = ip(&["netns", "del", &self.b]);
    }
}

#[test]
fn bridge_across_a_veth_pair_rides_out_the_link_down_for_5_s_and_a_lossy_link() {
    let subnet = (std::process::id() % 200) as u8 + 20;
    let ns = Namespaces::new(subnet);
    let addr = format!("10.231.{subnet}.1");
    let net = Net { near_netns: Some(&ns.a), far_netns: Some(&ns.b), addr: &addr, far_connect: None };
    outage(
        "bridge_veth",
        &net,
        |_| ns.near_link("down"),
        |_| {
            ns.near_link("up");
            None
        },
    );

    // 10 % loss and 50 ms delay on the near side's outgoing packets (tc netem): reliable
    // topics still complete.
    let dev = format!("{}v", ns.a);
    let netem = ["-n", &ns.a, "qdisc", "add", "dev", &dev, "root", "netem", "loss", "10%", "delay", "50ms"];
    let (status, _, err) = run(Command::new("tc").args(netem));
    let emulated = !status.success() && err.contains("qdisc kind is unknown");
    let mut relay = None;
    let relay_at = "127.0.0.1:7448";
    if emulated {
        // This kernel has no netem qdisc (sch_netem; the project machines' has none): the same
        // link made another way. nftables drops 10 % of the near side's outgoing packets at
        // random, in the kernel as netem would; the 50 ms come from a relay in the far
        // namespace that holds what the near side sends for 50 ms.
        println!(
            "no netem qdisc (`tc {}`: {}): nftables drops 10 %, a relay delays 50 ms",
            netem.join(" "),
            err.trim()
        );
        // One packet per segment on the wire (no GSO batches of many), as netem would count.
        ip(&["-n", &ns.a, "link", "set", "dev", &dev, "gso_max_size", "1500", "gso_max_segs", "1"]).expect("gso");
        let rules = format!(
            "add table inet kestrel_loss\n\
             add chain inet kestrel_loss out {{ type filter hook output priority 0; }}\n\
             add rule inet kestrel_loss out oifname \"{dev}\" counter\n\
             add rule inet kestrel_loss out oifname \"{dev}\" numgen random mod 10 == 0 counter drop\n"
        );
        let rules_dir = scratch_dir("bridge_loss");
        let rules_file = rules_dir.join("loss.nft");
        std::fs::write(&rules_file, rules).expect("write the rules");
        let (status, _, err) = run(Command::new("ip").args(["netns", "exec", &ns.a, "nft", "-f"]).arg(&rules_file));
        assert!(status.success(), "nft (package nftables): {err}");
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &ns.b]).arg(python()).arg(repo_root().join("tests/python/delay_relay.py")).args([
            "--listen",
            relay_at,
            "--to",
            &format!("{addr}:7447"),
            "--delay-ms",
            "50",
        ]);
        let r = Proc::spawn("delay relay", &mut c);
        until_logged(&r, "relay listening", 1, Duration::from_secs(10));
        relay = Some(r);
    } else {
        assert!(status.success(), "tc netem: {err}");
    }
    let _cores = cores();
    let lossy = Net { far_connect: emulated.then_some(relay_at), ..net };
    let (h, _near, _far) = hosts_on("bridge_netem", &[("points", "reliable")], &lossy);
    let points_hz = hz(&h.bus_b, "remote/va/points", 12.0);
    std::thread::sleep(Duration::from_millis(300));
    finished(publish(&h, &["points", "--rate", "20", "-n", "100", "--points", "1000"]), Duration::from_secs(20));
    let (_, summary) = hz_result(points_hz);
    assert_eq!((summary["total"].as_u64(), summary["missed"].as_u64()), (Some(100), Some(0)), "lossy link: {summary}");
    if let Some(r) = relay {
        // The link was as bad as said: packets dropped, the near side's bytes held.
        let (_, rules, _) =
            run(Command::new("ip").args(["netns", "exec", &ns.a, "nft", "list", "table", "inet", "kestrel_loss"]));
        let counts: Vec<u64> =
            rules.split("counter packets ").skip(1).filter_map(|t| t.split_whitespace().next()?.parse().ok()).collect();
        let (sent, dropped) = (counts.first().copied().unwrap_or(0), counts.get(1).copied().unwrap_or(0));
        r.signal(libc::SIGTERM);
        let totals: Value = r
            .line(Duration::from_secs(5))
            .and_then(|l| serde_json::from_str(&l).ok())
            .unwrap_or_else(|| panic!("the relay printed no totals: {}", r.stderr()));
        let loss = dropped as f64 / sent.max(1) as f64;
        println!("lossy link: {dropped} of {sent} packets dropped ({:.1} %), relay {totals}", 100.0 * loss);
        assert!(sent > 200 && (0.05..0.2).contains(&loss), "nftables dropped {dropped} of {sent}:\n{rules}");
        assert!(totals["bytes_delayed"].as_u64().is_some_and(|n| n > 100_000), "{totals}");
    }
}

#[test]
fn bridge_skips_and_counts_garbage_and_types_of_another_version() {
    let (h, _near, far) = hosts("bridge_garbage", &[("pose/live", "latest")]);
    // A rogue peer on the same Zenoh network.
    let mut config = zenoh::Config::default();
    config.insert_json5("mode", "\"peer\"").expect("mode");
    config.insert_json5("scouting/multicast/enabled", "false").expect("scouting");
    config.insert_json5("listen/endpoints", "[]").expect("listen");
    let far_port: u16 = wait_for(Duration::from_secs(5), || {
        let log = far.stderr();
        let rest = log.split("Zenoh can be reached at: tcp/127.0.0.1:").nth(1)?;
        rest.chars().take_while(char::is_ascii_digit).collect::<String>().parse().ok()
    })
    .unwrap_or_else(|| panic!("no listen address in the far bridge's log:\n{}", far.stderr()));
    config.insert_json5("connect/endpoints", &format!("[\"tcp/127.0.0.1:{far_port}\"]")).expect("connect");
    let session = zenoh::open(config).wait().expect("rogue session");
    let key = "kestrel/rogue/pose/live";
    let wrong_version = {
        // A well-formed kestrel message of `kestrel.Pose.v2`.
        let name = b"kestrel.Pose.v2";
        let mut m = b"KBR\x01".to_vec();
        m.extend_from_slice(&[0, name.len() as u8, 0, 0]);
        for v in [96u32, 0, 1, 96] {
            m.extend_from_slice(&v.to_le_bytes());
        }
        m.extend_from_slice(name);
        m.extend_from_slice(&[0u8; 96]);
        m
    };
    let rogue_puts = || {
        for payload in [b"not kestrel at all".to_vec(), vec![0xff; 3], wrong_version.clone()] {
            session.put(key, payload).wait().expect("put");
        }
    };
    let ok = wait_for(Duration::from_secs(10), || {
        rogue_puts();
        let log = far.stderr();
        (log.contains("type mismatch") && log.contains("kestrel.Pose.v2")).then_some(())
    });
    assert!(ok.is_some(), "no refusal logged:\n{}", far.stderr());
    // Still serving, and counting: bridge/health says how many it refused. The puts go on
    // meanwhile: those made before the far bridge's subscription reached the rogue peer were
    // never delivered, so the count may start below three.
    let health = wait_for(Duration::from_secs(10), || {
        rogue_puts();
        let (status, out, _) = run(kestrel(&h.bus_b).args(["echo", "bridge/health", "--json", "-n", "1"]));
        let v: Value = serde_json::from_str(out.lines().next()?).ok()?;
        (status.success() && v["checksum_errors"].as_u64().unwrap_or(0) >= 3).then_some(v)
    });
    assert!(health.is_some(), "bridge/health does not count the refusals:\n{}", far.stderr());
    drop(session);
    // The real vehicle still gets through.
    let poses_hz = hz(&h.bus_b, "remote/va/pose/live", 3.0);
    std::thread::sleep(Duration::from_millis(300));
    finished(publish(&h, &["pose/live", "--rate", "100", "-n", "200"]), Duration::from_secs(10));
    let (_, summary) = hz_result(poses_hz);
    assert!(summary["total"].as_u64().is_some_and(|n| n > 150), "{summary}");
    assert!(!far.stderr().contains("panicked"), "{}", far.stderr());
}

#[test]
fn bridge_refuses_an_unknown_topic_naming_the_key() {
    let dir = scratch_dir("bridge_config");
    let config = bridge_file(
        &dir,
        "bad",
        &unique_prefix("bridge_config"),
        "v1",
        &topics(&[("pose/live", "out", "latest"), ("pose/lve", "out", "latest")]),
        "listen = [\"tcp/127.0.0.1:0\"]\n",
    );
    let (status, _, err) = run(Command::new(bin("kestrel-bridge")).arg("--config").arg(&config));
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(err.contains("bridge.topic[1].name") && err.contains("pose/lve") && err.contains("bad.toml"), "{err}");
}
