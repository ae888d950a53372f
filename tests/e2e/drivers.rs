//! The acquisition daemons through real pseudo-terminals: a test encoder writes a sensor's
//! byte stream (with garbage, corrupt and cut frames mixed in) on the master side, the real
//! `kestrel-lidar` / `kestrel-imu` / `kestrel-range` binary reads the slave side as its serial port, and the
//! test checks what arrives in shared memory: counts, values, gap-free `seq`, and health
//! counters that match the injected faults. Then the port vanishes and comes back.

use std::fs::File;
use std::io::Write;
use std::os::fd::FromRawFd;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use kestrel_drivers::encode::{self, Corrupt};
use kestrel_drivers::witmotion;
use kestrel_drivers::ydlidar::{self, SampleFormat};
use kestrel_runtime::{Bus, Subscriber};
use kestrel_tests::*;
use kestrel_types::{Health, HealthState, ImuFlags, LidarScan};

/// A pseudo-terminal pair: the test writes the master, the daemon opens the slave by path.
struct Pty {
    master: File,
    /// Held open so the line settings stay and bytes queue while the daemon reopens.
    _slave: File,
    path: PathBuf,
}

fn openpty() -> Pty {
    let (mut master, mut slave) = (0, 0);
    let mut name = [0 as libc::c_char; 128];
    // SAFETY: openpty writes two fds and a NUL-terminated name of at most 128 bytes here
    // (Linux names are /dev/pts/N); null termios/winsize pointers are allowed.
    let rc = unsafe { libc::openpty(&mut master, &mut slave, name.as_mut_ptr(), std::ptr::null(), std::ptr::null()) };
    assert_eq!(rc, 0, "openpty: {}", std::io::Error::last_os_error());
    // SAFETY: `slave` is the valid fd openpty just returned; termios is plain data.
    unsafe {
        let mut t: libc::termios = std::mem::zeroed();
        assert_eq!(libc::tcgetattr(slave, &mut t), 0);
        libc::cfmakeraw(&mut t);
        assert_eq!(libc::tcsetattr(slave, libc::TCSANOW, &t), 0);
    }
    // SAFETY: `name` was NUL-terminated by openpty.
    let path = unsafe { std::ffi::CStr::from_ptr(name.as_ptr()) }.to_string_lossy().into_owned();
    // SAFETY: both fds are open and owned by nobody else; File takes ownership.
    let (master, slave) = unsafe { (File::from_raw_fd(master), File::from_raw_fd(slave)) };
    Pty { master, _slave: slave, path: PathBuf::from(path) }
}

impl Pty {
    /// Writes `bytes` in uneven chunks with short pauses, so frames straddle reads.
    fn send(&mut self, bytes: &[u8]) {
        let sizes = [1usize, 7, 64, 333, 1024, 13, 2048];
        let mut at = 0;
        let mut k = 0;
        while at < bytes.len() {
            let n = sizes[k % sizes.len()].min(bytes.len() - at);
            self.master.write_all(&bytes[at..at + n]).expect("write to the pty master");
            at += n;
            k += 1;
            if k % 8 == 0 {
                std::thread::sleep(Duration::from_millis(2));
            }
        }
    }
}

fn daemon(name: &str, config: &Path, source: &str, port: &Path) -> Proc {
    let mut cmd = Command::new(bin(name));
    cmd.arg("--config").arg(config).args(["--source", source, "--port"]).arg(port);
    cmd.env("RUST_LOG", "info");
    Proc::spawn(name, &mut cmd)
}

/// The newest health report, waiting until `pred` holds for one (at most `timeout`).
fn health_where(
    sub: &Subscriber<Health>,
    proc: &Proc,
    timeout: Duration,
    what: &str,
    pred: impl Fn(&Health) -> bool,
) -> Health {
    let mut last = None;
    let found = wait_for(timeout, || {
        while let Ok(Some(s)) = sub.receive() {
            last = Some(*s.payload());
        }
        last.filter(|h| pred(h))
    });
    found.unwrap_or_else(|| panic!("no health report {what}; last {last:?}; daemon stderr:\n{}", proc.stderr()))
}

