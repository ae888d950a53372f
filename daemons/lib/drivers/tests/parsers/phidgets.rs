use kestrel_drivers::encode;
use kestrel_drivers::phidgets::{Firmware, G0, PhidgetsDecoder, ReportError};
use kestrel_types::{ImuFlags, ImuSample};

fn decode(d: &mut PhidgetsDecoder, report: &[u8], t_ns: u64) -> (Result<usize, ReportError>, Vec<ImuSample>) {
    let mut got = Vec::new();
    let r = d.decode(report, t_ns, &mut |s: &ImuSample| got.push(*s));
    (r, got)
}

#[test]
fn firmware_4xx_scales_follow_the_flags() {
    let mut d = PhidgetsDecoder::new(Firmware::V4, 4_000_000);
    // Sample 0: digital accel (0x02), digital gyro (0x08), mag valid (0x20).
    // Sample 1: analog accel and gyro, no mag.
    let s0 = [0, 0, 1024, 1000, -1000, 0, 330, 0, -330];
    let s1 = [0, 13107, 0, 4965, 0, 7451, 0, 0, 0];
    let r = encode::phidgets_v4_report(0x02 | 0x08 | 0x20, 1000, &[s0, s1]);
    let (res, got) = decode(&mut d, &r, 50_000_000);
    assert_eq!(res, Ok(2));
    assert_eq!(got.len(), 2);
    let (a, b) = (got[0], got[1]);
    assert!((a.accel_m_s2[2] - G0).abs() < 1e-9);
    assert!((a.gyro_rad_s[0] - 70f64.to_radians()).abs() < 1e-9);
    assert!((a.gyro_rad_s[1] + 70f64.to_radians()).abs() < 1e-9);
    assert!(a.has(ImuFlags::MAG_VALID));
    assert!((a.mag_ut[0] - 330.0 * 0.00303 * 100.0).abs() < 1e-9);
    assert!((b.accel_m_s2[1] - 13107.0 / 13107.2 * G0).abs() < 1e-9);
    assert!((b.gyro_rad_s[0] - (4965.0f64 / 49.65).to_radians()).abs() < 1e-9);
    assert!((b.gyro_rad_s[2] - (7451.0f64 / 74.51).to_radians()).abs() < 1e-9);
    assert!(!b.has(ImuFlags::MAG_VALID));
    // The newest sample carries the counter; the older is one period before.
    assert_eq!(b.device_stamp_ns, 1_000_000_000);
    assert_eq!(a.device_stamp_ns, 996_000_000);
    assert_eq!(b.stamp_ns - a.stamp_ns, 4_000_000);
}

#[test]
fn firmware_4xx_counter_wraps_and_bad_reports_are_counted() {
    let mut d = PhidgetsDecoder::new(Firmware::V4, 4_000_000);
    let s = [0i16; 9];
    let (_, a) = decode(&mut d, &encode::phidgets_v4_report(0, 65534, &[s]), 1);
    let (_, b) = decode(&mut d, &encode::phidgets_v4_report(0, 2, &[s]), 2);
    assert_eq!(b[0].device_stamp_ns - a[0].device_stamp_ns, 4_000_000);
    let mut bad = encode::phidgets_v4_report(0, 0, &[s]);
    bad[0] = 7;
    assert_eq!(decode(&mut d, &bad, 3).0, Err(ReportError::BadCount { count: 7 }));
    bad[0] = 1;
    assert_eq!(decode(&mut d, &bad[..10], 3).0, Err(ReportError::TooShort { len: 10, need: 22 }));
    assert_eq!(decode(&mut d, &encode::phidgets_v4_report(0, 0, &[]), 4).0, Ok(0));
    let st = d.stats();
    assert_eq!((st.frames_ok, st.malformed, st.frames_other), (2, 2, 1));
}

#[test]
fn firmware_5xx_floats_are_g_dps_and_gauss() {
    let mut d = PhidgetsDecoder::new(Firmware::V5, 4_000_000);
    let r = encode::phidgets_v5_report(123_456, [0.0, 0.5, -1.0], [90.0, 0.0, -45.0], [0.2, -0.4, 0.5]);
    let (res, got) = decode(&mut d, &r, 7);
    assert_eq!(res, Ok(1));
    let s = got[0];
    assert!((s.accel_m_s2[2] + G0).abs() < 1e-6);
    assert!((s.gyro_rad_s[0] - std::f64::consts::FRAC_PI_2).abs() < 1e-6);
    assert!((s.mag_ut[1] + 40.0).abs() < 1e-4);
    assert_eq!(s.device_stamp_ns, 123_456_000_000);
    let mut nan = r;
    nan[5..9].copy_from_slice(&f32::NAN.to_le_bytes());
    assert_eq!(decode(&mut d, &nan, 8).0, Err(ReportError::NotFinite));
}
