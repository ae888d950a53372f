use kestrel_drivers::ArrivalClock;
use kestrel_drivers::deframe::Examine;
use kestrel_drivers::encode::{self, Corrupt};
use kestrel_drivers::ld06::{self, Ld06Config, Ld06Decoder};
use kestrel_types::LidarScan;

use crate::vector;

/// Points, flags, device stamp, angles, ranges of one revolution.
type Rev = (usize, u32, u64, Vec<f32>, Vec<f32>);

fn decode(bytes: &[u8], chunk: usize) -> (Vec<Rev>, Ld06Decoder) {
    let mut d = Ld06Decoder::new(Ld06Config::default(), ArrivalClock::with_byte_ns(0));
    let mut revs = Vec::new();
    let mut out = |s: &LidarScan| {
        let n = s.len();
        revs.push((n, s.flags, s.device_stamp_ns, s.angle_rad[..n].to_vec(), s.range_m[..n].to_vec()))
    };
    for c in bytes.chunks(chunk) {
        d.push(c, 0, &mut out);
    }
    d.finish(&mut out);
    (revs, d)
}

#[test]
fn manual_example_frame_has_crc_0x50() {
    let f = vector("ld06_ld19_manual_example_packet.hex");
    assert_eq!(f.len(), 47);
    assert_eq!(ld06::crc8(&f[..46]), 0x50);
    assert_eq!(ld06::examine(&f), Examine::Frame(47));
    let (revs, d) = decode(&f, 5);
    assert_eq!(d.stats().frames_ok, 1);
    assert_eq!(d.speed_deg_s(), 0x0868);
    let (n, _, device_ns, angles, ranges) = &revs[0];
    assert_eq!(*n, 12);
    // Start 0x7EAB = 324.27°, first distance 0x00E0 = 224 mm, intensity 0xE4.
    assert!((ranges[0] - 0.224).abs() < 1e-6);
    let ccw = (360.0f64 - 324.27).to_radians() as f32;
    assert!((angles[0] - ccw).abs() < 1e-5);
    // End 0x82BE = 334.70°: the last point.
    assert!((angles[11] - (360.0f64 - 334.70).to_radians() as f32).abs() < 1e-5);
    // Timestamp 0x1A3A = 6714 ms for the last point; the first is 11 sample periods before.
    assert!(*device_ns <= 6_714_000_000 && *device_ns > 6_710_000_000, "{device_ns}");
}

#[test]
fn revolutions_end_where_the_angle_wraps_and_faults_are_counted() {
    let mut c = Corrupt::new();
    let rev = encode::ld06_revolution(38, 0, |a| 1000.0 + a);
    let frame = encode::ld06_frame(3600, 100, &[(500, 10); 12], 1000, 5);
    c.frame(&rev)
        .frame(&rev)
        .bad_checksum(&frame)
        .garbage(20, 3, &[0x54])
        .frame(&rev)
        .truncated(&frame, 30)
        .frame(&rev)
        .frame(&rev);
    let (revs, d) = decode(&c.bytes, 11);
    let s = d.stats();
    assert_eq!(s.frames_ok, 5 * 38);
    // The bad frame, and the cut frame (it swallows the next frame's start, whose CRC then
    // fails too: counted once, as the cut frame).
    assert_eq!(s.checksum_errors, 2);
    let complete: Vec<usize> = revs.iter().filter(|r| r.1 & LidarScan::FLAG_INCOMPLETE == 0).map(|r| r.0).collect();
    assert!(complete.iter().all(|&n| n == 456), "{complete:?}");
    assert!(!complete.is_empty());
}
