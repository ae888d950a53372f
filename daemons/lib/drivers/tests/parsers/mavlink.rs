use kestrel_drivers::ArrivalClock;
use kestrel_drivers::encode::{self, Corrupt};
use kestrel_drivers::mavlink_imu::{G0, ImuMessage, MavlinkConfig, MavlinkImuDecoder};
use kestrel_types::{ImuFlags, ImuSample};
use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};

fn decode(config: MavlinkConfig, bytes: &[u8], chunk: usize) -> (Vec<ImuSample>, MavlinkImuDecoder) {
    let mut d = MavlinkImuDecoder::new(config, ArrivalClock::with_byte_ns(0));
    let mut got = Vec::new();
    for c in bytes.chunks(chunk) {
        d.push(c, 0, &mut |s: &ImuSample| got.push(*s));
    }
    d.finish();
    (got, d)
}

fn highres(t_us: u64, zacc: f32) -> MavMessage {
    MavMessage::HIGHRES_IMU(apm::HIGHRES_IMU_DATA {
        time_usec: t_us,
        xacc: 0.1,
        yacc: 0.2,
        zacc,
        xgyro: 0.01,
        ygyro: 0.02,
        zgyro: 0.03,
        xmag: 0.2,
        ymag: 0.0,
        zmag: 0.4,
        temperature: 31.5,
        ..Default::default()
    })
}

fn scaled(t_ms: u32) -> MavMessage {
    MavMessage::SCALED_IMU(apm::SCALED_IMU_DATA {
        time_boot_ms: t_ms,
        xacc: 0,
        yacc: 0,
        zacc: -1000,
        xgyro: 100,
        ygyro: 0,
        zgyro: -50,
        xmag: 250,
        ymag: 0,
        zmag: 0,
        temperature: 2500,
    })
}

fn raw(t_us: u64) -> MavMessage {
    MavMessage::RAW_IMU(apm::RAW_IMU_DATA { time_usec: t_us, zacc: -1000, xgyro: 20, ..Default::default() })
}

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA::default())
}

#[test]
fn highres_imu_is_si_already() {
    let bytes = encode::mavlink_v2(&highres(5_000_000, -9.81), 0);
    let (got, d) = decode(MavlinkConfig::default(), &bytes, 7);
    assert_eq!(got.len(), 1);
    let s = got[0];
    assert!((s.accel_m_s2[2] + 9.81).abs() < 1e-6);
    assert!((s.gyro_rad_s[2] - 0.03).abs() < 1e-7);
    assert!((s.mag_ut[2] - 40.0).abs() < 1e-4);
    assert_eq!(s.device_stamp_ns, 5_000_000_000);
    assert!(s.has(ImuFlags::TEMPERATURE_VALID | ImuFlags::MAG_VALID));
    assert_eq!(d.message(), ImuMessage::HighresImu);
}

#[test]
fn scaled_and_raw_imu_use_milli_units() {
    let (got, _) = decode(
        MavlinkConfig { message: ImuMessage::ScaledImu, ..Default::default() },
        &encode::mavlink_v2(&scaled(1500), 3),
        4,
    );
    let s = got[0];
    assert!((s.accel_m_s2[2] + G0).abs() < 1e-9);
    assert!((s.gyro_rad_s[0] - 0.1).abs() < 1e-12);
    assert!((s.mag_ut[0] - 25.0).abs() < 1e-9);
    assert!((s.temperature_c - 25.0).abs() < 1e-12);
    assert_eq!(s.device_stamp_ns, 1_500_000_000);
    let (got, _) = decode(
        MavlinkConfig { message: ImuMessage::RawImu, ..Default::default() },
        &encode::mavlink_v2(&raw(10), 3),
        4,
    );
    assert!((got[0].accel_m_s2[2] + G0).abs() < 1e-9);
    assert!((got[0].gyro_rad_s[0] - 0.02).abs() < 1e-12);
}

#[test]
fn mavlink_1_drops_extension_fields() {
    // SCALED_IMU's temperature is a MAVLink 2 extension: a v1 frame has none.
    let (got, _) = decode(MavlinkConfig::default(), &encode::mavlink_v1(&scaled(1500), 3), 4);
    assert!(!got[0].has(ImuFlags::TEMPERATURE_VALID));
    assert!((got[0].accel_m_s2[2] + G0).abs() < 1e-9);
}

#[test]
fn auto_takes_one_kind_and_prefers_highres() {
    let mut c = Corrupt::new();
    c.frame(&encode::mavlink_v2(&scaled(1), 0));
    c.frame(&encode::mavlink_v2(&raw(2), 1));
    c.frame(&encode::mavlink_v2(&scaled(3), 2));
    c.frame(&encode::mavlink_v2(&highres(4, -9.8), 3));
    c.frame(&encode::mavlink_v2(&scaled(5), 4));
    c.frame(&encode::mavlink_v2(&highres(6, -9.8), 5));
    let (got, d) = decode(MavlinkConfig::default(), &c.bytes, 16);
    let stamps: Vec<u64> = got.iter().map(|s| s.device_stamp_ns).collect();
    assert_eq!(stamps, vec![1_000_000, 3_000_000, 4_000, 6_000]);
    assert_eq!(d.ignored_imu_frames(), 2);
}

#[test]
fn corrupt_frames_garbage_and_other_messages_are_counted() {
    let mut c = Corrupt::new();
    for k in 0..5u8 {
        c.frame(&encode::mavlink_v2(&heartbeat(), k));
        c.frame(&encode::mavlink_v2(&highres(u64::from(k), -9.8), k));
    }
    c.bad_checksum(&encode::mavlink_v2(&highres(99, -9.8), 9));
    c.garbage(40, 4, &[0xFE, 0xFD]);
    c.truncated(&encode::mavlink_v1(&highres(98, -9.8), 9), 10);
    for k in 5..10u8 {
        c.frame(&encode::mavlink_v1(&highres(u64::from(k), -9.8), k));
    }
    let (got, d) = decode(MavlinkConfig::default(), &c.bytes, 9);
    let s = d.stats();
    assert_eq!(got.len(), 10);
    assert_eq!(s.frames_ok, 10);
    assert_eq!(s.frames_other, 5);
    // The flipped CRC and the cut frame (which swallows the start of the next one).
    assert_eq!(s.checksum_errors, 2, "{s:?}");
    // Bad frame, garbage and cut frame are one run of skipped bytes.
    assert_eq!(s.resyncs, 1, "{s:?}");
}

#[test]
fn messages_of_another_dialect_between_frames_are_other_not_resyncs() {
    // Message id 0xABCDE is in no dialect: its CRC cannot be checked.
    let unknown = [0xFD, 3, 0, 0, 7, 1, 1, 0xDE, 0xBC, 0x0A, 1, 2, 3, 0x12, 0x34];
    let mut c = Corrupt::new();
    for k in 0..4u8 {
        c.frame(&encode::mavlink_v2(&highres(u64::from(k), -9.8), k));
        c.frame(&unknown);
    }
    c.frame(&encode::mavlink_v2(&highres(9, -9.8), 9));
    let (got, d) = decode(MavlinkConfig::default(), &c.bytes, 5);
    let s = d.stats();
    assert_eq!(got.len(), 5);
    assert_eq!((s.frames_other, s.resyncs, s.checksum_errors), (4, 0, 0), "{s:?}");
}
