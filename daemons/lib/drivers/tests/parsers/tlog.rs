//! A real telemetry log: an ArduSub 4.1.1 ROV's as QGroundControl wrote it
//! (`../shared/data/mavlink_tlog`). pymavlink finds 35 912 messages and 4 bad frames in it, an
//! independent strict walker 35 912 CRC-valid records and 315 skipped bytes, and `RAW_IMU`
//! 528 times (2 Hz telemetry).

use std::path::PathBuf;

use kestrel_drivers::mavlink_imu::{ImuMessage, MavlinkConfig};
use kestrel_drivers::tlog::TlogDecoder;
use kestrel_types::ImuSample;

fn log() -> Vec<u8> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../../shared/data/mavlink_tlog/ardusub_bluerov2_small.tlog");
    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn every_record_of_a_real_log_is_read_and_its_samples_carry_the_receive_times() {
    let bytes = log();
    let config = MavlinkConfig { message: ImuMessage::RawImu, ..MavlinkConfig::default() };
    for chunk in [1usize, 333, 1 << 16] {
        let mut d = TlogDecoder::new(config);
        let mut samples: Vec<ImuSample> = Vec::new();
        for c in bytes.chunks(chunk) {
            d.push(c, &mut |s| samples.push(*s));
        }
        d.finish(&mut |s| samples.push(*s));
        let s = d.stats();
        assert_eq!((s.records, s.bytes_skipped, s.checksum_errors), (35_912, 315, 4), "chunks of {chunk}");
        assert_eq!(samples.len(), 528, "chunks of {chunk}");
        // 2023-05-04, 263 s of log, samples at the 2 Hz telemetry rate.
        let (first, last) = (samples[0].stamp_ns, samples[527].stamp_ns);
        assert_eq!(first, 1_683_220_541_055_000_000);
        assert!((260e9..264e9).contains(&((last - first) as f64)), "{first} .. {last}");
        assert!(samples.windows(2).all(|w| w[1].stamp_ns > w[0].stamp_ns));
        // An ROV at rest on deck: gravity along −z in FRD.
        let a = samples[0].accel_m_s2;
        assert!((a[2] + 9.64).abs() < 0.01, "{a:?}");
    }
}
