//! The systemd units in config/systemd pass `systemd-analyze verify` (with ExecStart
//! pointing at the binaries just built) and keep a good hardening score.

use std::process::Command;

use kestrel_tests::*;

/// The optional viewer, bridge and range are not in `kestrel.target`'s `Wants=`; the viewer needs
/// no ordering.
const DAEMONS: [&str; 9] = ["imu", "lidar", "range", "estimator", "mavlink", "mapper", "recorder", "viewer", "bridge"];

#[test]
fn units_pass_systemd_analyze_verify_and_are_hardened() {
    let units = repo_root().join("config/systemd");
    let dir = scratch_dir("systemd");
    let bin_dir = bin("kestrel").parent().expect("bin dir").to_path_buf();
    let mut paths = Vec::new();
    for name in DAEMONS.iter().map(|d| format!("kestrel-{d}.service")).chain(["kestrel.target".to_string()]) {
        let text = std::fs::read_to_string(units.join(&name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        if name.ends_with(".service") {
            for key in [
                "Type=notify",
                "WatchdogSec=",
                "Restart=on-failure",
                "RestartPreventExitStatus=2",
                "User=kestrel",
                "Group=kestrel",
                "UMask=0027",
                "RemoveIPC=no",
                "PrivateTmp=no",
                "NoNewPrivileges=yes",
            ] {
                assert!(text.contains(key), "{name} lacks {key}");
            }
            let daemon = name.trim_end_matches(".service");
            assert!(bin(daemon).is_file());
        }
        let text = text.replace("/usr/local/bin/", &format!("{}/", bin_dir.display()));
        let path = dir.join(&name);
        std::fs::write(&path, text).expect("write unit");
        paths.push(path);
    }
    // Consumers before producers, as `kestrel run` starts them: with Type=notify, After=
    // waits for READY=1, so nothing is published before its consumers subscribe.
    let start_order = ["recorder", "mapper", "mavlink", "estimator", "lidar", "imu"];
    for (i, d) in start_order.iter().enumerate() {
        let text = std::fs::read_to_string(units.join(format!("kestrel-{d}.service"))).expect("unit");
        let after: Vec<&str> =
            text.lines().filter_map(|l| l.strip_prefix("After=")).flat_map(str::split_whitespace).collect();
        for consumer in start_order[..i].iter().filter(|&&c| !(c == "lidar" && *d == "imu")) {
            assert!(
                after.contains(&format!("kestrel-{consumer}.service").as_str()),
                "kestrel-{d}.service is not After= kestrel-{consumer}.service: {after:?}"
            );
        }
    }
    // iceoryx2's root directory is the kestrel group's, setgid, before any service starts
    // (the access model of crate::access; tested in tests/e2e/access.rs).
    // Its subdirectories too, so that a stock iceoryx2 program that runs first (the Python
    // wheel) cannot make them its user's alone.
    let tmpfiles = std::fs::read_to_string(units.join("kestrel.tmpfiles.conf")).expect("kestrel.tmpfiles.conf");
    for dir in ["/tmp/iceoryx2", "/tmp/iceoryx2/nodes", "/tmp/iceoryx2/services"] {
        assert!(
            tmpfiles
                .lines()
                .any(|l| l.split_whitespace().collect::<Vec<_>>() == ["d", dir, "2770", "kestrel", "kestrel", "-"]),
            "{dir}: {tmpfiles}"
        );
    }
    let sysusers = std::fs::read_to_string(units.join("kestrel.sysusers.conf")).expect("kestrel.sysusers.conf");
    assert!(sysusers.lines().any(|l| l.starts_with("u kestrel ")), "{sysusers}");
    let (status, out, err) = run(Command::new("systemd-analyze").arg("verify").args(&paths));
    assert!(status.success() && err.trim().is_empty(), "systemd-analyze verify:\n{out}\n{err}");

    for d in DAEMONS {
        let unit = dir.join(format!("kestrel-{d}.service"));
        let (_, out, err) = run(Command::new("systemd-analyze").args(["security", "--offline=yes"]).arg(&unit));
        let level: f64 = out
            .lines()
            .chain(err.lines())
            .find_map(|l| l.split("Overall exposure level for ").nth(1))
            .and_then(|rest| rest.split(':').nth(1))
            .and_then(|v| v.split_whitespace().next())
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("no exposure level for {d}:\n{out}\n{err}"));
        assert!(level <= 3.0, "kestrel-{d}.service exposure {level} (systemd-analyze security)");
    }
}

#[test]
fn daemons_speak_the_notify_protocol_ready_watchdog_stopping() {
    use std::os::unix::net::UnixDatagram;
    let dir = scratch_dir("notify");
    let socket_path = dir.join("notify.sock");
    let socket = UnixDatagram::bind(&socket_path).expect("bind notify socket");
    socket.set_read_timeout(Some(std::time::Duration::from_secs(10))).expect("timeout");
    let config = bus_config(&dir, &unique_prefix("notify"), "");
    let mut daemon = Proc::spawn(
        "estimator",
        Command::new(bin("kestrel-estimator"))
            .arg("--config")
            .arg(&config)
            .env("NOTIFY_SOCKET", &socket_path)
            .env("WATCHDOG_USEC", "400000"),
    );
    let mut seen = Vec::new();
    let mut buf = [0u8; 512];
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
    let mut signalled = false;
    while std::time::Instant::now() < deadline {
        let Ok(n) = socket.recv(&mut buf) else { break };
        let msg = String::from_utf8_lossy(&buf[..n]).into_owned();
        seen.push(msg.clone());
        let watchdogs = seen.iter().filter(|m| m.contains("WATCHDOG=1")).count();
        if !signalled && seen.iter().any(|m| m.contains("READY=1")) && watchdogs >= 3 {
            daemon.signal(libc::SIGTERM);
            signalled = true;
        }
        if msg.contains("STOPPING=1") {
            break;
        }
    }
    assert!(seen.first().is_some_and(|m| m.contains("READY=1")), "first message: {seen:?}");
    assert!(seen.iter().filter(|m| m.contains("WATCHDOG=1")).count() >= 3, "{seen:?}");
    assert!(seen.last().is_some_and(|m| m.contains("STOPPING=1")), "{seen:?}");
    assert!(daemon.wait_timeout(std::time::Duration::from_secs(2)).is_some_and(|s| s.success()), "{}", daemon.stderr());
}