fn room_mm(device_deg: f64) -> f64 {
    // A 6 m × 4 m room around the sensor, by the sensor's own angle.
    let (s, c) = device_deg.to_radians().sin_cos();
    let tx = if c.abs() > 1e-9 { 3000.0 / c.abs() } else { f64::INFINITY };
    let ty = if s.abs() > 1e-9 { 2000.0 / s.abs() } else { f64::INFINITY };
    tx.min(ty).min(7900.0)
}

struct ScanSeen {
    seq: u64,
    points: usize,
    flags: u32,
    ranges: Vec<f32>,
}

fn drain_scans(sub: &Subscriber<LidarScan>, into: &mut Vec<ScanSeen>) {
    while let Ok(Some(s)) = sub.receive() {
        let p = s.payload();
        into.push(ScanSeen { seq: p.seq, points: p.len(), flags: p.flags, ranges: p.range_m[..p.len()].to_vec() });
    }
}

const POINTS: usize = 500;
const PER_PACKET: usize = 40;

fn revolution() -> Vec<u8> {
    encode::ydlidar_revolution(POINTS, PER_PACKET, SampleFormat::Distance, room_mm)
}

fn zero_packet() -> Vec<u8> {
    encode::ydlidar_packet(true, 0.0, 0.0, &[(0, 0)], SampleFormat::Distance)
}

#[test]
fn ydlidar_revolutions_through_a_pty_arrive_whole_with_faults_counted() {
    let dir = scratch_dir("ydlidar_pty");
    let prefix = unique_prefix("ydlidar_pty");
    let config = bus_config(&dir, &prefix, "[health]\nperiod_ms = 100\n");
    let bus = Bus::new(&format!("test-ydlidar-{}", std::process::id()), &prefix).expect("bus");
    let scans = bus.subscriber(kestrel_types::LIDAR_SCAN).expect("scan subscriber");
    let health = bus.subscriber(kestrel_types::LIDAR_HEALTH).expect("health subscriber");
    let mut pty = openpty();
    let lidar = daemon("kestrel-lidar", &config, "ydlidar", &pty.path);
    health_where(&health, &lidar, Duration::from_secs(20), "with the port open", |h| {
        h.health_state() != Some(HealthState::Disconnected)
    });

    let rev = revolution();
    let packet = encode::ydlidar_packet(false, 100.0, 110.0, &[(0, 8000); 40], SampleFormat::Distance);
    let avoid = [0xAA, 0xA5];
    let mut c = Corrupt::new();
    c.frame(&ydlidar::START_HEADER).garbage(100, 1, &avoid);
    for r in 0..20 {
        c.frame(&rev);
        match r {
            4 => {
                c.bad_checksum(&packet);
            }
            9 => {
                c.garbage(333, 2, &avoid);
            }
            14 => {
                c.truncated(&packet, 30);
            }
            _ => {}
        }
    }
    c.frame(&zero_packet());
    pty.send(&c.bytes);

    let packets_sent = 20 * (1 + POINTS.div_ceil(PER_PACKET)) as u64 + 1;
    let h =
        health_where(&health, &lidar, Duration::from_secs(20), "with every packet", |h| h.frames_ok >= packets_sent);
    let mut seen = Vec::new();
    assert!(
        wait_for(Duration::from_secs(5), || {
            drain_scans(&scans, &mut seen);
            (seen.len() >= 20).then_some(())
        })
        .is_some(),
        "{} scans; stderr:\n{}",
        seen.len(),
        lidar.stderr()
    );

    assert_eq!(h.frames_ok, packets_sent, "{h:?}");
    // The flipped checksum and the cut packet (which swallows the next packet's start).
    assert_eq!(h.checksum_errors, 2, "{h:?}");
    // Leading garbage, the bad packet, the middle garbage, the cut packet.
    assert_eq!(h.resyncs, 4, "{h:?}");
    assert_eq!(h.reconnects, 0);
    assert_eq!(h.source_name(), format!("ydlidar:{}", pty.path.display()));

    assert_eq!(seen.len(), 20, "one scan per revolution");
    for (i, s) in seen.iter().enumerate() {
        assert_eq!(s.seq, i as u64, "seq without gaps");
        assert_eq!(s.points, POINTS + 1, "zero-packet point plus {POINTS} samples");
        // Revolutions whose tail held a fault are flagged; the others are whole.
        let faulty = matches!(i, 4 | 9 | 14);
        assert_eq!(s.flags & LidarScan::FLAG_INCOMPLETE != 0, faulty, "scan {i} flags {:#x}", s.flags);
        for k in 0..POINTS {
            let want = room_mm(k as f64 * 360.0 / POINTS as f64) / 1000.0;
            assert!(
                (f64::from(s.ranges[k + 1]) - want).abs() < 0.001,
                "scan {i} point {k}: {} vs {want}",
                s.ranges[k + 1]
            );
        }
    }
    assert_eq!(scans.gap_stats().missed, 0);
}

