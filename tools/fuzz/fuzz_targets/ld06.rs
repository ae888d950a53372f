//! LD06/LD19 decoder, arbitrary bytes in arbitrary chunks.
#![no_main]

use kestrel_drivers::ld06::{Ld06Config, Ld06Decoder};
use kestrel_drivers::{ArrivalClock, StreamDecoder};
use kestrel_types::{LIDAR_SCAN_CAPACITY, LidarScan};
use libfuzzer_sys::fuzz_target;

fn check(scan: &LidarScan) {
    assert!(scan.len() <= LIDAR_SCAN_CAPACITY);
    for i in 0..scan.len() {
        assert!(scan.angle_rad[i].is_finite() && scan.angle_rad[i] >= 0.0 && scan.angle_rad[i] < 6.2832);
        assert!(scan.range_m[i].is_finite() && scan.range_m[i] >= 0.0);
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&control, data)) = data.split_first() else { return };
    let mut d = Ld06Decoder::new(Ld06Config::default(), ArrivalClock::for_baud(230_400));
    let chunk = usize::from(control).max(1);
    for (k, c) in data.chunks(chunk).enumerate() {
        StreamDecoder::push(&mut d, c, 1_000_000 * k as u64, &mut |s| check(s));
    }
    StreamDecoder::finish(&mut d, &mut |s| check(s));
    let st = StreamDecoder::stats(&d);
    assert!(st.bytes_skipped <= data.len() as u64);
});
