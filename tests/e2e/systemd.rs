//! The systemd units in config/systemd pass `systemd-analyze verify` (with ExecStart
//! pointing at the binaries just built) and keep a good hardening score.

use std::process::Command;

use kestrel_tests::*;

const DAEMONS: [&str; 5] = ["imu", "lidar", "estimator", "mapper", "recorder"];

#[test]
fn units_pass_systemd_analyze_verify_and_are_hardened() {
    let units = repo_root().join("config/systemd");
    let dir = scratch_dir("systemd");
    let bin_dir = bin("kestrel").parent().expect("bin dir").to_path_buf();
    let mut paths = Vec::new();
    for name in DAEMONS.iter().map(|d| format!("kestrel-{d}.service")).chain(["kestrel.target".to_string()]) {
        let text = std::fs::read_to_string(units.join(&name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        if name.ends_with(".service") {
            for key in ["Type=notify", "WatchdogSec=", "Restart=on-failure", "User=kestrel", "RemoveIPC=no", "PrivateTmp=no", "NoNewPrivileges=yes"] {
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
