//! The foundation: real processes exchanging samples through real iceoryx2 shared memory,
//! crash recovery, configuration errors and clean shutdown.

use std::process::Command;
use std::time::{Duration, Instant};

use kestrel_tests::*;
use serde_json::Value;

fn kestrel(config: &std::path::Path) -> Command {
    let mut cmd = Command::new(bin("kestrel"));
    cmd.arg("--config").arg(config);
    cmd
}

fn parse_json_lines(lines: &[String]) -> Vec<Value> {
    lines.iter().map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON: {l}: {e}"))).collect()
}

#[test]
fn ten_thousand_imu_samples_and_a_hundred_full_scans_arrive_complete_and_in_order() {
    let dir = scratch_dir("exchange");
    let config = bus_config(&dir, &unique_prefix("exchange"), "");

    let imu_sub = Proc::spawn("echo imu", kestrel(&config).args(["echo", "imu/raw", "--json", "-n", "10000"]));
    let scan_sub = Proc::spawn("echo scans", kestrel(&config).args(["echo", "lidar/scan", "--json", "-n", "100"]));
    // The IMU at its real rate with the default (lossy) delivery: the subscriber's buffer,
    // not back-pressure, is what keeps every sample.
    let mut imu_pub = Proc::spawn(
        "pub imu",
        kestrel(&config).args(["pub", "imu/raw", "-n", "10000", "--rate", "1000", "--wait-subscribers", "1"]),
    );
    let mut scan_pub = Proc::spawn(
        "pub scans",
        kestrel(&config).args([
            "pub",
            "lidar/scan",
            "-n",
            "100",
            "--rate",
            "20",
            "--points",
            "4096",
            "--wait-subscribers",
            "1",
        ]),
    );

    let imu = parse_json_lines(&imu_sub.lines_until_eof(Duration::from_secs(60)));
    let scans = parse_json_lines(&scan_sub.lines_until_eof(Duration::from_secs(60)));
    assert!(imu_pub.wait_timeout(Duration::from_secs(10)).is_some_and(|s| s.success()), "{}", imu_pub.stderr());
    assert!(scan_pub.wait_timeout(Duration::from_secs(10)).is_some_and(|s| s.success()), "{}", scan_pub.stderr());

    assert_eq!(imu.len(), 10_000, "imu samples received; subscriber stderr: {}", imu_sub.stderr());
    for (i, s) in imu.iter().enumerate() {
        assert_eq!(s["seq"].as_u64(), Some(i as u64), "imu sample {i} out of order or missing");
        assert_eq!(s["accel_m_s2"][2].as_f64(), Some(9.80665));
    }
    assert_eq!(scans.len(), 100, "scans received; subscriber stderr: {}", scan_sub.stderr());
    for (i, s) in scans.iter().enumerate() {
        assert_eq!(s["seq"].as_u64(), Some(i as u64), "scan {i} out of order or missing");
        assert_eq!(s["points"].as_u64(), Some(4096), "scan {i} is not full");
        assert_eq!(s["returns"].as_u64(), Some(4096));
    }
    assert!(!imu_sub.stderr().contains("missed"), "{}", imu_sub.stderr());
    assert!(imu_pub.stderr().contains("0 not delivered"), "{}", imu_pub.stderr());
}

