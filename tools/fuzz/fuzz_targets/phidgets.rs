//! Phidgets 1044 report decoder, both firmware layouts, arbitrary reports.
#![no_main]

use kestrel_drivers::phidgets::{Firmware, PhidgetsDecoder};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&control, data)) = data.split_first() else { return };
    let firmware = if control & 1 == 0 { Firmware::V4 } else { Firmware::V5 };
    let mut d = PhidgetsDecoder::new(firmware, 4_000_000);
    // Reports are datagrams of up to 64 bytes.
    let len = usize::from(control >> 1).clamp(1, 64);
    for (k, report) in data.chunks(len).enumerate() {
        let _ = d.decode(report, k as u64, &mut |s| {
            assert!(s.accel_m_s2.iter().chain(&s.gyro_rad_s).all(|v| v.is_finite()));
        });
    }
});