#[test]
fn the_lidar_daemon_survives_its_port_vanishing_and_reconnects_when_it_returns() {
    let dir = scratch_dir("vanish");
    let prefix = unique_prefix("vanish");
    let config = bus_config(&dir, &prefix, "[health]\nperiod_ms = 100\n");
    let bus = Bus::new(&format!("test-vanish-{}", std::process::id()), &prefix).expect("bus");
    let scans = bus.subscriber(kestrel_types::LIDAR_SCAN).expect("scan subscriber");
    let health = bus.subscriber(kestrel_types::LIDAR_HEALTH).expect("health subscriber");
    // The daemon opens a stable name, as /dev/serial/by-id links are, that points at
    // whichever pty is the device now.
    let link = dir.join("ttyLIDAR");
    let mut pty = openpty();
    std::os::unix::fs::symlink(&pty.path, &link).expect("symlink");
    let mut lidar = daemon("kestrel-lidar", &config, "ydlidar", &link);
    health_where(&health, &lidar, Duration::from_secs(20), "with the port open", |h| {
        h.health_state() != Some(HealthState::Disconnected)
    });

    let mut first = Vec::new();
    for _ in 0..3 {
        first.extend(revolution());
    }
    first.extend(zero_packet());
    pty.send(&first);
    let mut seen = Vec::new();
    assert!(
        wait_for(Duration::from_secs(10), || {
            drain_scans(&scans, &mut seen);
            (seen.len() >= 3).then_some(())
        })
        .is_some(),
        "stderr:\n{}",
        lidar.stderr()
    );

    // Unplug: the device disappears, its name too.
    drop(pty);
    std::fs::remove_file(&link).expect("unlink");
    let h = health_where(&health, &lidar, Duration::from_secs(20), "disconnected", |h| {
        h.health_state() == Some(HealthState::Disconnected)
    });
    assert_eq!(h.reconnects, 0);
    std::thread::sleep(Duration::from_millis(500));
    assert!(lidar.child.try_wait().expect("try_wait").is_none(), "the daemon exited: {}", lidar.stderr());

    // Replug: a new pty under the same name.
    let mut pty = openpty();
    std::os::unix::fs::symlink(&pty.path, &link).expect("symlink");
    health_where(&health, &lidar, Duration::from_secs(20), "reconnected", |h| {
        h.reconnects >= 1 && h.health_state() != Some(HealthState::Disconnected)
    });
    let mut second = Vec::new();
    for _ in 0..3 {
        second.extend(revolution());
    }
    second.extend(zero_packet());
    pty.send(&second);
    assert!(
        wait_for(Duration::from_secs(10), || {
            drain_scans(&scans, &mut seen);
            (seen.len() >= 7).then_some(())
        })
        .is_some(),
        "{} scans; stderr:\n{}",
        seen.len(),
        lidar.stderr()
    );
    let seqs: Vec<u64> = seen.iter().map(|s| s.seq).collect();
    assert_eq!(seqs, (0..7).collect::<Vec<u64>>());
    // The revolution the unplug cut (the one point of the last zero packet) was handed out
    // at once, flagged; the ones after the replug are whole.
    assert_eq!((seen[3].points, seen[3].flags & LidarScan::FLAG_INCOMPLETE != 0), (1, true));
    assert!(
        seen[..3].iter().chain(&seen[4..]).all(|s| s.points == POINTS + 1 && s.flags & LidarScan::FLAG_INCOMPLETE == 0)
    );
    let stderr = lidar.stderr();
    assert!(stderr.contains("reopen"), "{stderr}");
    lidar.signal(libc::SIGTERM);
    assert!(lidar.wait_timeout(Duration::from_secs(10)).is_some_and(|s| s.success()), "{}", lidar.stderr());
}