#[test]
fn a_restarted_publisher_reaches_the_running_subscriber_after_kill_9() {
    let dir = scratch_dir("restart");
    let config = bus_config(&dir, &unique_prefix("restart"), "");
    let sub = Proc::spawn("echo", kestrel(&config).args(["echo", "imu/raw", "--json"]));
    let mut first = Proc::spawn("pub 1", kestrel(&config).args(["pub", "imu/raw", "--rate", "500"]));
    // Run the first publisher well past seq 100, so that a seq below 100 can only come from
    // the restarted one.
    let past_200 = wait_for(Duration::from_secs(15), || {
        let line = sub.line(Duration::from_millis(100))?;
        let v: Value = serde_json::from_str(&line).ok()?;
        (v["seq"].as_u64()? >= 200).then_some(())
    });
    assert!(past_200.is_some(), "first publisher: {}", first.stderr());
    first.kill9();

    let second = Proc::spawn("pub 2", kestrel(&config).args(["pub", "imu/raw", "--rate", "500"]));
    // The new publisher counts from 0 again: wait until its samples arrive.
    let reached = wait_for(Duration::from_secs(15), || {
        let line = sub.line(Duration::from_millis(100))?;
        let v: Value = serde_json::from_str(&line).ok()?;
        (v["seq"].as_u64()? < 100).then_some(())
    });
    assert!(reached.is_some(), "no sample of the restarted publisher; pub 2 stderr: {}", second.stderr());
    let err = second.stderr().to_lowercase();
    assert!(!err.contains("stale") && !err.contains("error"), "restarted publisher complained: {err}");
    // The subscriber kept running and saw no gap: the new publisher is a new sequence.
    assert!(!sub.stderr().contains("missing"), "{}", sub.stderr());
}

#[test]
fn a_config_with_an_unknown_key_or_a_bad_value_fails_naming_it() {
    let dir = scratch_dir("badconfig");
    let unknown = dir.join("unknown.toml");
    std::fs::write(&unknown, "[bus]\nprefx = \"kestrel\"\n").expect("write");
    let (status, _, err) = run(Command::new(bin("kestrel")).arg("--config").arg(&unknown).arg("list"));
    assert!(!status.success());
    assert!(err.contains("prefx"), "error does not name the key: {err}");
    assert!(err.contains("unknown.toml"), "error does not name the file: {err}");

    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[bus]\ntick_ms = 0\n").expect("write");
    let (status, _, err) = run(Command::new(bin("kestrel")).arg("--config").arg(&bad).arg("list"));
    assert!(!status.success());
    assert!(err.contains("bus.tick_ms") && err.contains("bad.toml"), "{err}");

    let wrong_type = dir.join("type.toml");
    std::fs::write(&wrong_type, "[bus]\nwait = \"sometimes\"\n").expect("write");
    let (status, _, err) = run(Command::new(bin("kestrel")).arg("--config").arg(&wrong_type).arg("list"));
    assert!(!status.success());
    assert!(err.contains("sometimes") && err.contains("type.toml"), "{err}");
}

#[test]
fn sigterm_ends_a_subscriber_and_a_publisher_cleanly_within_a_second() {
    let dir = scratch_dir("sigterm");
    let config = bus_config(&dir, &unique_prefix("sigterm"), "");
    let mut publisher = Proc::spawn("pub", kestrel(&config).args(["pub", "imu/raw", "--rate", "200"]));
    let mut subscriber = Proc::spawn("echo", kestrel(&config).args(["echo", "imu/raw"]));
    assert!(subscriber.line(Duration::from_secs(10)).is_some(), "no sample: {}", subscriber.stderr());
    for p in [&mut subscriber, &mut publisher] {
        let t = Instant::now();
        p.signal(libc::SIGTERM);
        let status = p.wait_timeout(Duration::from_secs(1));
        assert!(status.is_some(), "{} still running 1 s after SIGTERM", p.name);
        assert!(status.is_some_and(|s| s.success()), "{} exit {:?}: {}", p.name, status, p.stderr());
        assert!(t.elapsed() < Duration::from_secs(1));
    }
}

