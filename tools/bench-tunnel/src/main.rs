//! One hop through iceoryx2's own Zenoh tunnel (`iceoryx2-tunnel` + `iceoryx2-tunnel-zenoh`
//! 0.8.1, the newest on crates.io) on one machine, with the phases of `tools/bench-bridge`.
//!
//! Two "hosts" are two iceoryx2 domains: each has its own config prefix and root path, so
//! their shared memory and service directories cannot meet. Each domain has its own tunnel
//! process; the two tunnels are joined by Zenoh over loopback TCP (explicit listen/connect
//! endpoints on 127.0.0.1, multicast scouting off). A publisher process in domain A stamps
//! each sample with CLOCK_MONOTONIC; a subscriber process in domain B takes the time of its
//! receive, so the latency is the whole hop: iceoryx2 → tunnel A → Zenoh/TCP → tunnel B →
//! iceoryx2.
//!
//! Subcommands (the last three are the processes `run` starts):
//!   run [--seconds N] [--mode both|defaults|tuned|poll-only|tuned-drop]
//!   tunnel --domain D --listen EP | --connect EP [--poll-us U] [--discover-us U] [--block]
//!   pub --domain D --service S --size B --rate HZ --count N [--buffer K]
//!   sub --domain D --service S --size B [--buffer K]

use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use iceoryx2_tunnel::Tunnel;
use iceoryx2_tunnel_zenoh::ZenohBackend;

const MAGIC: u32 = 0x4b54_4231; // "KTB1"
const FLAG_WARMUP: u32 = 1;
const HEADER: usize = 24; // magic u32, flags u32, seq u64, stamp_ns u64

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

fn main() {
    set_log_level_from_env_or(LogLevel::Warn);
    let args: Vec<String> = std::env::args().skip(1).collect();
    let r = match args.first().map(String::as_str) {
        Some("run") => run(&args[1..]),
        Some("tunnel") => tunnel(&args[1..]),
        Some("pub") => publisher(&args[1..]),
        Some("sub") => subscriber(&args[1..]),
        _ => {
            eprintln!("usage: bench-tunnel run [--seconds N] [--mode defaults|tuned|both]");
            std::process::exit(2)
        }
    };
    if let Err(e) = r {
        eprintln!("bench-tunnel: {e}");
        std::process::exit(1);
    }
}

fn opt<'a>(args: &'a [String], name: &str) -> Option<&'a str> {
    args.iter().position(|a| a == name).and_then(|i| args.get(i + 1)).map(String::as_str)
}

fn opt_num<T: std::str::FromStr>(args: &[String], name: &str, default: T) -> Result<T> {
    match opt(args, name) {
        Some(v) => v.parse().map_err(|_| format!("{name}: not a number: {v}").into()),
        None => Ok(default),
    }
}

fn flag(args: &[String], name: &str) -> bool {
    args.iter().any(|a| a == name)
}

fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// The iceoryx2 config of one "host": domain `D` lives under `D/` with the file prefix
/// `bt<hash of D>_`, so two domains never open each other's files or shared memory.
fn iox_config(domain: &str) -> Result<iceoryx2::config::Config> {
    let mut c = iceoryx2::config::Config::default();
    let hash = domain.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3));
    c.global.prefix = FileName::new(format!("bt{:08x}_", hash as u32).as_bytes())?;
    let root = if domain.ends_with('/') { domain.to_string() } else { format!("{domain}/") };
    c.global.set_root_path(&Path::new(root.as_bytes())?);
    Ok(c)
}

