//! ROS message decoding of bag import (`kestrel process BAG`, `kestrel import`): arbitrary
//! bytes as any of the types kestrel reads, in either wire format (ROS 1 or ROS 2's CDR),
//! and what decodes taken on to kestrel's samples, as the import does.
#![no_main]

use kestrel_bags::convert::{imu_sample, lidar_scan, range_sample};
use kestrel_bags::msg::{Msg, MsgType, decode_cdr, decode_ros1};
use kestrel_bags::{FrameTree, ScanCounts, Units};
use libfuzzer_sys::fuzz_target;

const TYPES: [MsgType; 6] = [
    MsgType::Imu,
    MsgType::LaserScan,
    MsgType::MultiEchoLaserScan,
    MsgType::TfMessage,
    MsgType::Range,
    MsgType::PointCloud2,
];

fuzz_target!(|data: &[u8]| {
    let Some((&control, data)) = data.split_first() else { return };
    let ty = TYPES[usize::from(control & 0x7f) % TYPES.len()];
    let decoded = if control & 0x80 == 0 { decode_ros1(ty, data) } else { decode_cdr(ty, data) };
    let Ok(msg) = decoded else { return };
    match msg {
        Msg::Imu(m) => {
            if let Ok(s) = imu_sample(&m, 0, Units::default()) {
                assert!(s.accel_m_s2.iter().chain(&s.gyro_rad_s).all(|v| v.is_finite()));
            }
        }
        Msg::Scan(m) => {
            let mut counts = ScanCounts::default();
            let _ = lidar_scan(&m, 0, 0, &mut counts);
            let _ = lidar_scan(&m, 1, i64::MIN, &mut counts);
        }
        Msg::Range(m) => {
            let _ = range_sample(&m, 0);
        }
        Msg::Tf(transforms) => {
            let tree = FrameTree::from_tf(&transforms);
            let frames: Vec<String> = tree.frames().into_iter().map(str::to_string).collect();
            for a in frames.iter().take(4) {
                for b in frames.iter().take(4) {
                    let _ = tree.lookup(a, b);
                }
            }
        }
    }
});
