use kestrel_drivers::encode::{self, Corrupt};
use kestrel_drivers::ydlidar::{self, SampleFormat, YdlidarConfig, YdlidarDecoder};
use kestrel_drivers::{ArrivalClock, deframe::Examine};
use kestrel_types::LidarScan;

use crate::vector;

struct Rev {
    len: usize,
    flags: u32,
    angles: Vec<f32>,
    ranges: Vec<f32>,
    intensity: Vec<u16>,
    offsets: Vec<u32>,
}

fn decode(config: YdlidarConfig, bytes: &[u8], chunk: usize) -> (Vec<Rev>, YdlidarDecoder) {
    let mut d = YdlidarDecoder::new(config, ArrivalClock::with_byte_ns(0));
    let mut revs = Vec::new();
    let mut out = |s: &LidarScan| {
        let n = s.len();
        revs.push(Rev {
            len: n,
            flags: s.flags,
            angles: s.angle_rad[..n].to_vec(),
            ranges: s.range_m[..n].to_vec(),
            intensity: s.intensity[..n].to_vec(),
            offsets: s.time_offset_ns[..n].to_vec(),
        })
    };
    for c in bytes.chunks(chunk.max(1)) {
        d.push(c, 0, &mut out);
    }
    d.finish(&mut out);
    (revs, d)
}

#[test]
fn sdk_zero_packet_checksum_is_0x54ab() {
    let p = vector("ydsdk_doc_example_zero_packet_2byte.hex");
    assert_eq!(ydlidar::checksum(&p, SampleFormat::Distance), 0x54AB);
    assert_eq!(ydlidar::examine(&p, SampleFormat::Distance), Examine::Frame(12));
    // A zero packet: the start of a revolution, one sample, at FSA.
    assert_eq!(p[2] & 1, 1);
    let (revs, d) = decode(YdlidarConfig::default(), &p, 64);
    assert_eq!(d.stats().frames_ok, 1);
    assert_eq!(revs.len(), 1);
    assert_eq!(revs[0].len, 1);
    assert_eq!(revs[0].ranges[0], 0.0);
    // FSA 0xAE53: (0xAE53 >> 1) / 64 = 348.640625°, clockwise → 11.359375° CCW; no
    // correction at d = 0.
    let expected = (360.0f64 - 348.640625).to_radians() as f32;
    assert!((revs[0].angles[0] - expected).abs() < 1e-6, "{}", revs[0].angles[0]);
}

#[test]
fn tmini_pro_packets_with_intensity_bytes_pass_their_checksums() {
    for (name, len, lsn) in
        [("tier4_tminipro_checksum_pkt1.hex", 127, 39), ("tier4_tminipro_checksum_pkt2.hex", 130, 40)]
    {
        let p = vector(name);
        assert_eq!(p.len(), len);
        assert_eq!(ydlidar::examine(&p, SampleFormat::IntensityDistance), Examine::Frame(len), "{name}");
        // Read as 2-byte samples the length is wrong: the checksum cannot pass.
        assert_ne!(ydlidar::examine(&p, SampleFormat::Distance), Examine::Frame(len));
        let config =
            YdlidarConfig { format: SampleFormat::IntensityDistance, angle_correction: false, ..Default::default() };
        let (revs, d) = decode(config, &p, 7);
        assert_eq!(d.stats().frames_ok, 1, "{name}");
        assert_eq!(d.stats().checksum_errors, 0);
        let total: usize = revs.iter().map(|r| r.len).sum();
        assert_eq!(total, lsn);
        assert!(revs.iter().all(|r| r.flags & LidarScan::FLAG_INTENSITY_VALID != 0));
    }
    // pkt1 sample 0: intensity 0x79, word 0x05B6 → 0x05B6 >> 2 = 365 mm, at FSA 81.77°.
    let p = vector("tier4_tminipro_checksum_pkt1.hex");
    let config =
        YdlidarConfig { format: SampleFormat::IntensityDistance, angle_correction: false, ..Default::default() };
    let (revs, _) = decode(config, &p, 200);
    let r = &revs[0];
    assert_eq!(r.intensity[0], 0x79);
    assert!((r.ranges[0] - 0.365).abs() < 1e-6);
    let fsa = f64::from(0x28E3u16 >> 1) / 64.0;
    assert!((r.angles[0] - (360.0 - fsa).to_radians() as f32).abs() < 1e-5);
    // LSA: the last sample.
    let lsa = f64::from(0x39F3u16 >> 1) / 64.0;
    assert!((r.angles[38] - (360.0 - lsa).to_radians() as f32).abs() < 1e-5);
}

