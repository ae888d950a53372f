//! TFmini-family rangefinder decoder, arbitrary bytes in arbitrary chunks.
#![no_main]

use kestrel_drivers::tfmini::{TfminiConfig, TfminiDecoder};
use kestrel_drivers::{ArrivalClock, StreamDecoder};
use kestrel_types::RangeSample;
use libfuzzer_sys::fuzz_target;

fn check(s: &RangeSample) {
    assert!(s.distance_m.is_finite() && s.distance_m >= 0.0 && s.distance_m <= 655.35);
    if s.is_valid() {
        assert!(s.strength >= 100.0 && s.distance_m >= 0.1 && s.distance_m <= 12.0);
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&control, data)) = data.split_first() else { return };
    let mut d = TfminiDecoder::new(TfminiConfig::default(), ArrivalClock::for_baud(115_200));
    let chunk = usize::from(control).max(1);
    for (k, c) in data.chunks(chunk).enumerate() {
        StreamDecoder::push(&mut d, c, 1_000_000 * k as u64, &mut |s| check(s));
    }
    StreamDecoder::finish(&mut d, &mut |s| check(s));
    let st = StreamDecoder::stats(&d);
    assert!(st.bytes_skipped <= data.len() as u64);
});
