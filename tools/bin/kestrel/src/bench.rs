//! `kestrel bench`: end-to-end latency of the live pose, from an IMU sample's publish to its
//! `pose/live` at a consumer, through the real `kestrel-estimator` process: iceoryx2 with
//! semaphore wake-ups (the default), with WaitSet wake-ups, busy-polling, and the same two
//! hops over UNIX stream sockets (a relay process running the same estimator), in one run;
//! plus the estimator's CPU use. Each pose carries the estimator's publish time
//! (`source_stamp_ns`), so the two hops are also given apart: IMU publish → the
//! estimator's publish (the wake-up, the method, the loan), and that → the consumer.
//!
//! The publisher and the consumer are threads of this process, so both ends read the same
//! clock; the estimator is a separate process, as in a vehicle.
//!
//! `--modes mavlink` (only when asked) measures the autopilot link instead: IMU publish →
//! kestrel-estimator → kestrel-mavlink → the `ODOMETRY` datagram's arrival on a UDP socket of
//! this process (its `time_usec` is the IMU sample's stamp), with kestrel-mavlink's CPU use.

use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use kestrel_method::{Calibration, Estimator, EstimatorConfig};
use kestrel_runtime::receive::{self, Flow, WaitMode};
use kestrel_runtime::{Bus, BusError, Delivery, Wakeable};
use kestrel_types::{ImuSample, Pose, Topic, clock};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// IMU samples per mode.
    #[arg(long, default_value_t = 10_000, value_name = "N")]
    samples: u64,
    /// IMU rate, Hz.
    #[arg(long, default_value_t = 1000.0, value_name = "HZ")]
    rate: f64,
    /// Only these modes: event, waitset, busy-poll, unix-socket (the default: all four), and
    /// mavlink (IMU to ODOMETRY on the wire through kestrel-mavlink; only when named).
    #[arg(long, value_delimiter = ',', value_name = "MODES")]
    modes: Vec<String>,
    /// One JSON object per mode instead of a table.
    #[arg(long)]
    json: bool,
    /// `[bus] spin_budget` of the estimator and the consumer in the event mode: the share of
    /// the IMU period they may spend awake around each expected sample (0: always asleep).
    #[arg(long, default_value_t = kestrel_runtime::config::DEFAULT_SPIN_BUDGET, value_name = "SHARE")]
    spin_budget: f64,
    /// Runs kestrel-estimator (and the socket relay) on this CPU alone (the bench's own
    /// threads stay where `taskset` put them): `taskset -c 0 kestrel bench --estimator-cpu 1` gives the
    /// estimator a core of its own, as a pinned daemon on a companion computer has.
    #[arg(long, value_name = "CPU")]
    estimator_cpu: Option<usize>,
    /// Holds the CPU wake-up latency at this many µs for the whole run (Linux PM QoS,
    /// `/dev/cpu_dma_latency`, as `[bus] cpu_dma_latency_us` does for a daemon; the limit is
    /// system-wide, so it serves the estimator and the socket relay alike): 0 keeps idle CPUs
    /// polling. Needs root.
    #[arg(long, value_name = "US")]
    cpu_dma_latency: Option<u32>,
    /// ODOMETRY messages per second in the mavlink mode.
    #[arg(long, default_value_t = 30.0, value_name = "HZ")]
    mavlink_rate: f64,
}

/// The relay process of the UNIX-socket mode (started by `kestrel bench` itself).
#[derive(Debug, clap::Args)]
pub struct RelayArgs {
    /// Socket the IMU samples come from.
    input: PathBuf,
    /// Socket the poses go to.
    output: PathBuf,
}

/// Latency figures of one mode, µs, and the estimator's CPU use.
struct Figures {
    mode: &'static str,
    received: usize,
    p50_us: f64,
    p99_us: f64,
    max_us: f64,
    estimator_cpu_percent: f64,
    /// IMU publish → the estimator's publish, p50 and p99.
    hop1_us: [f64; 2],
    /// The estimator's publish → the consumer, p50 and p99.
    hop2_us: [f64; 2],
}

/// Per pose: end to end, first hop, second hop, µs.
#[derive(Default)]
struct Latencies {
    total: Vec<f64>,
    hop1: Vec<f64>,
    hop2: Vec<f64>,
}

impl Latencies {
    fn with_capacity(n: usize) -> Self {
        Self { total: Vec::with_capacity(n), hop1: Vec::with_capacity(n), hop2: Vec::with_capacity(n) }
    }