#[test]
fn witmotion_samples_through_a_pty_arrive_paired_in_si_units_with_faults_counted() {
    let dir = scratch_dir("witmotion_pty");
    let prefix = unique_prefix("witmotion_pty");
    let config = bus_config(&dir, &prefix, "[health]\nperiod_ms = 100\n");
    let bus = Bus::new(&format!("test-witmotion-{}", std::process::id()), &prefix).expect("bus");
    let samples = bus.subscriber(kestrel_types::IMU_RAW).expect("imu subscriber");
    let health = bus.subscriber(kestrel_types::IMU_HEALTH).expect("health subscriber");
    let mut pty = openpty();
    let imu = daemon("kestrel-imu", &config, "witmotion", &pty.path);
    health_where(&health, &imu, Duration::from_secs(20), "with the port open", |h| {
        h.health_state() != Some(HealthState::Disconnected)
    });

    let n = 300i16;
    let angle = encode::witmotion_frame(0x53, [1, 2, 3, 4]);
    let mut c = Corrupt::new();
    for i in 0..n {
        c.frame(&encode::witmotion_frame(witmotion::ACCEL, [i, -i, 2048 + i, 2500]));
        c.frame(&encode::witmotion_frame(witmotion::GYRO, [3 * i, 0, -7 * i, 0]));
        match i {
            50 => {
                c.garbage(77, 3, &[0x55]);
            }
            100 => {
                c.bad_checksum(&angle);
            }
            150 => {
                // Cut: swallows the start of the next acceleration frame, which is still
                // found one byte later.
                c.truncated(&angle, 5);
            }
            _ => {
                c.frame(&angle);
            }
        }
    }
    pty.send(&c.bytes);

    let h = health_where(&health, &imu, Duration::from_secs(20), "with every frame", |h| h.frames_ok >= 2 * n as u64);
    let mut got = Vec::new();
    assert!(
        wait_for(Duration::from_secs(5), || {
            let _ = samples.drain(|s| got.push(*s));
            (got.len() >= n as usize).then_some(())
        })
        .is_some(),
        "{} samples; stderr:\n{}",
        got.len(),
        imu.stderr()
    );
    assert_eq!(h.frames_ok, 2 * n as u64, "{h:?}");
    assert_eq!(h.checksum_errors, 2, "{h:?}");
    assert_eq!(h.resyncs, 3, "{h:?}");
    assert_eq!(got.len(), n as usize);
    let g = 9.80665;
    for (i, s) in got.iter().enumerate() {
        assert_eq!(s.seq, i as u64);
        assert!(s.has(ImuFlags::ACCEL_VALID | ImuFlags::GYRO_VALID), "sample {i} unpaired: {:#x}", s.flags);
        let fi = i as f64;
        assert!((s.accel_m_s2[2] - (2048.0 + fi) / 32768.0 * 16.0 * g).abs() < 1e-9, "sample {i}");
        assert!((s.accel_m_s2[1] + fi / 32768.0 * 16.0 * g).abs() < 1e-9);
        assert!((s.gyro_rad_s[2] + (7.0 * fi / 32768.0 * 2000.0).to_radians()).abs() < 1e-9);
        assert!((s.temperature_c - 25.0).abs() < 1e-9);
        assert!(s.stamp_ns > 0);
    }
    // Host stamps never go back.
    assert!(got.windows(2).all(|w| w[1].stamp_ns >= w[0].stamp_ns));
    assert_eq!(samples.gap_stats().missed, 0);
}

