//! MAVLink IMU decoder (v1, v2, signed frames), arbitrary bytes in arbitrary chunks.
#![no_main]

use kestrel_drivers::mavlink_imu::{MavlinkConfig, MavlinkImuDecoder};
use kestrel_drivers::{ArrivalClock, StreamDecoder};
use kestrel_types::ImuSample;
use libfuzzer_sys::fuzz_target;

fn check(s: &ImuSample) {
    // HIGHRES_IMU floats may be anything the sender wrote; the decoder drops non-finite ones.
    assert!(s.accel_m_s2.iter().chain(&s.gyro_rad_s).all(|v| v.is_finite()));
}

fuzz_target!(|data: &[u8]| {
    let Some((&control, data)) = data.split_first() else { return };
    let mut d = MavlinkImuDecoder::new(MavlinkConfig::default(), ArrivalClock::for_baud(115_200));
    for (k, c) in data.chunks(usize::from(control).max(1)).enumerate() {
        StreamDecoder::push(&mut d, c, k as u64, &mut |s| check(s));
    }
    StreamDecoder::finish(&mut d, &mut |s| check(s));
    assert!(StreamDecoder::stats(&d).bytes_skipped <= data.len() as u64);
});