#[test]
fn list_and_hz_see_a_running_publisher() {
    let _cores = cores();
    let dir = scratch_dir("listhz");
    let prefix = unique_prefix("listhz");
    let config = bus_config(&dir, &prefix, "");
    let _publisher = Proc::spawn("pub", kestrel(&config).args(["pub", "imu/raw", "--rate", "400"]));
    let listed = wait_for(Duration::from_secs(10), || {
        let (_, out, _) = run(kestrel(&config).args(["list", "--json"]));
        out.lines()
            .filter_map(|l| serde_json::from_str::<Value>(l).ok())
            .find(|v| v["service"] == format!("{prefix}/imu/raw") && v["publishers"] == 1)
    });
    let listed = listed.expect("kestrel list shows the publisher");
    assert_eq!(listed["type"], "kestrel.ImuSample.v1");

    let (status, out, err) = run(kestrel(&config).args(["hz", "imu/raw", "--duration", "2.5", "--json"]));
    assert!(status.success(), "{err}");
    let reports: Vec<Value> = out.lines().filter_map(|l| serde_json::from_str(l).ok()).collect();
    let rates: Vec<f64> = reports.iter().filter_map(|r| r["rate_hz"].as_f64()).collect();
    assert!(!rates.is_empty(), "{out}");
    // The first full window is at the publisher's rate (pacing by absolute deadlines); the
    // margin is for a loaded CI machine, a wrong unit or a double count is far outside it.
    assert!((rates[0] - 400.0).abs() < 100.0, "rate {rates:?}");
    let summary = reports.last().expect("summary");
    assert_eq!(summary["missed"], 0, "{out}");
    assert!(summary["total"].as_u64().is_some_and(|n| n > 800), "{out}");
}

/// `kestrel-estimator` with `config`, started.
fn start_estimator(config: &std::path::Path) -> Proc {
    Proc::spawn("kestrel-estimator", Command::new(bin("kestrel-estimator")).arg("--config").arg(config))
}

/// `kestrel echo estimator/health -n 1`: returns once the estimator has published its health.
fn health(config: &std::path::Path) -> (std::process::ExitStatus, String, String) {
    run(kestrel(config).args(["echo", "estimator/health", "--json", "-n", "1"]))
}

#[test]
fn a_daemon_holds_the_configured_cpu_wake_up_latency_until_it_is_killed() {
    use kestrel_runtime::latency;
    if !std::path::Path::new(latency::PM_QOS_FILE).exists() {
        eprintln!("{} does not exist on this kernel: nothing to test", latency::PM_QOS_FILE);
        return;
    }
    let dir = scratch_dir("cpulatency");
    let config = bus_config(&dir, &unique_prefix("cpulatency"), "cpu_dma_latency_us = 77\n");
    let before = latency::current_us().expect("readable");
    assert!(before > 77, "another process holds the latency at {before} µs: the test would show nothing");
    let mut estimator = start_estimator(&config);
    let held = wait_for(Duration::from_secs(10), || (latency::current_us().ok()? == 77).then_some(()));
    assert!(held.is_some(), "the limit is not in force: {}", estimator.stderr());
    // Killed only once it runs: a process killed while it creates its services leaves one
    // half made, and every later process's clean-up of dead nodes waits on it for ever.
    let (status, _, err) = health(&config);
    assert!(status.success(), "{err}\n{}", estimator.stderr());
    assert_eq!(latency::current_us().expect("readable"), 77);
    // The kernel drops the request with the process, however it ends.
    estimator.signal(libc::SIGKILL);
    assert!(estimator.wait_timeout(Duration::from_secs(5)).is_some());
    assert_eq!(latency::current_us().expect("readable"), before);
}

/// `kestrel-estimator` under strace, killed (SIGKILL) at the first `syscall` that `path`
/// (when given) names; returns strace's log of the killed call.
fn estimator_killed_at(
    config: &std::path::Path,
    syscall: &str,
    path: Option<&std::path::Path>,
    dir: &std::path::Path,
) -> String {
    let log = dir.join(format!("strace-{syscall}.log"));
    let mut cmd = Command::new("strace");
    cmd.args(["-f", "-qq", "-y", "-o"]).arg(&log);
    if let Some(p) = path {
        cmd.arg("-P").arg(p);
    }
    cmd.args(["-e", &format!("trace={syscall}"), "-e", &format!("inject={syscall}:signal=KILL:when=1")]);
    cmd.arg(bin("kestrel-estimator")).arg("--config").arg(config);
    let (status, _, err) = run(&mut cmd);
    assert!(!status.success(), "the estimator was not killed: {err}");
    std::fs::read_to_string(&log).unwrap_or_else(|e| panic!("strace (apt package strace) wrote no log: {e}; {err}"))
}