#[test]
fn ld06_revolutions_through_a_pty_end_at_the_angle_wrap() {
    let dir = scratch_dir("ld06_pty");
    let prefix = unique_prefix("ld06_pty");
    let config = bus_config(&dir, &prefix, "[health]\nperiod_ms = 100\n");
    let bus = Bus::new(&format!("test-ld06-{}", std::process::id()), &prefix).expect("bus");
    let scans = bus.subscriber(kestrel_types::LIDAR_SCAN).expect("scan subscriber");
    let health = bus.subscriber(kestrel_types::LIDAR_HEALTH).expect("health subscriber");
    let mut pty = openpty();
    let lidar = daemon("kestrel-lidar", &config, "ld06", &pty.path);
    health_where(&health, &lidar, Duration::from_secs(20), "with the port open", |h| {
        h.health_state() != Some(HealthState::Disconnected)
    });

    // 11 revolutions of 38 frames (456 points); a corrupt frame in the 5th.
    let bad = encode::ld06_frame(3600, 100, &[(500, 10); 12], 1000, 5);
    let mut c = Corrupt::new();
    for r in 0..11u64 {
        c.frame(&encode::ld06_revolution(38, r * 100, |a| 1000.0 + 2.0 * a));
        if r == 4 {
            c.bad_checksum(&bad);
        }
    }
    pty.send(&c.bytes);
    let h = health_where(&health, &lidar, Duration::from_secs(20), "with every frame", |h| h.frames_ok >= 11 * 38);
    assert_eq!((h.frames_ok, h.checksum_errors, h.resyncs), (11 * 38, 1, 1), "{h:?}");
    let mut seen = Vec::new();
    assert!(
        wait_for(Duration::from_secs(5), || {
            drain_scans(&scans, &mut seen);
            (seen.len() >= 10).then_some(())
        })
        .is_some(),
        "{} scans; stderr:\n{}",
        seen.len(),
        lidar.stderr()
    );
    // The 11th revolution ends only when a 12th begins.
    assert_eq!(seen.len(), 10);
    for (i, s) in seen.iter().enumerate() {
        assert_eq!(s.seq, i as u64);
        assert_eq!(s.points, 456);
        // Without a start mark the first revolution cannot be known to be whole; the 5th
        // lost a frame.
        assert_eq!(s.flags & LidarScan::FLAG_INCOMPLETE != 0, i == 0 || i == 4, "scan {i}");
        assert!((s.ranges[0] - 1.0).abs() < 0.002, "{}", s.ranges[0]);
    }
}

