//! MAVLink telemetry log decoder, arbitrary bytes in arbitrary chunks.
#![no_main]

use kestrel_drivers::mavlink_imu::MavlinkConfig;
use kestrel_drivers::tlog::TlogDecoder;
use kestrel_types::ImuSample;
use libfuzzer_sys::fuzz_target;

fn check(s: &ImuSample) {
    assert!(s.accel_m_s2.iter().chain(&s.gyro_rad_s).all(|v| v.is_finite()));
}

fuzz_target!(|data: &[u8]| {
    let Some((&control, data)) = data.split_first() else { return };
    let mut d = TlogDecoder::new(MavlinkConfig::default());
    for c in data.chunks(usize::from(control).max(1)) {
        d.push(c, &mut |s| check(s));
    }
    d.finish(&mut |s| check(s));
    let s = d.stats();
    assert!(s.bytes_skipped <= data.len() as u64);
});
