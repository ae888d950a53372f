//! Recording throughput of [`RecordingWriter`]: one second of a typical vehicle (1 kHz IMU,
//! 10 Hz scans of 500 points, a live pose per IMU sample) written to a real file, with each
//! compression and with and without the ROS 2 channels.
//!
//! `cargo bench -p kestrel-recorder --bench writer`; criterion reports the time per simulated
//! second, samples/s (elements) and MiB/s of kestrel payload (bytes).

// criterion_group! and criterion_main! generate undocumented public functions.
#![allow(missing_docs)]

use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use kestrel_recording::{ChannelSelection, Compression, RecordingWriter, WriterOptions};
use kestrel_types::{ImuSample, LidarScan, Pose};

fn scans() -> Vec<Box<LidarScan>> {
    (0..10u64)
        .map(|i| {
            let mut s = LidarScan::boxed();
            s.seq = i;
            s.stamp_ns = i * 100_000_000;
            s.flags = LidarScan::FLAG_INTENSITY_VALID;
            for k in 0..500u32 {
                let a = k as f32 * std::f32::consts::TAU / 500.0;
                s.push(k * 200_000, a, 2.0 + (a * 3.0).sin().abs() + (k % 7) as f32 * 1e-3, (k % 200) as u16);
            }
            s
        })
        .collect()
}

fn one_second(w: &mut RecordingWriter, scans: &[Box<LidarScan>], second: u64, poses: bool) {
    let base = second * 1_000_000_000;
    for i in 0..1000u64 {
        let t = base + i * 1_000_000;
        let mut s =
            ImuSample::new(t, second * 1000 + i, [1e-3 * i as f64, -2e-3, 0.2], [0.01, -0.02, 9.81 + 1e-4 * i as f64]);
        s.temperature_c = 25.0;
        w.write_sample(kestrel_types::IMU_RAW, &s).expect("imu");
        if poses {
            let p = Pose {
                stamp_ns: t,
                seq: s.seq,
                imu_seq: s.seq,
                world_from_body: [1.0, 0.0, 0.0, 0.0],
                position_m: [i as f64 * 1e-3, 0.0, 0.0],
                velocity_m_s: [1.0, 0.0, 0.0],
                source_stamp_ns: t + 50_000,
                motion_state: 1,
                correction_epoch: 0,
            };
            w.write_sample(kestrel_types::POSE_LIVE, &p).expect("pose");
        }
        if i % 100 == 0 {
            let mut scan = scans[(i / 100) as usize].clone();
            scan.stamp_ns = t;
            scan.seq = second * 10 + i / 100;
            w.write_sample(kestrel_types::LIDAR_SCAN, &scan).expect("scan");
        }
    }
}

fn configs() -> [(&'static str, Compression, ChannelSelection, bool); 5] {
    [
        ("zstd_all_channels", Compression::Zstd, ChannelSelection::all(), false),
        ("zstd_lossless_only", Compression::Zstd, ChannelSelection::lossless_only(), false),
        ("lz4_all_channels", Compression::Lz4, ChannelSelection::all(), false),
        ("none_all_channels", Compression::None, ChannelSelection::all(), false),
        ("zstd_all_channels_with_live_pose", Compression::Zstd, ChannelSelection::all(), true),
    ]
}

fn bench(c: &mut Criterion) {
    let scans = scans();
    let dir = std::env::temp_dir().join(format!("kestrel-recorder-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("bench dir");
    let mut group = c.benchmark_group("record_one_second");
    group.measurement_time(Duration::from_secs(8));
    let payload_bytes = 1000 * 112 + 10 * (40 + 500 * 14);
    for (name, compression, channels, poses) in configs() {
        let samples = 1010 + if poses { 1000 } else { 0 };
        let bytes = payload_bytes + if poses { 1000 * 120 } else { 0 };
        group.throughput(Throughput::Elements(samples));
        group.bench_function(format!("{name}/samples"), |b| {
            let path = dir.join(format!("{name}.mcap"));
            let _ = std::fs::remove_file(&path);
            let options = WriterOptions { compression, channels: channels.clone(), ..Default::default() };
            let mut w = RecordingWriter::new(&path, options).expect("create");
            let mut second = 0;
            b.iter(|| {
                one_second(&mut w, &scans, second, poses);
                w.flush().expect("flush");
                second += 1;
            });
            let _ = w.finish();
        });
        group.throughput(Throughput::Bytes(bytes as u64));
        group.bench_function(format!("{name}/payload_bytes"), |b| {
            let path = dir.join(format!("{name}-bytes.mcap"));
            let _ = std::fs::remove_file(&path);
            let options = WriterOptions { compression, channels: channels.clone(), ..Default::default() };
            let mut w = RecordingWriter::new(&path, options).expect("create");
            let mut second = 0;
            b.iter(|| {
                one_second(&mut w, &scans, second, poses);
                w.flush().expect("flush");
                second += 1;
            });
            let _ = w.finish();
        });
    }
    group.finish();
    // File size per recorded second, once per configuration (10 s each).
    for (name, compression, channels, poses) in configs() {
        let path = dir.join(format!("{name}-size.mcap"));
        let _ = std::fs::remove_file(&path);
        let options = WriterOptions { compression, channels, ..Default::default() };
        let mut w = RecordingWriter::new(&path, options).expect("create");
        for second in 0..10 {
            one_second(&mut w, &scans, second, poses);
        }
        let stats = w.finish().expect("finish");
        eprintln!("file size {name}: {:.1} KiB per recorded second", stats.bytes as f64 / 1024.0 / 10.0);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(benches, bench);
criterion_main!(benches);
