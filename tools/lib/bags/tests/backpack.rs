//! The real backpack of cartographer's tests (the paper's setup: a walker with an IMU and a
//! horizontal 2D LiDAR) in its three forms: the ROS 1 bag as published, its rosbag2 MCAP
//! conversion with `MultiEchoLaserScan`, and a rosbag2 MCAP with `LaserScan`.

use std::path::PathBuf;

use kestrel_bags::{Format, MountingSource, Options};

fn data(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../../shared/data/cartographer_backpack_2d").join(rel)
}

fn the_three() -> [PathBuf; 3] {
    [data("b0-2014-07-21-12-42-53-tiny.bag"), data("rosbag2_mcap"), data("rosbag2_laserscan/r2scan.mcap")]
}

#[test]
fn every_message_of_the_three_backpack_files_is_read_and_they_agree_bit_for_bit() {
    let bags: Vec<_> = the_three().iter().map(|p| kestrel_bags::read(p, &Options::default()).expect("reads")).collect();
    assert_eq!(bags[0].format, Format::Ros1);
    assert_eq!(bags[1].format, Format::Rosbag2Mcap);
    for bag in &bags {
        let what = bag.path.display();
        assert_eq!(bag.imu.len(), 1_243, "{what}");
        assert_eq!(bag.scans.len(), 222, "{what}");
        assert_eq!(bag.imu_refused.count, 0, "{what}");
        assert_eq!(bag.scan_counts.beams_min_max, Some((1_079, 1_079)), "{what}");
        assert!(bag.scans.iter().all(|s| s.len() == 1_079), "{what}");
        // The one finding is true: the IMU's stamps have 8 gaps (21.1 ms the longest at
        // 200 Hz), as the Python rosbags reader sees too.
        let lines: Vec<&str> = bag.findings.iter().map(|f| f.message.as_str()).collect();
        assert_eq!(lines.len(), 1, "{what}: {lines:?}");
        assert!(lines[0].starts_with("IMU: 8 gaps") && lines[0].contains("the longest 0.021 s"), "{what}: {lines:?}");
        let m = bag.mounting.as_ref().expect("a scan topic");
        assert_eq!(m.source, MountingSource::Configured, "{what}: no URDF given, no /tf_static");
        assert_eq!((m.imu_frame.as_str(), m.scan_frame.as_str()), ("imu_link", "horizontal_laser_link"));
    }
    // Every beam of this bag has a first echo within [range_min, range_max] (the Python
    // rosbags reader finds no +inf and nothing out of range in the LaserScan form either);
    // "no echo" against "+inf" is pinned by the unit tests of msg and convert.
    let no_return = bags[0].scan_counts.no_return;
    assert_eq!(no_return, 0);
    for other in &bags[1..] {
        assert_eq!(other.imu, bags[0].imu, "{}", other.path.display());
        assert_eq!(other.scan_counts.no_return, no_return, "{}", other.path.display());
        for (a, b) in bags[0].scans.iter().zip(&other.scans) {
            assert!(a == b, "{}: scan {} differs", other.path.display(), a.seq);
        }
    }
    // header.stamp is the stamp: the first IMU message and scan of the bag.
    assert_eq!(bags[0].imu[0].stamp_ns, 1_405_946_573_704_504_900);
    assert_eq!(bags[0].scans[0].stamp_ns, 1_405_946_573_711_369_900);
    // Beam times from time_increment (17.36 µs): the 1 079th beam 18.7 ms after the first.
    assert_eq!(bags[0].scans[0].duration_ns, (1_078.0 * 1.736_111_516_947_858e-5 * 1e9_f64).round() as u64);
}

#[test]
fn the_backpack_urdf_gives_the_horizontal_lasers_mounting() {
    let options = Options { urdf: Some(data("backpack_2d.urdf")), ..Options::default() };
    let bag = kestrel_bags::read(&the_three()[0], &options).expect("reads");
    let m = bag.mounting.expect("a scan topic");
    assert_eq!(m.source, MountingSource::Urdf(data("backpack_2d.urdf")));
    assert_eq!(m.as_config(), Some(([0.1007, 0.0, 0.0558], [1.0, 0.0, 0.0, 0.0])));
    assert!(m.to_string().contains("lidar_in_body_m = [0.1007, 0, 0.0558]"), "{m}");
    // A scan frame the URDF does not have is an error naming the fix.
    let options = Options { scan_frame: Some("laser".into()), ..options };
    let e = kestrel_bags::read(&the_three()[0], &options).expect_err("no such link").to_string();
    assert!(e.contains("no frame laser") && e.contains("--scan-frame"), "{e}");
}

#[test]
fn a_topic_that_is_not_there_is_an_error_listing_the_topics() {
    let options = Options { imu_topic: Some("/imu2".into()), ..Options::default() };
    let e = kestrel_bags::read(&the_three()[2], &options).expect_err("no such topic").to_string();
    assert!(e.contains("--imu-topic /imu2") && e.contains("/imu (sensor_msgs/msg/Imu, 1243 messages)"), "{e}");
    // Either spelling of a rosbag2 topic name finds it.
    let options = Options { imu_topic: Some("imu".into()), scan_topic: Some("scan".into()), ..Options::default() };
    assert_eq!(kestrel_bags::read(&the_three()[2], &options).expect("reads").imu.len(), 1_243);
}

#[test]
fn a_bag_cut_short_or_never_closed_is_an_error_that_names_the_repair() {
    // The rosbag crate panics on both (it slices its map at the header's index_pos).
    let whole = std::fs::read(data("b0-2014-07-21-12-42-53-tiny.bag")).expect("the backpack bag");
    assert_eq!(kestrel_bags::ros1::index_check(&whole[..4096], whole.len() as u64), Ok(()));
    let dir = tempfile::tempdir().expect("dir");
    // Cut at a third (the index lies past the end), and index_pos 0 (a .bag.active's).
    let cut = dir.path().join("cut.bag");
    std::fs::write(&cut, &whole[..whole.len() / 3]).expect("write");
    let e = kestrel_bags::read(&cut, &Options::default()).expect_err("cut short").to_string();
    assert!(e.contains("the bag is cut short: its index starts at byte") && e.contains("rosbag reindex"), "{e}");
    let pos = whole.windows(10).position(|w| w == b"index_pos=").expect("index_pos") + 10;
    let mut active = whole.clone();
    active[pos..pos + 8].copy_from_slice(&0u64.to_le_bytes());
    let open = dir.path().join("open.bag");
    std::fs::write(&open, &active).expect("write");
    let e = kestrel_bags::read(&open, &Options::default()).expect_err("never closed").to_string();
    assert!(e.contains("the bag was never closed"), "{e}");
    for n in [0, 13, 20, 40] {
        assert!(kestrel_bags::ros1::index_check(&whole[..n], n as u64).is_err(), "a header cut at {n} bytes");
    }
}
