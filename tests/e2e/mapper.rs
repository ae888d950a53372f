//! The mapper as a real process: points in over shared memory, voxel updates out, the map
//! written on request (`kestrel map save`) and at exit.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use kestrel_tests::*;

/// Reads the map PLY independently of the writer: header, then `n` records of
/// x y z intensity (f32) and count (u32), little-endian.
fn read_map_ply(path: &Path) -> Vec<([f32; 3], f32, u32)> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
    let end = b"end_header\n";
    let header_len = bytes.windows(end.len()).position(|w| w == end).expect("end_header") + end.len();
    let header = String::from_utf8_lossy(&bytes[..header_len]);
    assert!(header.starts_with("ply\nformat binary_little_endian 1.0\n"), "{header}");
    let props: Vec<&str> = header.lines().filter(|l| l.starts_with("property")).collect();
    assert_eq!(
        props,
        ["property float x", "property float y", "property float z", "property float intensity", "property uint count"]
    );
    let n: usize = header
        .lines()
        .find_map(|l| l.strip_prefix("element vertex "))
        .and_then(|n| n.trim().parse().ok())
        .expect("vertex count");
    let body = &bytes[header_len..];
    assert_eq!(body.len(), n * 20, "body size");
    body.chunks_exact(20)
        .map(|r| {
            let f = |i: usize| f32::from_le_bytes(r[i..i + 4].try_into().expect("4 bytes"));
            ([f(0), f(4), f(8)], f(12), u32::from_le_bytes(r[16..20].try_into().expect("4 bytes")))
        })
        .collect()
}

#[test]
fn the_mapper_builds_a_voxel_map_saves_it_on_request_and_at_exit() {
    let dir = scratch_dir("mapper");
    let prefix = unique_prefix("mapper");
    let exit_ply = dir.join("at_exit.ply");
    let config = bus_config(
        &dir,
        &prefix,
        &format!("[mapper]\nvoxel_m = 0.05\nsave_on_exit = \"{}\"\nupdate_interval_ms = 100\n", exit_ply.display()),
    );
    let kestrel = || {
        let mut c = Command::new(bin("kestrel"));
        c.arg("--config").arg(&config);
        c
    };
    let mut mapper = Proc::spawn("mapper", Command::new(bin("kestrel-mapper")).arg("--config").arg(&config));
    let updates = Proc::spawn("echo map", kestrel().args(["echo", "map", "--json"]));
    let mut publisher = Proc::spawn(
        "pub points",
        kestrel().args(["pub", "points", "-n", "60", "--rate", "100", "--points", "500", "--wait-subscribers", "1"]),
    );
    assert!(publisher.wait_timeout(Duration::from_secs(20)).is_some_and(|s| s.success()), "{}", publisher.stderr());

    // Map updates reach a viewer.
    let update = updates.line(Duration::from_secs(10)).unwrap_or_else(|| panic!("no map update: {}", mapper.stderr()));
    let update: serde_json::Value = serde_json::from_str(&update).expect("JSON");
    assert!(update["points"].as_u64().is_some_and(|n| n > 0), "{update}");

    // Saved on request: every published point is in some voxel, each voxel averages
    // points that lie within it.
    let requested = dir.join("requested.ply");
    let saved = wait_for(Duration::from_secs(10), || {
        let (status, out, _) = run(kestrel().args(["map", "save"]).arg(&requested));
        (status.success() && read_map_ply(&requested).iter().map(|v| u64::from(v.2)).sum::<u64>() == 60 * 500)
            .then_some(out)
    });
    assert!(saved.is_some(), "map never held all 30000 points; mapper: {}", mapper.stderr());
    let voxels = read_map_ply(&requested);
    for (p, intensity, _) in &voxels {
        assert!((0.0..=0.6).contains(&p[2]), "z {p:?}");
        let r = (p[0] * p[0] + p[1] * p[1]).sqrt();
        assert!((1.9..=3.7).contains(&r), "a voxel off the room's walls: {p:?}");
        assert_eq!(*intensity, 100.0);
    }

    // Saved again at exit, after SIGTERM.
    mapper.signal(libc::SIGTERM);
    let status = mapper.wait_timeout(Duration::from_secs(5)).expect("mapper exits on SIGTERM");
    assert!(status.success(), "{}", mapper.stderr());
    assert_eq!(read_map_ply(&exit_ply).len(), voxels.len());
}

#[test]
fn map_save_without_a_mapper_says_so() {
    let dir = scratch_dir("mapper_absent");
    let config = bus_config(&dir, &unique_prefix("mapper_absent"), "");
    let (status, _, err) = run(Command::new(bin("kestrel")).arg("--config").arg(&config).args([
        "map",
        "save",
        "x.ply",
        "--timeout",
        "0.5",
    ]));
    assert!(!status.success());
    assert!(err.contains("no answer from kestrel-mapper"), "{err}");
}
