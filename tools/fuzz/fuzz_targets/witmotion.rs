//! WitMotion decoder, arbitrary bytes in arbitrary chunks.
#![no_main]

use kestrel_drivers::witmotion::{WitmotionConfig, WitmotionDecoder};
use kestrel_drivers::{ArrivalClock, StreamDecoder};
use kestrel_types::ImuSample;
use libfuzzer_sys::fuzz_target;

fn check(s: &ImuSample) {
    assert!(s.accel_m_s2.iter().chain(&s.gyro_rad_s).all(|v| v.is_finite()));
}

fuzz_target!(|data: &[u8]| {
    let Some((&control, data)) = data.split_first() else { return };
    let mut d = WitmotionDecoder::new(WitmotionConfig::default(), ArrivalClock::for_baud(9600));
    for (k, c) in data.chunks(usize::from(control).max(1)).enumerate() {
        StreamDecoder::push(&mut d, c, k as u64, &mut |s| check(s));
    }
    StreamDecoder::finish(&mut d, &mut |s| check(s));
    assert!(StreamDecoder::stats(&d).bytes_skipped <= data.len() as u64);
});
