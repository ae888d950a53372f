//! Writer and reader together, on real files: round trips, log-time order, crashed files,
//! cut and damaged files.

use std::path::PathBuf;

use kestrel_recording::{
    ChannelSelection, Compression, ReadError, Recording, RecordingInfo, RecordingWriter, Sample, WriterOptions,
};
use kestrel_types::*;

/// A recording's path in a fresh directory, removed with the directory.
fn scratch() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().expect("scratch dir");
    let path = dir.path().join("rec.mcap");
    (dir, path)
}

fn imu(i: u64) -> ImuSample {
    ImuSample::new(1_000_000_000 + i * 1_000_000, i, [0.01 * i as f64, 0.0, 0.2], [0.0, 0.1, 9.81])
}

fn scan(i: u64) -> Box<LidarScan> {
    let mut s = LidarScan::boxed();
    s.seq = i;
    s.stamp_ns = 1_000_000_000 + i * 100_000_000;
    s.flags = LidarScan::FLAG_INTENSITY_VALID;
    for k in 0..450u32 {
        s.push(k * 200_000, k as f32 * 0.0139, if k % 7 == 0 { 0.0 } else { 1.0 + k as f32 * 0.01 }, k as u16);
    }
    s
}

/// 2 s of 1 kHz IMU, 10 Hz scans, live poses, a corrected chunk, points, motion, health.
fn write_all(path: &PathBuf, options: WriterOptions) -> Vec<(Topic, Sample)> {
    let mut w = RecordingWriter::new(path, options).expect("create");
    let mut written = Vec::new();
    for i in 0..2000u64 {
        let s = imu(i);
        w.write_sample(kestrel_types::IMU_RAW, &s).expect("imu");
        written.push((Topic::ImuRaw, Sample::ImuRaw(s)));
        let pose = Pose {
            stamp_ns: s.stamp_ns,
            seq: i,
            imu_seq: i,
            world_from_body: [1.0, 0.0, 0.0, 0.0],
            position_m: [i as f64 * 1e-3, 0.0, 0.0],
            velocity_m_s: [1.0, 0.0, 0.0],
            source_stamp_ns: 0,
            motion_state: 1,
            correction_epoch: 0,
        };
        w.write_sample(kestrel_types::POSE_LIVE, &pose).expect("pose");
        written.push((Topic::PoseLive, Sample::PoseLive(pose)));
        if i % 100 == 0 {
            let sc = scan(i / 100);
            w.write_sample(kestrel_types::LIDAR_SCAN, &sc).expect("scan");
            written.push((Topic::LidarScan, Sample::LidarScan(sc)));
        }
    }
    let poses: Vec<Pose> = (0..5)
        .map(|k| Pose {
            stamp_ns: 1_000_000_000 + k,
            seq: k,
            world_from_body: [1.0, 0.0, 0.0, 0.0],
            ..unsafe_zero_pose()
        })
        .collect();
    let header = PoseChunkHeader {
        seq: 0,
        first_stamp_ns: 1_000_000_000,
        last_stamp_ns: 2_999_000_000,
        pose_count: 5,
        correction_epoch: 1,
        chunk_index: 0,
        chunk_count: 1,
    };
    w.write_chunk(kestrel_types::POSE_CORRECTED, &header, &poses).expect("corrected");
    written.push((Topic::PoseCorrected, kestrel_types::POSE_CORRECTED.own(header, poses)));
    let points: Vec<WorldPoint> =
        (0..100).map(|k| WorldPoint { position_m: [k as f32, 1.0, 2.0], intensity: 3.0 }).collect();
    let ph = PointChunkHeader {
        seq: 0,
        first_stamp_ns: 2_999_000_000,
        last_stamp_ns: 2_999_000_001,
        scan_seq: 3,
        frame: 1,
        point_count: 100,
        correction_epoch: 1,
        voxel_um: 0,
    };
    w.write_chunk(kestrel_types::POINTS, &ph, &points).expect("points");
    written.push((Topic::Points, kestrel_types::POINTS.own(ph, points)));
    let mut health = Health::new("ydlidar:/dev/ttyUSB0");
    health.stamp_ns = 2_999_000_002;
    w.write_sample(kestrel_types::LIDAR_HEALTH, &health).expect("health");
    written.push((Topic::LidarHealth, Sample::LidarHealth(health)));
    w.finish().expect("finish");
    written
}

fn unsafe_zero_pose() -> Pose {
    Pose {
        stamp_ns: 0,
        seq: 0,
        imu_seq: 0,
        world_from_body: [1.0, 0.0, 0.0, 0.0],
        position_m: [0.0; 3],
        velocity_m_s: [0.0; 3],
        source_stamp_ns: 0,
        motion_state: 0,
        correction_epoch: 0,
    }
}