    fn push(&mut self, pose: &Pose, now_ns: u64) {
        self.total.push(now_ns.saturating_sub(pose.stamp_ns) as f64 * 1e-3);
        self.hop1.push(pose.source_stamp_ns.saturating_sub(pose.stamp_ns) as f64 * 1e-3);
        self.hop2.push(now_ns.saturating_sub(pose.source_stamp_ns) as f64 * 1e-3);
    }

    fn len(&self) -> usize {
        self.total.len()
    }

    fn figures(mut self, mode: &'static str, estimator_cpu_percent: f64) -> Figures {
        for v in [&mut self.total, &mut self.hop1, &mut self.hop2] {
            v.sort_by(f64::total_cmp);
        }
        Figures {
            mode,
            received: self.total.len(),
            p50_us: percentile(&self.total, 0.5),
            p99_us: percentile(&self.total, 0.99),
            max_us: self.total.last().copied().unwrap_or(f64::NAN),
            estimator_cpu_percent,
            hop1_us: [percentile(&self.hop1, 0.5), percentile(&self.hop1, 0.99)],
            hop2_us: [percentile(&self.hop2, 0.5), percentile(&self.hop2, 0.99)],
        }
    }
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// CPU time (user + system) of a process so far, s.
fn cpu_seconds(pid: u32) -> Result<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat"))?;
    // Fields after the command name, which is in parentheses and may hold spaces.
    let rest = stat.rsplit_once(')').map(|(_, r)| r).context("malformed /proc stat")?;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = fields.get(11).and_then(|u| u.parse::<f64>().ok()).unwrap_or(0.0)
        + fields.get(12).and_then(|s| s.parse::<f64>().ok()).unwrap_or(0.0);
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    Ok(ticks / hz.max(1.0))
}

fn sample(seq: u64) -> ImuSample {
    let t = seq as f64 * 1e-3;
    ImuSample::new(clock::monotonic_ns(), seq, [0.01 * t.sin(), 0.0, 0.02], [0.0, 0.0, 9.80665])
}

/// Publishes `n` samples at `rate`, with absolute deadlines; `publish` stamps and sends.
fn pace(n: u64, rate: f64, mut publish: impl FnMut(u64) -> Result<()>) -> Result<()> {
    let period = Duration::from_secs_f64(1.0 / rate);
    let start = Instant::now();
    for seq in 0..n {
        let deadline = start + period.mul_f64(seq as f64);
        if let Some(wait) = deadline.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        publish(seq)?;
    }
    Ok(())
}