#[test]
fn tfmini_distances_through_a_pty_arrive_in_metres_with_weak_returns_flagged_and_faults_counted() {
    let dir = scratch_dir("tfmini_pty");
    let prefix = unique_prefix("tfmini_pty");
    let config = bus_config(&dir, &prefix, "[health]\nperiod_ms = 100\n");
    let bus = Bus::new(&format!("test-tfmini-{}", std::process::id()), &prefix).expect("bus");
    let ranges = bus.subscriber(kestrel_types::RANGE_DOWN).expect("range subscriber");
    let health = bus.subscriber(kestrel_types::RANGE_HEALTH).expect("health subscriber");
    let mut pty = openpty();
    let range = daemon("kestrel-range", &config, "tfmini", &pty.path);
    health_where(&health, &range, Duration::from_secs(20), "with the port open", |h| {
        h.health_state() != Some(HealthState::Disconnected)
    });

    // 400 frames of a climb from 0.3 m, 1 cm a frame; every 50th weak (strength 40); garbage
    // after the 100th, a corrupt frame after the 200th, a cut one after the 300th.
    let n = 400u16;
    let mut c = Corrupt::new();
    for i in 0..n {
        let strength = if i % 50 == 49 { 40 } else { 1500 };
        c.frame(&encode::tfmini_frame(30 + i, strength, 2248));
        match i {
            100 => {
                c.garbage(41, 5, &[0x59]);
            }
            200 => {
                c.bad_checksum(&encode::tfmini_frame(999, 1500, 2248));
            }
            300 => {
                c.truncated(&encode::tfmini_frame(999, 1500, 2248), 6);
            }
            _ => {}
        }
    }
    pty.send(&c.bytes);
    let h = health_where(&health, &range, Duration::from_secs(20), "with every frame", |h| h.frames_ok >= n as u64);
    let mut got = Vec::new();
    assert!(
        wait_for(Duration::from_secs(5), || {
            let _ = ranges.drain(|s| got.push(*s));
            (got.len() >= n as usize).then_some(())
        })
        .is_some(),
        "{} distances; stderr:\n{}",
        got.len(),
        range.stderr()
    );
    assert_eq!(h.frames_ok, n as u64, "{h:?}");
    // The corrupt frame and the cut one (its checksum taken over the next frame's start,
    // which is still found two bytes on).
    assert_eq!(h.checksum_errors, 2, "{h:?}");
    assert_eq!(got.len(), n as usize);
    for (i, s) in got.iter().enumerate() {
        assert_eq!(s.seq, i as u64);
        assert!((f64::from(s.distance_m) - (0.30 + 0.01 * i as f64)).abs() < 1e-6, "{i}: {s:?}");
        assert_eq!(s.is_valid(), i % 50 != 49, "{i}: {s:?}");
        assert_eq!((s.min_range_m, s.max_range_m), (0.1, 12.0));
        assert!(s.stamp_ns > 0);
    }
    assert!(got.windows(2).all(|w| w[1].stamp_ns >= w[0].stamp_ns));
    assert_eq!(ranges.gap_stats().missed, 0);
}

#[test]
fn mavlink_highres_imu_through_a_pty_among_other_messages() {
    use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};
    let dir = scratch_dir("mavlink_pty");
    let prefix = unique_prefix("mavlink_pty");
    let config = bus_config(&dir, &prefix, "[health]\nperiod_ms = 100\n");
    let bus = Bus::new(&format!("test-mavlink-{}", std::process::id()), &prefix).expect("bus");
    let samples = bus.subscriber(kestrel_types::IMU_RAW).expect("imu subscriber");
    let health = bus.subscriber(kestrel_types::IMU_HEALTH).expect("health subscriber");
    let mut pty = openpty();
    let imu = daemon("kestrel-imu", &config, "mavlink", &pty.path);
    health_where(&health, &imu, Duration::from_secs(20), "with the port open", |h| {
        h.health_state() != Some(HealthState::Disconnected)
    });

    let n = 500u64;
    let mut c = Corrupt::new();
    for i in 0..n {
        let msg = MavMessage::HIGHRES_IMU(apm::HIGHRES_IMU_DATA {
            time_usec: 1_000_000 + 5000 * i,
            xacc: 0.01 * i as f32,
            zacc: -9.81,
            zgyro: 0.001 * i as f32,
            temperature: 40.0,
            ..Default::default()
        });
        c.frame(&encode::mavlink_v2(&msg, i as u8));
        if i % 10 == 0 {
            c.frame(&encode::mavlink_v2(&MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA::default()), i as u8));
        }
        if i == 250 {
            c.garbage(64, 7, &[0xFD, 0xFE]);
        }
    }
    pty.send(&c.bytes);
    let h = health_where(&health, &imu, Duration::from_secs(20), "with every sample", |h| h.frames_ok >= n);
    assert_eq!((h.frames_ok, h.checksum_errors, h.resyncs), (n, 0, 1), "{h:?}");
    let mut got = Vec::new();
    assert!(
        wait_for(Duration::from_secs(5), || {
            let _ = samples.drain(|s| got.push(*s));
            (got.len() >= n as usize).then_some(())
        })
        .is_some(),
        "{} samples; stderr:\n{}",
        got.len(),
        imu.stderr()
    );
    for (i, s) in got.iter().enumerate() {
        assert_eq!(s.seq, i as u64);
        assert_eq!(s.device_stamp_ns, (1_000_000 + 5000 * i as u64) * 1000);
        assert!((s.accel_m_s2[0] - f64::from(0.01 * i as f32)).abs() < 1e-9);
        assert!((s.accel_m_s2[2] + 9.81).abs() < 1e-5);
    }
}