#[test]
fn every_topic_round_trips_in_log_time_order() {
    for compression in [Compression::Zstd, Compression::Lz4, Compression::None] {
        let (_dir, path) = scratch();
        let options = WriterOptions { compression, chunk_bytes: 64 * 1024, ..Default::default() };
        let mut written = write_all(&path, options);
        let rec = Recording::open(&path).expect("open");
        assert!(rec.is_finished());
        let read: Vec<_> = rec.messages().expect("messages").collect::<Result<_, _>>().expect("all decode");
        assert_eq!(read.len(), written.len());
        for w in read.windows(2) {
            assert!(w[0].log_time_ns <= w[1].log_time_ns, "log-time order");
        }
        // Same multiset: compare per topic in seq order.
        written.sort_by_key(|(t, s)| (*t, s.seq(), s.stamp_ns()));
        let mut got: Vec<_> = read.into_iter().map(|m| (m.topic, m.sample)).collect();
        got.sort_by_key(|(t, s)| (*t, s.seq(), s.stamp_ns()));
        assert!(got == written, "{compression:?}: samples differ");
        let info = RecordingInfo::scan(&rec).expect("info");
        assert!(info.error.is_none());
        let imu = &info.channels["/kestrel/imu/raw"];
        assert_eq!(imu.messages, 2000);
        assert_eq!(imu.seq_gaps.map(|g| g.missed), Some(0));
        assert_eq!(info.channels["/imu/raw"].schema, "sensor_msgs/msg/Imu");
        assert_eq!(info.channels["/pose/corrected"].messages, 5, "one PoseStamped per corrected pose");
        assert!(!info.channels.contains_key("/lidar/health"), "health has no ROS 2 channel");
    }
}

#[test]
fn messages_written_out_of_order_come_back_in_log_time_order() {
    let (_dir, path) = scratch();
    let mut w = RecordingWriter::new(&path, WriterOptions { chunk_bytes: 4096, ..Default::default() }).expect("create");
    for i in (0..500u64).rev() {
        w.write_sample(kestrel_types::IMU_RAW, &imu(i)).expect("imu");
    }
    w.finish().expect("finish");
    let rec = Recording::open(&path).expect("open");
    let seqs: Vec<u64> = rec.messages().expect("messages").map(|m| m.expect("decodes").sample.seq()).collect();
    assert_eq!(seqs, (0..500).collect::<Vec<_>>());
}

#[test]
fn a_crashed_writer_leaves_every_flushed_sample_readable() {
    let (_dir, path) = scratch();
    let options = WriterOptions { channels: ChannelSelection::lossless_only(), ..Default::default() };
    let mut w = RecordingWriter::new(&path, options).expect("create");
    for i in 0..1500 {
        w.write_sample(kestrel_types::IMU_RAW, &imu(i)).expect("imu");
        if i == 999 {
            w.flush().expect("flush");
        }
    }
    // A crash: no finish, no summary, the open chunk never reaches the file.
    std::mem::forget(w);
    let rec = Recording::open(&path).expect("open");
    assert!(!rec.is_finished());
    let mut ok = 0;
    let mut end = None;
    for m in rec.messages().expect("messages") {
        match m {
            Ok(m) => {
                assert_eq!(m.sample.seq(), ok);
                ok += 1;
            }
            Err(e) => end = Some(e),
        }
    }
    assert_eq!(ok, 1000);
    assert!(matches!(end, Some(ReadError::Truncated { messages: 1000, .. })), "{end:?}");
}

#[test]
fn cut_and_damaged_files_give_errors_not_panics() {
    let (_dir, path) = scratch();
    write_all(&path, WriterOptions { chunk_bytes: 32 * 1024, ..Default::default() });
    let bytes = std::fs::read(&path).expect("read");
    let total = Recording::open(&path).expect("open").messages().expect("m").count();
    let damaged = path.with_file_name("damaged.mcap");
    // Cuts anywhere: what is read is a prefix, and the end is an error unless the cut left
    // the whole data section (then only the summary is missing, which is also reported).
    for cut in (9..bytes.len()).step_by(bytes.len() / 97 + 1) {
        std::fs::write(&damaged, &bytes[..cut]).expect("write");
        let rec = match Recording::open(&damaged) {
            Ok(r) => r,
            Err(e) => panic!("cut at {cut}: open failed: {e}"),
        };
        let items: Vec<_> = rec.messages().expect("messages").collect();
        let oks = items.iter().filter(|m| m.is_ok()).count();
        assert!(oks <= total);
        assert!(matches!(items.last(), Some(Err(_))), "cut at {cut} of {}: no error reported", bytes.len());
    }
    // Flipped bytes: an error or (if only summary bytes changed) a full read, never a panic.
    for at in (16..bytes.len()).step_by(bytes.len() / 61 + 1) {
        let mut b = bytes.clone();
        b[at] ^= 0x5a;
        std::fs::write(&damaged, &b).expect("write");
        if let Ok(rec) = Recording::open(&damaged)
            && let Ok(messages) = rec.messages()
        {
            let _ = messages.count();
            let _ = RecordingInfo::scan(&rec);
        }
    }
    std::fs::write(&damaged, b"not an mcap file at all").expect("write");
    assert!(matches!(Recording::open(&damaged), Err(ReadError::NotMcap { .. })));
    std::fs::write(&damaged, b"").expect("write");
    assert!(matches!(Recording::open(&damaged), Err(ReadError::NotMcap { .. })));
}