/// Makes the child run on `cpu` only.
fn pin_child(command: &mut Command, cpu: usize) {
    use std::os::unix::process::CommandExt;
    // SAFETY: the closure runs between fork and exec and calls only sched_setaffinity, which
    // is async-signal-safe; the set is built on its stack.
    unsafe {
        command.pre_exec(move || {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu, &mut set);
            if libc::sched_setaffinity(0, size_of::<libc::cpu_set_t>(), &set) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
}

struct Estimatord(Child);

impl Drop for Estimatord {
    fn drop(&mut self) {
        // SAFETY: kill(2) on our own child.
        unsafe { libc::kill(self.0.id() as i32, libc::SIGTERM) };
        let _ = self.0.wait();
    }
}

fn sibling(name: &str) -> Result<PathBuf> {
    let exe = std::env::current_exe()?;
    let path = exe.parent().context("no directory")?.join(name);
    if !path.is_file() {
        bail!("{} not found: build it with `cargo build --release`", path.display());
    }
    Ok(path)
}

fn iceoryx2_mode(args: &Args, mode: WaitMode, dir: &Path) -> Result<Figures> {
    let (name, label) = match mode {
        WaitMode::Event => ("event", "iceoryx2, event (semaphore)"),
        WaitMode::Waitset => ("waitset", "iceoryx2, WaitSet"),
        WaitMode::BusyPoll => ("busy-poll", "iceoryx2, busy-poll"),
    };
    let prefix = format!("kestrel_bench_{}_{}", std::process::id(), name.replace('-', "_"));
    let config = dir.join(format!("estimator-{name}.toml"));
    std::fs::write(
        &config,
        format!(
            "[bus]\nprefix = \"{prefix}\"\nwait = \"{name}\"\nspin_budget = {}\n\n[estimator.standstill]\nmode = \"imu\"\n\n\
             [checkpoint]\ndir = {}\n",
            args.spin_budget,
            // The checkpoint is written as deployed, beside the configs, removed with them.
            toml::Value::String(dir.display().to_string())
        ),
    )?;
    let mut command = Command::new(sibling("kestrel-estimator")?);
    command.arg("--config").arg(&config).env("RUST_LOG", "warn").stdin(Stdio::null());
    if let Some(cpu) = args.estimator_cpu {
        pin_child(&mut command, cpu);
    }
    let mut estimator = Estimatord(command.spawn().context("starting kestrel-estimator")?);

    let n = args.samples;
    let done = Arc::new(AtomicBool::new(false));
    let ready = Arc::new(AtomicBool::new(false));
    let spin_budget = args.spin_budget;
    // A busy-polling consumer polls from the publish until the pose is in, in the
    // publishing thread: from a sample's publish to its pose it is always polling, as one
    // with a core of its own, and this process then keeps one thread busy, not two (on a
    // 2-core machine a third spinner beside the estimator and the publisher only measures
    // the scheduler).
    let inline = mode == WaitMode::BusyPoll;
    let consumer = (!inline).then(|| {
        let (prefix, done, ready) = (prefix.clone(), Arc::clone(&done), Arc::clone(&ready));
        std::thread::spawn(move || -> Result<Latencies> {
            let bus = Bus::new(&format!("kestrel-bench-consumer-{}", std::process::id()), &prefix)?
                .with_wait_mode(mode)
                .with_spin_budget(spin_budget);
            let poses = bus.subscriber(kestrel_types::POSE_LIVE)?;
            ready.store(true, Ordering::SeqCst);
            let mut latencies = Latencies::with_capacity(n as usize);
            let sources: [&dyn Wakeable; 1] = [&poses];
            receive::run::<BusError>(&sources, mode, Duration::from_millis(50), |_| {
                while let Some(pose) = poses.receive()? {
                    let now = clock::monotonic_ns();
                    latencies.push(pose.payload(), now);
                }
                let finished = latencies.len() as u64 >= n || done.load(Ordering::SeqCst);
                Ok(if finished { Flow::Stop } else { Flow::Continue })
            })?;
            Ok(latencies)
        })
    });

    let bus = Bus::new(&format!("kestrel-bench-{}", std::process::id()), &prefix)?.with_wait_mode(mode);
    let publisher = bus.publisher(kestrel_types::IMU_RAW, Delivery::Lossy)?;
    let inline_poses = if inline {
        ready.store(true, Ordering::SeqCst);
        Some(bus.subscriber(kestrel_types::POSE_LIVE)?)
    } else {
        None
    };
    // Wait for the estimator's and the consumer's subscriptions.
    let deadline = Instant::now() + Duration::from_secs(20);
    while !(ready.load(Ordering::SeqCst)
        && bus.port_counts(Topic::ImuRaw)?.is_some_and(|c| c.subscribers >= 1)
        && bus.port_counts(Topic::PoseLive)?.is_some_and(|c| c.subscribers >= 1 && c.publishers >= 1))
    {
        if Instant::now() > deadline {
            bail!("kestrel-estimator did not come up");
        }
        if let Some(status) = estimator.0.try_wait()? {
            bail!("kestrel-estimator stopped: {status}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    // Let the estimator's first wait begin before timing.
    std::thread::sleep(Duration::from_millis(200));
    let cpu_before = cpu_seconds(estimator.0.id())?;
    let started = Instant::now();
    let mut inline_latencies = Latencies::with_capacity(if inline { n as usize } else { 0 });
    pace(n, args.rate, |seq| {
        publisher.publish(&sample(seq))?;
        let Some(poses) = &inline_poses else { return Ok(()) };
        // Until this sample's pose is in, or a period passed (then it is taken on a later
        // poll, with its own latency).
        let give_up = Instant::now() + Duration::from_secs_f64(1.0 / args.rate);
        poll_poses(poses, &mut inline_latencies, seq + 1, give_up, core::hint::spin_loop)
    })?;
    let elapsed = started.elapsed().as_secs_f64();
    let cpu = cpu_seconds(estimator.0.id())? - cpu_before;
    if let Some(poses) = &inline_poses {
        let until = Instant::now() + Duration::from_millis(200);
        poll_poses(poses, &mut inline_latencies, n, until, || std::thread::sleep(Duration::from_micros(100)))?;
    }
    std::thread::sleep(Duration::from_millis(200));
    done.store(true, Ordering::SeqCst);
    let latencies = match consumer {
        Some(c) => c.join().map_err(|_| anyhow::anyhow!("consumer thread panicked"))??,
        None => inline_latencies,
    };
    drop(estimator);
    Ok(latencies.figures(label, 100.0 * cpu / elapsed))
}

/// Receives poses into `latencies` until it holds `count` or `until` passes, calling `idle`
/// between empty polls.
fn poll_poses(
    poses: &kestrel_runtime::Subscriber<Pose>,
    latencies: &mut Latencies,
    count: u64,
    until: Instant,
    idle: impl Fn(),
) -> Result<()> {
    while (latencies.len() as u64) < count && Instant::now() < until {
        match poses.receive()? {
            Some(pose) => latencies.push(pose.payload(), clock::monotonic_ns()),
            None => idle(),
        }
    }
    Ok(())
}

fn as_bytes<T: Copy>(v: &T) -> &[u8] {
    // SAFETY: T is one of the #[repr(C)] payloads (no padding holes that matter for a
    // byte copy between processes of the same build).
    unsafe { std::slice::from_raw_parts((v as *const T).cast::<u8>(), size_of::<T>()) }
}

fn read_value<T: Copy>(stream: &mut UnixStream, buf: &mut [u8]) -> std::io::Result<T> {
    stream.read_exact(buf)?;
    // SAFETY: buf holds size_of::<T>() bytes written by as_bytes of a T.
    Ok(unsafe { std::ptr::read_unaligned(buf.as_ptr().cast::<T>()) })
}

fn socket_mode(args: &Args, dir: &Path) -> Result<Figures> {
    let input = dir.join("imu.sock");
    let output = dir.join("pose.sock");
    let imu_listener = UnixListener::bind(&input)?;
    let pose_listener = UnixListener::bind(&output)?;
    let mut command = Command::new(std::env::current_exe()?);
    command.arg("bench-relay").arg(&input).arg(&output).stdin(Stdio::null());
    if let Some(cpu) = args.estimator_cpu {
        pin_child(&mut command, cpu);
    }
    let relay = Estimatord(command.spawn().context("starting the socket relay")?);
    let (mut to_relay, _) = imu_listener.accept()?;
    let (mut from_relay, _) = pose_listener.accept()?;
    let n = args.samples;
    let consumer = std::thread::spawn(move || -> Result<Latencies> {
        let mut buf = vec![0u8; size_of::<Pose>()];
        let mut latencies = Latencies::with_capacity(n as usize);
        for _ in 0..n {
            let pose: Pose = read_value(&mut from_relay, &mut buf)?;
            latencies.push(&pose, clock::monotonic_ns());
        }
        Ok(latencies)
    });
    std::thread::sleep(Duration::from_millis(200));
    let cpu_before = cpu_seconds(relay.0.id())?;
    let started = Instant::now();
    pace(n, args.rate, |seq| to_relay.write_all(as_bytes(&sample(seq))).map_err(Into::into))?;
    let elapsed = started.elapsed().as_secs_f64();
    let cpu = cpu_seconds(relay.0.id())? - cpu_before;
    let latencies = consumer.join().map_err(|_| anyhow::anyhow!("consumer thread panicked"))??;
    drop(to_relay);
    drop(relay);
    Ok(latencies.figures("UNIX stream sockets", 100.0 * cpu / elapsed))
}

/// The relay: IMU samples in from one socket, the estimator, poses out to the other.
pub fn relay(args: RelayArgs) -> Result<()> {
    let mut input = UnixStream::connect(&args.input)?;
    let mut output = UnixStream::connect(&args.output)?;
    let mut config = EstimatorConfig::default();
    config.standstill.mode = kestrel_method::standstill::StandstillMode::Imu;
    let mut estimator = Estimator::new(config, &Calibration::identity())?;
    let mut buf = vec![0u8; size_of::<ImuSample>()];
    loop {
        let sample: ImuSample = match read_value(&mut input, &mut buf) {
            Ok(s) => s,
            Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => return Ok(()),
            Err(e) => return Err(e.into()),
        };
        let mut pose = estimator.push_imu(&sample, &mut ())?;
        pose.source_stamp_ns = clock::monotonic_ns();
        output.write_all(as_bytes(&pose))?;
    }
}

/// IMU publish → kestrel-estimator → kestrel-mavlink → `ODOMETRY` on a UDP socket here.
fn mavlink_mode(args: &Args, dir: &Path) -> Result<Figures> {
    use mavlink::dialects::ardupilotmega::MavMessage;
    let prefix = format!("kestrel_bench_{}_mavlink", std::process::id());
    let estimator_config = dir.join("estimator-mavlink.toml");
    std::fs::write(
        &estimator_config,
        format!("[bus]\nprefix = \"{prefix}\"\n\n[estimator.standstill]\nmode = \"imu\"\n"),
    )?;
    let socket = std::net::UdpSocket::bind("127.0.0.1:0")?;
    socket.set_read_timeout(Some(Duration::from_millis(100)))?;
    let port = socket.local_addr()?.port();
    let mavlink_config = dir.join("mavlink.toml");
    std::fs::write(
        &mavlink_config,
        format!(
            "[bus]\nprefix = \"{prefix}\"\n\n[link]\ntype = \"udpout\"\nudp_out = \"127.0.0.1:{port}\"\n\n[odometry]\nrate_hz = {}\n",
            args.mavlink_rate
        ),
    )?;
    let start = |program: &str, config: &Path| -> Result<Estimatord> {
        Ok(Estimatord(
            Command::new(sibling(program)?)
                .arg("--config")
                .arg(config)
                .env("RUST_LOG", "warn")
                .stdin(Stdio::null())
                .spawn()
                .with_context(|| format!("starting {program}"))?,
        ))
    };
    let mavlink = start("kestrel-mavlink", &mavlink_config)?;
    let estimator = start("kestrel-estimator", &estimator_config)?;

    let bus = Bus::new(&format!("kestrel-bench-{}", std::process::id()), &prefix)?;
    let publisher = bus.publisher(kestrel_types::IMU_RAW, Delivery::Lossy)?;
    let deadline = Instant::now() + Duration::from_secs(20);
    while !(bus.port_counts(Topic::ImuRaw)?.is_some_and(|c| c.subscribers >= 1)
        && bus.port_counts(Topic::PoseLive)?.is_some_and(|c| c.subscribers >= 1 && c.publishers >= 1))
    {
        if Instant::now() > deadline {
            bail!("kestrel-estimator and kestrel-mavlink did not come up");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(200));
    let done = Arc::new(AtomicBool::new(false));
    let receiver = {
        let done = Arc::clone(&done);
        std::thread::spawn(move || -> Vec<f64> {
            let mut latencies = Vec::new();
            let mut buf = [0u8; 512];
            while !done.load(Ordering::SeqCst) {
                let Ok(n) = socket.recv(&mut buf) else { continue };
                let now = clock::monotonic_ns();
                if let Some((_, MavMessage::ODOMETRY(o))) = kestrel_mavlink::link::parse(&buf[..n]) {
                    latencies.push((now as f64 - o.time_usec as f64 * 1e3) * 1e-3);
                }
            }
            latencies
        })
    };
    let cpu_before = cpu_seconds(mavlink.0.id())?;
    let started = Instant::now();
    pace(args.samples, args.rate, |seq| publisher.publish(&sample(seq)).map(drop).map_err(Into::into))?;
    let elapsed = started.elapsed().as_secs_f64();
    let cpu = cpu_seconds(mavlink.0.id())? - cpu_before;
    std::thread::sleep(Duration::from_millis(200));
    done.store(true, Ordering::SeqCst);
    let mut latencies = receiver.join().map_err(|_| anyhow::anyhow!("receiver thread panicked"))?;
    drop(estimator);
    drop(mavlink);
    latencies.sort_by(f64::total_cmp);
    Ok(Figures {
        mode: "IMU -> estimator -> kestrel-mavlink -> ODOMETRY on UDP",
        received: latencies.len(),
        p50_us: percentile(&latencies, 0.5),
        p99_us: percentile(&latencies, 0.99),
        max_us: latencies.last().copied().unwrap_or(f64::NAN),
        estimator_cpu_percent: 100.0 * cpu / elapsed,
        hop1_us: [f64::NAN; 2],
        hop2_us: [f64::NAN; 2],
    })
}

pub fn run(args: Args) -> Result<()> {
    if !(args.rate > 0.0 && args.rate <= 20_000.0) || args.samples == 0 {
        bail!("--rate must be in (0, 20000] and --samples positive");
    }
    let _latency = args
        .cpu_dma_latency
        .map(|us| {
            kestrel_runtime::latency::hold(us)
                .with_context(|| format!("--cpu-dma-latency {us}: {}", kestrel_runtime::latency::PM_QOS_FILE))
        })
        .transpose()?;
    let dir = std::env::temp_dir().join(format!("kestrel-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let wanted = |m: &str| args.modes.is_empty() || args.modes.iter().any(|x| x == m);
    if let Some(unknown) =
        args.modes.iter().find(|m| !["event", "waitset", "busy-poll", "unix-socket", "mavlink"].contains(&m.as_str()))
    {
        bail!("unknown mode {unknown}: event, waitset, busy-poll, unix-socket or mavlink");
    }
    if args.modes.iter().any(|m| m == "mavlink") {
        if !(args.mavlink_rate > 0.0 && args.mavlink_rate <= 500.0) {
            bail!("--mavlink-rate must be in (0, 500]");
        }
        let r = mavlink_mode(&args, &dir)?;
        let expected = (args.samples as f64 / args.rate * args.mavlink_rate) as usize;
        if args.json {
            println!(
                "{}",
                serde_json::json!({"mode": "mavlink", "messages": r.received, "p50_us": r.p50_us, "p99_us": r.p99_us,
                    "max_us": r.max_us, "mavlink_cpu_percent": r.estimator_cpu_percent, "imu_rate_hz": args.rate,
                    "odometry_rate_hz": args.mavlink_rate})
            );
        } else {
            println!(
                "{}: {} IMU samples at {} Hz, ODOMETRY at {} Hz\n\n| messages | p50 | p99 | max | kestrel-mavlink CPU |\n| --- | --- | --- | --- | --- |\n| {} | {:.1} µs | {:.1} µs | {:.0} µs | {:.1} % |",
                r.mode,
                args.samples,
                args.rate,
                args.mavlink_rate,
                r.received,
                r.p50_us,
                r.p99_us,
                r.max_us,
                r.estimator_cpu_percent
            );
        }
        if r.received + r.received / 20 < expected {
            bail!("{} ODOMETRY messages arrived, about {expected} expected", r.received);
        }
        if args.modes.len() == 1 {
            let _ = std::fs::remove_dir_all(&dir);
            return Ok(());
        }
    }
    let mut results = Vec::new();
    if wanted("event") {
        results.push(iceoryx2_mode(&args, WaitMode::Event, &dir)?);
    }
    if wanted("waitset") {
        results.push(iceoryx2_mode(&args, WaitMode::Waitset, &dir)?);
    }
    if wanted("busy-poll") {
        results.push(iceoryx2_mode(&args, WaitMode::BusyPoll, &dir)?);
    }
    if wanted("unix-socket") {
        results.push(socket_mode(&args, &dir)?);
    }
    let _ = std::fs::remove_dir_all(&dir);
    if args.json {
        for r in &results {
            println!(
                "{}",
                serde_json::json!({"mode": r.mode, "samples": r.received, "p50_us": r.p50_us, "p99_us": r.p99_us,
                    "max_us": r.max_us, "estimator_cpu_percent": r.estimator_cpu_percent, "rate_hz": args.rate,
                    "hop1_p50_us": r.hop1_us[0], "hop1_p99_us": r.hop1_us[1],
                    "hop2_p50_us": r.hop2_us[0], "hop2_p99_us": r.hop2_us[1]})
            );
        }
    } else {
        println!(
            "IMU publish -> kestrel-estimator -> pose/live at a consumer, {} samples at {} Hz:\n",
            args.samples, args.rate
        );
        println!("| transport | poses | p50 | p99 | max | estimator CPU | hop 1 p50 / p99 | hop 2 p50 / p99 |");
        println!("| --- | --- | --- | --- | --- | --- | --- | --- |");
        for r in &results {
            println!(
                "| {} | {} | {:.1} µs | {:.1} µs | {:.0} µs | {:.1} % | {:.1} / {:.1} µs | {:.1} / {:.1} µs |",
                r.mode,
                r.received,
                r.p50_us,
                r.p99_us,
                r.max_us,
                r.estimator_cpu_percent,
                r.hop1_us[0],
                r.hop1_us[1],
                r.hop2_us[0],
                r.hop2_us[1]
            );
        }
        println!("\n(hop 1: IMU publish -> the estimator's publish, with the method; hop 2: -> the consumer)");
    }
    for r in &results {
        if r.received as u64 != args.samples {
            bail!("{}: {} of {} poses arrived", r.mode, r.received, args.samples);
        }
    }
    Ok(())
}