#[test]
fn start_header_is_recognised_and_not_counted_as_a_resync() {
    let mut bytes = ydlidar::START_HEADER.to_vec();
    bytes.extend(encode::ydlidar_revolution(360, 40, SampleFormat::Distance, |_| 1000.0));
    bytes.extend(encode::ydlidar_revolution(360, 40, SampleFormat::Distance, |_| 1000.0));
    let (revs, d) = decode(YdlidarConfig::default(), &bytes, 13);
    let s = d.stats();
    assert_eq!(s.frames_other, 1);
    assert_eq!(s.resyncs, 0);
    assert_eq!(s.checksum_errors, 0);
    // Two complete revolutions: zero packet + 9 packets each.
    assert_eq!(s.frames_ok, 20);
    assert_eq!(revs.len(), 2);
    assert_eq!(revs[0].flags & LidarScan::FLAG_INCOMPLETE, 0);
    // The second is handed out at the end of the capture only, flagged.
    assert_ne!(revs[1].flags & LidarScan::FLAG_INCOMPLETE, 0);
    assert_eq!(revs[0].len, 361);
}

#[test]
fn angles_interpolate_with_wrap_and_get_the_triangulation_correction() {
    // One packet from 350° to 10° (wrapping), 5 samples at 2 m, 4 m, nothing, 155.3 mm, 1 m.
    let words = [8000u16, 16000, 0, 621, 4000];
    let samples: Vec<(u8, u16)> = words.iter().map(|&w| (0, w)).collect();
    let mut bytes = encode::ydlidar_packet(true, 0.0, 0.0, &[(0, 0)], SampleFormat::Distance);
    bytes.extend(encode::ydlidar_packet(false, 350.0, 10.0, &samples, SampleFormat::Distance));
    bytes.extend(encode::ydlidar_packet(true, 0.0, 0.0, &[(0, 0)], SampleFormat::Distance));
    let (revs, _) = decode(YdlidarConfig::default(), &bytes, 3);
    let r = revs.iter().find(|r| r.len == 6).expect("a revolution of 6 points");
    for (i, &w) in words.iter().enumerate() {
        let d_mm = f64::from(w) / 4.0;
        let device = 350.0 + 5.0 * i as f64 + ydlidar::angle_correction_deg(d_mm);
        let ccw = (-device).rem_euclid(360.0).to_radians() as f32;
        assert!((r.angles[i + 1] - ccw).abs() < 1e-5, "sample {i}: {} vs {ccw}", r.angles[i + 1]);
        assert!((r.ranges[i + 1] - (d_mm / 1000.0) as f32).abs() < 1e-6);
    }
    // Points of a packet are spaced by the sample period, ending at the packet's time.
    let period = (1e9f64 / 3000.0) as u32;
    assert!(r.offsets[2].abs_diff(r.offsets[1]) <= period + 1);
}

#[test]
fn garbage_bad_checksums_and_cut_packets_are_counted_and_skipped() {
    let rev = encode::ydlidar_revolution(360, 40, SampleFormat::Distance, |a| 500.0 + a);
    let good = encode::ydlidar_packet(false, 10.0, 20.0, &[(0, 4000); 10], SampleFormat::Distance);
    let mut c = Corrupt::new();
    c.garbage(50, 1, &[0xAA, 0xA5]);
    c.frame(&rev);
    c.bad_checksum(&good);
    c.frame(&rev);
    c.garbage(7, 2, &[0xAA, 0xA5]);
    c.frame(&rev);
    c.frame(&rev);
    let (revs, d) = decode(YdlidarConfig::default(), &c.bytes, 5);
    let s = d.stats();
    assert_eq!(s.checksum_errors, 1);
    assert_eq!(s.frames_ok, 4 * 10);
    // Leading garbage, the rest of the bad packet, the middle garbage.
    assert_eq!(s.resyncs, 3);
    // The revolution that held the bad packet is flagged; the clean ones are not.
    let flagged: Vec<bool> = revs.iter().map(|r| r.flags & LidarScan::FLAG_INCOMPLETE != 0).collect();
    assert_eq!(flagged, vec![true, true, false, true], "{flagged:?}");
    assert_eq!(revs[2].len, 361);
    // Ranges survive: 500 mm + angle.
    assert!((revs[2].ranges[1] - 0.5).abs() < 1e-3);
}

#[test]
fn every_split_of_a_stream_gives_the_same_revolutions() {
    let mut c = Corrupt::new();
    let rev = encode::ydlidar_revolution(500, 37, SampleFormat::IntensityDistance, |a| 300.0 + 10.0 * a);
    c.frame(&rev).garbage(3, 9, &[0xAA]).frame(&rev).frame(&rev);
    let config = YdlidarConfig { format: SampleFormat::IntensityDistance, ..Default::default() };
    let (reference, _) = decode(config, &c.bytes, c.bytes.len());
    for chunk in [1, 2, 9, 64, 1000] {
        let (revs, _) = decode(config, &c.bytes, chunk);
        assert_eq!(revs.len(), reference.len());
        for (a, b) in revs.iter().zip(&reference) {
            assert_eq!(a.ranges, b.ranges);
            assert_eq!(a.angles, b.angles);
        }
    }
}