/// Service settings. `buffer == 0`: iceoryx2 0.8.1's defaults (subscriber buffer 2,
/// 8 subscribers, history 0).
fn open_service(
    node: &Node<ipc::Service>,
    name: &str,
    buffer: usize,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, [u8], ()>> {
    let name = ServiceName::new(name)?;
    let mut b = node.service_builder(&name).publish_subscribe::<[u8]>();
    if buffer > 0 {
        b = b.subscriber_max_buffer_size(buffer).max_subscribers(4);
    }
    Ok(b.open_or_create()?)
}

// ---------------------------------------------------------------------------------------
// tunnel: one iceoryx2 domain's tunnel process
// ---------------------------------------------------------------------------------------

/// The loop of `iox2 tunnel zenoh` 0.8.1 (its default is one `discover()` and one
/// `propagate()` every 100 ms on a WaitSet interval); `--poll-us` sets the interval,
/// `--discover-us` lets discovery run less often than propagation.
fn tunnel(args: &[String]) -> Result<()> {
    let domain = opt(args, "--domain").ok_or("--domain")?;
    let poll = Duration::from_micros(opt_num(args, "--poll-us", 100_000u64)?);
    let discover_every = Duration::from_micros(opt_num(args, "--discover-us", 0u64)?);
    let iox = iox_config(domain)?;

    let mut z = zenoh::Config::default();
    let set =
        |z: &mut zenoh::Config, k: &str, v: &str| z.insert_json5(k, v).map_err(|e| format!("zenoh config {k}: {e}"));
    set(&mut z, "mode", r#""peer""#)?;
    set(&mut z, "scouting/multicast/enabled", "false")?;
    match (opt(args, "--listen"), opt(args, "--connect")) {
        (Some(l), _) => {
            set(&mut z, "listen/endpoints", &format!(r#"["{l}"]"#))?;
            set(&mut z, "connect/endpoints", "[]")?;
        }
        (None, Some(c)) => {
            set(&mut z, "listen/endpoints", "[]")?;
            set(&mut z, "connect/endpoints", &format!(r#"["{c}"]"#))?;
        }
        _ => return Err("--listen or --connect".into()),
    }
    if flag(args, "--block") {
        // The tunnel's Zenoh publishers put with the default CongestionControl::Drop; the
        // far tunnel's subscriber is a FifoChannel of 10 that blocks Zenoh's receive side
        // when full, so a burst bigger than 10 between two polls is dropped at the sender.
        // With block, the sending tunnel waits instead (Zenoh's own QoS override by key).
        set(&mut z, "qos/publication", r#"[{ key_exprs: ["iox2/**"], config: { congestion_control: "block" } }]"#)?;
    }

    let mut tunnel =
        Tunnel::<ipc::Service, ZenohBackend<ipc::Service>>::create(&iceoryx2_tunnel::Config::default(), &iox, &z)
            .map_err(|e| format!("tunnel: {e}"))?;

    let waitset = WaitSetBuilder::new().create::<ipc::Service>()?;
    let guard = waitset.attach_interval(poll)?;
    let tick = WaitSetAttachmentId::from_guard(&guard);
    let mut last_discovery: Option<Instant> = None;
    println!("tunnel up");
    std::io::stdout().flush()?;
    waitset.wait_and_process(|id| {
        if id == tick {
            if last_discovery.is_none_or(|t| t.elapsed() >= discover_every) {
                if let Err(e) = tunnel.discover() {
                    eprintln!("tunnel: discover: {e}");
                }
                last_discovery = Some(Instant::now());
            }
            if let Err(e) = tunnel.propagate() {
                eprintln!("tunnel: propagate: {e}");
            }
        }
        CallbackProgression::Continue
    })?;
    Ok(())
}

// ---------------------------------------------------------------------------------------
// pub / sub
// ---------------------------------------------------------------------------------------

fn stdin_lines() -> mpsc::Receiver<String> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::stdin().lock().lines() {
            let Ok(line) = line else { break };
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

/// Publishes warm-up samples at 20 Hz until "go" on stdin, then `--count` samples at
/// `--rate` on an absolute schedule, prints "done SENT", and exits at "exit" on stdin (the
/// publisher stays until then so that the tunnel can still take its last samples).
fn publisher(args: &[String]) -> Result<()> {
    let domain = opt(args, "--domain").ok_or("--domain")?;
    let service = opt(args, "--service").ok_or("--service")?;
    let size: usize = opt_num(args, "--size", 120)?;
    let rate: f64 = opt_num(args, "--rate", 1000.0)?;
    let count: u64 = opt_num(args, "--count", 1000)?;
    let buffer: usize = opt_num(args, "--buffer", 0)?;
    let node = NodeBuilder::new().config(&iox_config(domain)?).create::<ipc::Service>()?;
    let service = open_service(&node, service, buffer)?;
    let publisher = service.publisher_builder().initial_max_slice_len(size).create()?;
    let send = |flags: u32, seq: u64| -> Result<()> {
        let sample = publisher.loan_slice_uninit(size)?;
        let stamp = monotonic_ns();
        let sample = sample.write_from_fn(|i| match i {
            0..4 => MAGIC.to_le_bytes()[i],
            4..8 => flags.to_le_bytes()[i - 4],
            8..16 => seq.to_le_bytes()[i - 8],
            16..24 => stamp.to_le_bytes()[i - 16],
            _ => (i as u8).wrapping_mul(31),
        });
        sample.send()?;
        Ok(())
    };
    let lines = stdin_lines();
    let mut seq = 0;
    loop {
        send(FLAG_WARMUP, seq)?;
        seq += 1;
        match lines.recv_timeout(Duration::from_millis(50)) {
            Ok(l) if l == "go" => break,
            Ok(_) | Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => return Ok(()),
        }
    }
    let period = Duration::from_secs_f64(1.0 / rate);
    let start = Instant::now();
    for i in 0..count {
        let due = start + period * i as u32;
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
        send(0, i)?;
    }
    println!("done {count}");
    std::io::stdout().flush()?;
    while let Ok(l) = lines.recv() {
        if l == "exit" {
            break;
        }
    }
    Ok(())
}

/// Polls its subscriber (every 100 µs when empty: the 0.8.1 tunnel publishes without an
/// event, so there is nothing to wait on), prints "ready" at the first warm-up sample and,
/// at "stop" on stdin, "result RECEIVED UNIQUE P50_US P99_US MAX_US" over the measured ones.
fn subscriber(args: &[String]) -> Result<()> {
    let domain = opt(args, "--domain").ok_or("--domain")?;
    let service = opt(args, "--service").ok_or("--service")?;
    let buffer: usize = opt_num(args, "--buffer", 0)?;
    let node = NodeBuilder::new().config(&iox_config(domain)?).create::<ipc::Service>()?;
    let service = open_service(&node, service, buffer)?;
    let subscriber = service.subscriber_builder().create()?;
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        let lines = stdin_lines();
        std::thread::spawn(move || {
            while let Ok(l) = lines.recv() {
                if l == "stop" {
                    break;
                }
            }
            stop.store(true, Ordering::Relaxed);
        });
    }
    let mut ready = false;
    let mut latencies_ns: Vec<u64> = Vec::with_capacity(1 << 16);
    let mut seen: Vec<bool> = Vec::new();
    let mut received = 0u64;
    while !stop.load(Ordering::Relaxed) {
        let mut any = false;
        while let Some(sample) = subscriber.receive()? {
            let now = monotonic_ns();
            any = true;
            let p = sample.payload();
            if p.len() < HEADER || u32::from_le_bytes(p[0..4].try_into()?) != MAGIC {
                continue;
            }
            let flags = u32::from_le_bytes(p[4..8].try_into()?);
            let seq = u64::from_le_bytes(p[8..16].try_into()?) as usize;
            let stamp = u64::from_le_bytes(p[16..24].try_into()?);
            if flags & FLAG_WARMUP != 0 {
                if !ready {
                    ready = true;
                    println!("ready");
                    std::io::stdout().flush()?;
                }
                continue;
            }
            received += 1;
            if seen.len() <= seq {
                seen.resize(seq + 1, false);
            }
            seen[seq] = true;
            latencies_ns.push(now.saturating_sub(stamp));
        }
        if !any {
            std::thread::sleep(Duration::from_micros(100));
        }
    }
    latencies_ns.sort_unstable();
    let pct = |p: f64| -> f64 {
        if latencies_ns.is_empty() {
            return f64::NAN;
        }
        latencies_ns[((latencies_ns.len() - 1) as f64 * p).round() as usize] as f64 / 1000.0
    };
    let unique = seen.iter().filter(|s| **s).count();
    println!("result {received} {unique} {:.1} {:.1} {:.1}", pct(0.5), pct(0.99), pct(1.0));
    std::io::stdout().flush()?;
    Ok(())
}

// ---------------------------------------------------------------------------------------
// run: the benchmark
// ---------------------------------------------------------------------------------------

struct Proc {
    child: Child,
    stdin: Option<ChildStdin>,
    lines: mpsc::Receiver<String>,
}

impl Proc {
    fn spawn(args: &[String]) -> Result<Proc> {
        let mut child =
            Command::new(std::env::current_exe()?).args(args).stdin(Stdio::piped()).stdout(Stdio::piped()).spawn()?;
        let stdin = child.stdin.take();
        let stdout: ChildStdout = child.stdout.take().ok_or("no stdout")?;
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Ok(Proc { child, stdin, lines })
    }

    fn say(&mut self, line: &str) -> Result<()> {
        let stdin = self.stdin.as_mut().ok_or("stdin closed")?;
        writeln!(stdin, "{line}")?;
        stdin.flush()?;
        Ok(())
    }

    /// The first line starting with `prefix` within `timeout`.
    fn expect(&self, prefix: &str, timeout: Duration) -> Option<String> {
        let end = Instant::now() + timeout;
        loop {
            let left = end.checked_duration_since(Instant::now())?;
            match self.lines.recv_timeout(left) {
                Ok(l) if l.starts_with(prefix) => return Some(l),
                Ok(_) => {}
                Err(_) => return None,
            }
        }
    }

    fn pid(&self) -> i32 {
        self.child.id() as i32
    }

    /// SIGTERM (iceoryx2's WaitSet ends its loop and the tunnel cleans up), then wait.
    fn stop(mut self) {
        unsafe { libc::kill(self.pid(), libc::SIGTERM) };
        let end = Instant::now() + Duration::from_secs(5);
        while Instant::now() < end {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn cpu_ticks(pid: i32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    // Fields after the command name (which is in parentheses and may hold spaces).
    let rest = stat.rsplit_once(')').map(|(_, r)| r).unwrap_or("");
    let f: Vec<&str> = rest.split_whitespace().collect();
    // rest[0] is field 3 (state); utime is field 14, stime 15.
    let get = |n: usize| f.get(n - 3).and_then(|v| v.parse::<f64>().ok()).unwrap_or(f64::NAN);
    get(14) + get(15)
}

struct Mode {
    name: &'static str,
    tunnel: Vec<String>,
    buffer: usize,
    describe: &'static str,
}

fn free_port() -> Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port())
}

fn strings(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

fn run(args: &[String]) -> Result<()> {
    let seconds: u64 = opt_num(args, "--seconds", 10)?;
    let which = opt(args, "--mode").unwrap_or("both");
    let modes = [
        Mode {
            name: "defaults",
            tunnel: vec![],
            buffer: 0,
            describe: "the loop of `iox2 tunnel zenoh` (discover + propagate every 100 ms), \
                       iceoryx2 0.8.1 service defaults (subscriber buffer 2), Zenoh defaults",
        },
        Mode {
            name: "tuned",
            tunnel: strings(&["--poll-us", "1000", "--discover-us", "100000", "--block"]),
            buffer: 256,
            describe: "propagate every 1 ms (discover every 100 ms), service subscriber buffer 256, \
                       Zenoh congestion control block on iox2/**",
        },
        // Not run by `both`: one knob at a time, to see which one the loss is down to.
        Mode {
            name: "poll-only",
            tunnel: strings(&["--poll-us", "1000", "--discover-us", "100000"]),
            buffer: 0,
            describe: "propagate every 1 ms (discover every 100 ms), everything else at its defaults",
        },
        Mode {
            name: "tuned-drop",
            tunnel: strings(&["--poll-us", "1000", "--discover-us", "100000"]),
            buffer: 256,
            describe: "propagate every 1 ms (discover every 100 ms), service subscriber buffer 256, \
                       Zenoh congestion control at its default (drop)",
        },
    ];
    if which != "both" && !modes.iter().any(|m| m.name == which) {
        return Err(format!("--mode: both, defaults, tuned, poll-only or tuned-drop, not {which}").into());
    }
    let clk_tck = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0);
    let base = format!("/tmp/bench_tunnel_{}", std::process::id());
    for mode in
        modes
            .iter()
            .filter(|m| if which == "both" { m.name == "defaults" || m.name == "tuned" } else { which == m.name })
    {
        println!();
        println!("{}: {}", mode.name, mode.describe);
        let (da, db) = (format!("{base}/{}_a", mode.name), format!("{base}/{}_b", mode.name));
        std::fs::create_dir_all(&da)?;
        std::fs::create_dir_all(&db)?;
        let ep = format!("tcp/127.0.0.1:{}", free_port()?);
        let mut near_args = strings(&["tunnel", "--domain", &da, "--listen", &ep]);
        near_args.extend(mode.tunnel.iter().cloned());
        let mut far_args = strings(&["tunnel", "--domain", &db, "--connect", &ep]);
        far_args.extend(mode.tunnel.iter().cloned());
        let near = Proc::spawn(&near_args)?;
        near.expect("tunnel up", Duration::from_secs(10)).ok_or("the near tunnel did not start")?;
        let far = Proc::spawn(&far_args)?;
        far.expect("tunnel up", Duration::from_secs(10)).ok_or("the far tunnel did not start")?;
        let phases: [(&str, &str, f64, usize); 3] = [
            ("pose", "bench/pose", 1000.0, 120),
            ("points", "bench/points", 50.0, 64_000),
            ("flood", "bench/points", 500.0, 64_000),
        ];
        for (label, service, rate, size) in phases {
            let n = (seconds as f64 * rate) as u64;
            let buffer = mode.buffer.to_string();
            let size_s = size.to_string();
            let mut sub = Proc::spawn(&strings(&[
                "sub",
                "--domain",
                &db,
                "--service",
                service,
                "--size",
                &size_s,
                "--buffer",
                &buffer,
            ]))?;
            std::thread::sleep(Duration::from_millis(200));
            let mut publ = Proc::spawn(&strings(&[
                "pub",
                "--domain",
                &da,
                "--service",
                service,
                "--size",
                &size_s,
                "--rate",
                &rate.to_string(),
                "--count",
                &n.to_string(),
                "--buffer",
                &buffer,
            ]))?;
            if sub.expect("ready", Duration::from_secs(30)).is_none() {
                println!("{label:7} no warm-up sample crossed the tunnel in 30 s");
                let _ = publ.say("go");
                let _ = publ.say("exit");
                publ.stop();
                sub.stop();
                continue;
            }
            std::thread::sleep(Duration::from_millis(500));
            let (c0, f0, t0) = (cpu_ticks(near.pid()), cpu_ticks(far.pid()), Instant::now());
            publ.say("go")?;
            let done = publ.expect("done", Duration::from_secs(seconds * 3 + 30));
            let (c1, f1, wall) = (cpu_ticks(near.pid()), cpu_ticks(far.pid()), t0.elapsed().as_secs_f64());
            if done.is_none() {
                println!("{label:7} the publisher did not finish");
            }
            // Let the tunnels take what is still in their buffers (two polls and a second).
            std::thread::sleep(Duration::from_millis(1000) + 2 * Duration::from_micros(poll_us(mode)));
            sub.say("stop")?;
            let result = sub.expect("result", Duration::from_secs(10)).unwrap_or_default();
            let _ = publ.say("exit");
            let _ = publ.child.wait();
            let _ = sub.child.wait();
            let f: Vec<f64> = result.split_whitespace().skip(1).filter_map(|v| v.parse().ok()).collect();
            if f.len() < 5 {
                println!("{label:7} no result from the subscriber");
                continue;
            }
            let (got, unique, p50, p99) = (f[0], f[1], f[2], f[3]);
            println!(
                "{label:7} {:6}/{n} received, {} missed  p50 {:7.3} ms  p99 {:7.3} ms  {:7.1} msg/s  {:6.2} MB/s payload  \
                 tunnels CPU near {:4.1}% far {:4.1}% of a core",
                got as u64,
                n.saturating_sub(unique as u64),
                p50 / 1000.0,
                p99 / 1000.0,
                got / wall,
                got * size as f64 / wall / 1e6,
                100.0 * (c1 - c0) / clk_tck / wall,
                100.0 * (f1 - f0) / clk_tck / wall,
            );
        }
        near.stop();
        far.stop();
        cleanup(&[&da, &db]);
    }
    let _ = std::fs::remove_dir_all(&base);
    println!("({cores} cores; iceoryx2 0.8.1, iceoryx2-tunnel-zenoh 0.8.1, zenoh {})", zenoh_version());
    Ok(())
}

fn poll_us(mode: &Mode) -> u64 {
    mode.tunnel
        .iter()
        .position(|a| a == "--poll-us")
        .and_then(|i| mode.tunnel.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(100_000)
}

/// Shared memory the processes left behind (they end cleanly, but a killed one does not).
fn cleanup(domains: &[&str]) {
    for d in domains {
        if let Ok(c) = iox_config(d) {
            let prefix = c.global.prefix.to_string();
            if let Ok(entries) = std::fs::read_dir("/dev/shm") {
                for e in entries.flatten() {
                    if e.file_name().to_string_lossy().starts_with(&prefix) {
                        let _ = std::fs::remove_file(e.path());
                    }
                }
            }
        }
        let _ = std::fs::remove_dir_all(d);
    }
}

/// The version of `zenoh` this binary was built with, from the committed Cargo.lock.
fn zenoh_version() -> &'static str {
    let lock = include_str!("../Cargo.lock");
    lock.split("[[package]]")
        .find(|p| p.contains("\nname = \"zenoh\"\n"))
        .and_then(|p| p.lines().find_map(|l| l.strip_prefix("version = \"")))
        .map(|v| v.trim_end_matches('"'))
        .unwrap_or("?")
}