/// The estimator runs and publishes its health: `kestrel echo` gets one within 20 s.
fn estimator_comes_up(config: &std::path::Path) {
    let mut estimator = start_estimator(config);
    let mut echo = Proc::spawn("echo health", kestrel(config).args(["echo", "estimator/health", "--json", "-n", "1"]));
    let ended = echo.wait_timeout(Duration::from_secs(20));
    assert!(
        ended.is_some_and(|s| s.success()),
        "no health within 20 s: the estimator did not come up: {}",
        estimator.stderr()
    );
    estimator.signal(libc::SIGTERM);
    assert!(estimator.wait_timeout(Duration::from_secs(10)).is_some_and(|s| s.success()), "{}", estimator.stderr());
}

/// The file of the description of `<prefix>/imu/raw`: made by a first estimator, which
/// removes it again when it stops (the name is a hash of the service's).
fn imu_description(config: &std::path::Path, prefix: &str) -> std::path::PathBuf {
    let mut first = start_estimator(config);
    let service = format!("{prefix}/imu/raw");
    let names = |p: &std::path::Path| {
        std::fs::read_to_string(p).is_ok_and(|t| t.contains(&format!("service_name = \"{service}\"")))
    };
    let description = wait_for(Duration::from_secs(10), || {
        std::fs::read_dir("/tmp/iceoryx2/services").ok()?.flatten().map(|e| e.path()).find(|p| names(p))
    })
    .unwrap_or_else(|| panic!("no description of {service}: {}", first.stderr()));
    first.signal(libc::SIGTERM);
    assert!(first.wait_timeout(Duration::from_secs(10)).is_some());
    assert!(!description.exists(), "the first run left {} behind", description.display());
    description
}

/// The permission bits of `file`.
fn mode(file: &std::path::Path) -> Option<u32> {
    use std::os::unix::fs::PermissionsExt;
    Some(std::fs::metadata(file).ok()?.permissions().mode() & 0o777)
}

/// A daemon killed between writing a service's description and finishing it (iceoryx2
/// fsyncs it in between, a wide window; a kill 5–65 ms into the start hit it 4 times in
/// 122 here) left a description that every later open waited on and gave up on: the next
/// estimator failed to start, and so did every one after it. Now the next one removes it.
#[test]
fn a_daemon_starts_after_one_was_killed_while_it_wrote_a_service_description() {
    let dir = scratch_dir("hungdescription");
    let prefix = unique_prefix("hungdescription");
    let config = bus_config(&dir, &prefix, "");
    let description = imu_description(&config, &prefix);
    // Killed before it wrote (an empty file), then after it wrote and before it finished.
    for (syscall, written) in [("write", false), ("fsync", true)] {
        let log = estimator_killed_at(&config, syscall, Some(&description), &dir);
        assert!(
            log.contains(&format!("{syscall}(")) && log.contains("killed by SIGKILL"),
            "not killed at the {syscall}: {log}"
        );
        assert_eq!(mode(&description), Some(0o600), "the description is finished: nothing was left half made");
        let size = std::fs::metadata(&description).expect("the description").len();
        assert_eq!(size > 0, written, "killed at the {syscall}, the description has {size} bytes");
        estimator_comes_up(&config);
    }
}