#[test]
fn the_writer_never_overwrites_a_recording() {
    let (_dir, path) = scratch();
    let mut w = RecordingWriter::new(&path, WriterOptions::default()).expect("create");
    w.write_sample(kestrel_types::IMU_RAW, &imu(0)).expect("imu");
    w.finish().expect("finish");
    assert!(RecordingWriter::new(&path, WriterOptions::default()).is_err(), "never overwrites a recording");
}

#[test]
fn a_file_smaller_than_its_uncompressed_chunk_reads() {
    // Regression: the record-length limit was the file size, which a well-compressed chunk
    // exceeds once decompressed.
    let (_dir, path) = scratch();
    let mut w = RecordingWriter::new(&path, WriterOptions::default()).expect("create");
    for i in 0..3000 {
        w.write_sample(kestrel_types::IMU_RAW, &imu(i)).expect("imu");
    }
    w.finish().expect("finish");
    let rec = Recording::open(&path).expect("open");
    assert_eq!(rec.messages().expect("messages").filter(|m| m.is_ok()).count(), 3000);
}

#[test]
fn a_crashed_file_is_recovered_with_its_summary_and_every_complete_message() {
    let (_dir, path) = scratch();
    let mut w = RecordingWriter::new(&path, WriterOptions::default()).expect("create");
    for i in 0..1200 {
        w.write_sample(kestrel_types::IMU_RAW, &imu(i)).expect("imu");
        if i == 999 {
            w.flush().expect("flush");
        }
    }
    // What a killed recorder leaves: the file as it is on disk now, without its writer.
    let dir = path.parent().expect("dir").join("recover-crashed");
    std::fs::create_dir_all(&dir).expect("dir");
    let crashed = dir.join("crashed.mcap");
    std::fs::copy(&path, &crashed).expect("copy");
    drop(w);
    let path = crashed;
    assert_eq!(kestrel_recording::recover::unfinished_in(&dir), vec![path.clone()]);
    let r = kestrel_recording::recover::recover(&path).expect("recovers");
    // 1000 samples on two channels (lossless + ROS 2).
    assert_eq!(r.messages, 2000);
    assert!(r.cut.is_some_and(|e| e.is_truncated()));
    let rec = Recording::open(&path).expect("open");
    assert!(rec.is_finished());
    let seqs: Vec<u64> = rec.messages().expect("messages").map(|m| m.expect("decodes").sample.seq()).collect();
    assert_eq!(seqs, (0..1000).collect::<Vec<_>>());
    assert!(kestrel_recording::recover::unfinished_in(&dir).is_empty());
    // A finished file is left alone.
    assert_eq!(kestrel_recording::recover::recover(&path).expect("no-op").messages, 0);
}

#[test]
fn a_recording_being_written_is_never_recovered_under_its_writer() {
    // Regression: a second recorder starting in the same directory "recovered" the first
    // one's open file, which then went on writing into a deleted inode.
    let (_dir, path) = scratch();
    let mut w = RecordingWriter::new(&path, WriterOptions::default()).expect("create");
    for i in 0..500 {
        w.write_sample(kestrel_types::IMU_RAW, &imu(i)).expect("imu");
    }
    w.flush().expect("flush");
    let dir = path.parent().expect("dir").to_path_buf();
    assert!(kestrel_recording::recover::unfinished_in(&dir).contains(&path), "without summary yet");
    let e = kestrel_recording::recover::recover(&path).expect_err("in use");
    assert!(matches!(e, kestrel_recording::recover::RecoverError::InUse { .. }), "{e}");
    for i in 500..1000 {
        w.write_sample(kestrel_types::IMU_RAW, &imu(i)).expect("imu");
    }
    w.finish().expect("finish");
    let rec = Recording::open(&path).expect("open");
    assert!(rec.is_finished());
    assert_eq!(
        rec.messages().expect("messages").filter(|m| m.is_ok()).count(),
        1000,
        "every sample in the file on disk"
    );
}

#[test]
fn a_metadata_record_is_found_by_its_name() {
    let (_dir, path) = scratch();
    let mut w = RecordingWriter::new(&path, WriterOptions::default()).expect("create");
    w.write_sample(kestrel_types::IMU_RAW, &imu(0)).expect("imu");
    let meta: std::collections::BTreeMap<String, String> = [("a".to_string(), "1".to_string())].into();
    w.write_metadata("kestrel.test", meta.clone()).expect("metadata");
    w.write_sample(kestrel_types::IMU_RAW, &imu(1)).expect("imu");
    w.finish().expect("finish");
    let rec = Recording::open(&path).expect("open");
    assert_eq!(rec.metadata("kestrel.test").expect("reads"), Some(meta));
    assert_eq!(rec.metadata("kestrel.other").expect("reads"), None);
    assert!(rec.metadata("kestrel").expect("reads").is_some_and(|m| m.contains_key("started_utc")));
}
