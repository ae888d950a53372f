use kestrel_drivers::ArrivalClock;
use kestrel_drivers::encode::{self, Corrupt};
use kestrel_drivers::witmotion::{self, WitmotionConfig, WitmotionDecoder};
use kestrel_types::{ImuFlags, ImuSample};

fn decode(bytes: &[u8], chunk: usize) -> (Vec<ImuSample>, WitmotionDecoder) {
    let mut d = WitmotionDecoder::new(WitmotionConfig::default(), ArrivalClock::with_byte_ns(1000));
    let mut got = Vec::new();
    for (k, c) in bytes.chunks(chunk).enumerate() {
        d.push(c, 1_000_000 * (k as u64 + 1), &mut |s: &ImuSample| got.push(*s));
    }
    d.finish(&mut |s: &ImuSample| got.push(*s));
    (got, d)
}

#[test]
fn accel_and_gyro_frames_pair_into_one_sample_in_si_units() {
    // 1 g on z = 2048 counts at ±16 g; 90 °/s on x = 1474.56 counts at ±2000 °/s.
    let bytes = encode::witmotion_sample([0, 0, 2048], 2512, [1475, 0, -1475]);
    let (got, d) = decode(&bytes, 4);
    assert_eq!(got.len(), 1);
    let s = got[0];
    assert!(s.has(ImuFlags::ACCEL_VALID | ImuFlags::GYRO_VALID | ImuFlags::TEMPERATURE_VALID));
    assert!((s.accel_m_s2[2] - witmotion::G0).abs() < 1e-9);
    assert!((s.gyro_rad_s[0] - (1475.0 / 32768.0 * 2000.0f64).to_radians()).abs() < 1e-12);
    assert!((s.gyro_rad_s[2] + (1475.0 / 32768.0 * 2000.0f64).to_radians()).abs() < 1e-12);
    assert!((s.temperature_c - 25.12).abs() < 1e-12);
    assert_eq!(d.stats().frames_ok, 2);
    assert!(s.stamp_ns > 0);
}

#[test]
fn unpaired_frames_are_handed_out_alone_and_faults_counted() {
    let accel = encode::witmotion_frame(witmotion::ACCEL, [10, 20, 2048, 0]);
    let gyro = encode::witmotion_frame(witmotion::GYRO, [1, 2, 3, 0]);
    let angle = encode::witmotion_frame(0x53, [0, 0, 0, 0]);
    let mut c = Corrupt::new();
    c.frame(&accel).frame(&gyro).frame(&angle);
    c.frame(&accel).bad_checksum(&gyro); // accel alone
    c.garbage(13, 5, &[0x55]);
    c.frame(&gyro); // gyro alone
    c.frame(&accel).truncated(&gyro, 6).frame(&accel).frame(&gyro);
    let (got, d) = decode(&c.bytes, 3);
    let s = d.stats();
    assert_eq!(s.frames_other, 1);
    assert_eq!(s.checksum_errors, 2, "{s:?}");
    let kinds: Vec<(bool, bool)> =
        got.iter().map(|s| (s.has(ImuFlags::ACCEL_VALID), s.has(ImuFlags::GYRO_VALID))).collect();
    assert_eq!(kinds, vec![(true, true), (true, false), (false, true), (true, false), (true, true)]);
}