#[test]
fn a_missing_phidgets_board_is_reported_disconnected_and_the_daemon_keeps_running() {
    let dir = scratch_dir("phidgets_absent");
    let prefix = unique_prefix("phidgets_absent");
    let config = bus_config(&dir, &prefix, "[health]\nperiod_ms = 100\n");
    let bus = Bus::new(&format!("test-phidgets-{}", std::process::id()), &prefix).expect("bus");
    let health = bus.subscriber(kestrel_types::IMU_HEALTH).expect("health subscriber");
    // No Spatial 1044 is attached to a test machine: the daemon must wait for one.
    let mut imu = daemon("kestrel-imu", &config, "phidgets", Path::new("/dev/null"));
    let h = health_where(&health, &imu, Duration::from_secs(20), "disconnected", |h| {
        h.health_state() == Some(HealthState::Disconnected) && h.seq >= 5
    });
    assert_eq!(h.frames_ok, 0);
    assert_eq!(h.source_name(), "phidgets:usb");
    assert!(imu.child.try_wait().expect("try_wait").is_none(), "{}", imu.stderr());
    imu.signal(libc::SIGTERM);
    assert!(imu.wait_timeout(Duration::from_secs(10)).is_some_and(|s| s.success()), "{}", imu.stderr());
    // The absence is logged once, not once per retry.
    let stderr = imu.stderr();
    assert_eq!(stderr.matches("retrying with backoff").count(), 1, "{stderr}");
}

#[test]
fn kestrel_decode_turns_a_garbled_capture_into_revolutions_and_counts() {
    let dir = scratch_dir("decode");
    let mut c = Corrupt::new();
    c.frame(&ydlidar::START_HEADER).garbage(40, 5, &[0xAA, 0xA5]);
    for _ in 0..5 {
        c.frame(&revolution());
    }
    c.bad_checksum(&zero_packet()).frame(&zero_packet());
    let capture = dir.join("capture.bin");
    std::fs::write(&capture, &c.bytes).expect("write capture");
    let (status, stdout, stderr) =
        run(Command::new(bin("kestrel")).args(["decode", "--format", "ydlidar"]).arg(&capture));
    assert!(status.success(), "{stderr}");
    let lines: Vec<serde_json::Value> = stdout.lines().map(|l| serde_json::from_str(l).expect("JSON line")).collect();
    let (summary, revs) = lines.split_last().expect("a summary line");
    assert_eq!(summary["summary"], true);
    assert_eq!(summary["packets"], 5 * 14 + 1);
    assert_eq!(summary["checksum_errors"], 1);
    assert_eq!(summary["resyncs"], 2);
    assert_eq!(summary["other_frames"], 1, "the start-up header");
    // 5 revolutions, then the last zero packet's point, handed out at the end as incomplete.
    assert_eq!(revs.len(), 6);
    for (i, r) in revs[..5].iter().enumerate() {
        assert_eq!(r["seq"], i as u64);
        assert_eq!(r["points"], POINTS as u64 + 1);
        assert_eq!(r["valid"], POINTS as u64);
        assert!((r["min_range_m"].as_f64().expect("min") - 2.0).abs() < 0.001);
        // Towards the room's corners, sqrt(3² + 2²) m; the nearest sample is 0.15° off it.
        let max = r["max_range_m"].as_f64().expect("max");
        assert!(max > 3.58 && max <= 13f64.sqrt(), "{max}");
    }
    assert_eq!(revs[4]["incomplete"], true, "the bad zero packet came after it");
    // Garbage only: counted, no revolutions, success.
    std::fs::write(&capture, vec![0x5Au8; 10_000]).expect("write");
    let (status, stdout, _) = run(Command::new(bin("kestrel")).args(["decode", "--format", "ld06"]).arg(&capture));
    assert!(status.success());
    let summary: serde_json::Value = serde_json::from_str(stdout.lines().last().expect("summary")).expect("JSON");
    assert_eq!((summary["bytes_skipped"].as_u64(), summary["revolutions"].as_u64()), (Some(10_000), Some(0)));
}