/// The same unfinished description while its creator lives (stopped at that `fsync`):
/// another process's start leaves it alone, and the creator finishes the service.
#[test]
fn a_service_description_being_written_is_not_taken_for_a_half_made_one() {
    let dir = scratch_dir("slowdescription");
    let prefix = unique_prefix("slowdescription");
    let config = bus_config(&dir, &prefix, "");
    let description = imu_description(&config, &prefix);
    let log = dir.join("strace.log");
    let mut creator = Proc::spawn(
        "strace kestrel-estimator",
        Command::new("strace")
            .args(["-f", "-qq", "-o"])
            .arg(&log)
            .arg("-P")
            .arg(&description)
            .args(["-e", "trace=fsync", "-e", "inject=fsync:signal=STOP:when=1"])
            .arg(bin("kestrel-estimator"))
            .arg("--config")
            .arg(&config),
    );
    let pid: i32 = wait_for(Duration::from_secs(10), || {
        let text = std::fs::read_to_string(&log).ok()?;
        let line = text.lines().find(|l| l.contains("stopped by SIGSTOP"))?;
        line.split_whitespace().next()?.parse().ok()
    })
    .unwrap_or_else(|| panic!("the estimator did not stop at the fsync: {}", creator.stderr()));
    assert_eq!(mode(&description), Some(0o600));
    let (status, _, err) = run(kestrel(&config).arg("list"));
    assert!(status.success(), "{err}");
    assert_eq!(mode(&description), Some(0o600), "a live creator's description was removed: {err}");
    // SAFETY: a plain kill(2) of the child's process.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGCONT) }, 0);
    let (status, _, err) = health(&config);
    assert!(status.success(), "{err}");
    assert_eq!(mode(&description), Some(0o440), "the creator did not finish its service");
    // SAFETY: as above.
    unsafe { libc::kill(pid, libc::SIGTERM) };
    assert!(creator.wait_timeout(Duration::from_secs(10)).is_some());
}

/// A daemon killed between creating a service's state in shared memory and sizing it left
/// an empty, write-only segment; as root (CI, and daemons that run as root) the next
/// process's clean-up of the dead node opened it, found nothing to map and tried again
/// every millisecond for ever: every later kestrel process on the machine hung at its start.
#[test]
fn a_daemon_starts_after_one_was_killed_before_it_sized_a_service_state() {
    let dir = scratch_dir("hungstate");
    let config = bus_config(&dir, &unique_prefix("hungstate"), "");
    // The first ftruncate of an estimator is its first service's dynamic state.
    let log = estimator_killed_at(&config, "ftruncate", None, &dir);
    assert!(log.contains(".dynamic>") && log.contains("killed by SIGKILL"), "not killed at a state's sizing: {log}");
    estimator_comes_up(&config);
}

/// The directories of the iceoryx2 nodes of process `pid`.
fn node_dirs_of(pid: u32) -> Vec<std::path::PathBuf> {
    let Ok(entries) = std::fs::read_dir("/tmp/iceoryx2/nodes") else { return Vec::new() };
    entries
        .flatten()
        .map(|e| e.path())
        .filter(|d| {
            std::fs::read_to_string(d.join("iox2_node.details"))
                .is_ok_and(|t| t.lines().any(|l| l.trim() == format!("process = {pid}")))
        })
        .collect()
}

/// A node killed at the `fsync` of one of its tags (made before the service or port it
/// names) leaves that tag unfinished (owner read-write, as a live node's in the making);
/// iceoryx2's clean-up does not list it, cannot remove the node's directory, and failed on
/// that node at every later start, for ever. Here a running estimator's tag is put back
/// into that state before it is killed; the next start must clean the node up completely.
#[test]
fn a_dead_node_with_an_unfinished_tag_is_cleaned_up() {
    let dir = scratch_dir("unfinishedtag");
    let config = bus_config(&dir, &unique_prefix("unfinishedtag"), "");
    let mut first = start_estimator(&config);
    assert!(health(&config).0.success(), "{}", first.stderr());
    let nodes = node_dirs_of(first.child.id());
    let tag = nodes
        .iter()
        .flat_map(|d| std::fs::read_dir(d).into_iter().flatten().flatten().map(|e| e.path()))
        .find(|p| p.to_string_lossy().ends_with(".service_tag"))
        .unwrap_or_else(|| panic!("no service tag in the estimator's nodes {nodes:?}"));
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&tag, std::fs::Permissions::from_mode(0o600)).expect("chmod");
    first.kill9();
    let mut second = start_estimator(&config);
    assert!(health(&config).0.success(), "{}", second.stderr());
    let left: Vec<_> = nodes.iter().filter(|d| d.exists()).collect();
    assert!(left.is_empty(), "the dead estimator's nodes are still there: {left:?}\n{}", second.stderr());
    second.signal(libc::SIGTERM);
    assert!(second.wait_timeout(Duration::from_secs(10)).is_some());
}