#[test]
fn kestrel_decode_reads_a_tfmini_capture() {
    let dir = scratch_dir("decode_tfmini");
    let mut c = Corrupt::new();
    c.frame(&encode::tfmini_frame(250, 800, 2248)).garbage(13, 2, &[0x59]).frame(&encode::tfmini_frame(251, 30, 2248));
    let capture = dir.join("capture.bin");
    std::fs::write(&capture, &c.bytes).expect("write capture");
    let (status, stdout, stderr) =
        run(Command::new(bin("kestrel")).args(["decode", "--format", "tfmini"]).arg(&capture));
    assert!(status.success(), "{stderr}");
    let lines: Vec<serde_json::Value> = stdout.lines().map(|l| serde_json::from_str(l).expect("JSON line")).collect();
    let (summary, distances) = lines.split_last().expect("a summary line");
    assert_eq!(
        (summary["packets"].as_u64(), summary["resyncs"].as_u64(), summary["samples"].as_u64()),
        (Some(2), Some(1), Some(2))
    );
    assert_eq!((distances[0]["distance_m"].as_f64(), distances[0]["valid"].as_bool()), (Some(2.5), Some(true)));
    assert_eq!(distances[1]["valid"].as_bool(), Some(false), "strength 30 is below the sensor's 100");
}

/// Regression: a telemetry log decoded as `--format mavlink` reported 268 checksum errors
/// and 287 611 skipped bytes (the records' 8-byte receive times taken for garbage);
/// `--format tlog` reads every record and stamps the samples with those times.
#[test]
fn decode_reads_a_real_telemetry_log_record_by_record() {
    let log = kestrel_tests::data_dir().join("mavlink_tlog/ardusub_bluerov2_small.tlog");
    let (status, stdout, stderr) = run(Command::new(bin("kestrel")).args(["decode", "--format", "tlog"]).arg(&log));
    assert!(status.success(), "{stderr}");
    let lines: Vec<serde_json::Value> = stdout.lines().map(|l| serde_json::from_str(l).expect("JSON line")).collect();
    let summary = lines.last().expect("summary");
    assert_eq!(summary["records"], 35_912);
    assert_eq!((summary["bytes_skipped"].as_u64(), summary["checksum_errors"].as_u64()), (Some(315), Some(4)));
    assert_eq!(summary["samples"], 528);
    assert_eq!(lines[0]["stamp_ns"], 1_683_220_541_055_000_000u64);
    // And as a recording, stamped with the same times.
    let dir = scratch_dir("tlog");
    let out = dir.join("rov.mcap");
    let (status, stdout, stderr) = run(Command::new(bin("kestrel")).arg("import").arg(&log).arg(&out));
    assert!(status.success(), "{stderr}");
    assert!(stdout.contains("35912 records") && stdout.contains("528 IMU samples"), "{stdout}");
    let (status, stdout, stderr) = run(Command::new(bin("kestrel")).arg("info").arg(&out));
    assert!(status.success(), "{stderr}");
    assert!(stdout.contains("log time 1683220541.055000"), "{stdout}");
}
