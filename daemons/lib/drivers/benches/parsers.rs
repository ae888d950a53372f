//! Parser throughput: bytes per second and frames per second for each protocol, from
//! encoder streams with a few faults mixed in. `cargo bench -p kestrel-drivers`.

// criterion_group! and criterion_main! generate undocumented public functions.
#![allow(missing_docs)]

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use kestrel_drivers::encode::{self, Corrupt};
use kestrel_drivers::ld06::{Ld06Config, Ld06Decoder};
use kestrel_drivers::mavlink_imu::{MavlinkConfig, MavlinkImuDecoder};
use kestrel_drivers::witmotion::{WitmotionConfig, WitmotionDecoder};
use kestrel_drivers::ydlidar::{SampleFormat, YdlidarConfig, YdlidarDecoder};
use kestrel_drivers::{ArrivalClock, StreamDecoder};

fn stream(frame: &[u8], repeat: usize, avoid: &[u8]) -> Vec<u8> {
    let mut c = Corrupt::new();
    for i in 0..repeat {
        c.frame(frame);
        if i % 100 == 50 {
            c.garbage(13, i as u64, avoid);
        }
    }
    c.bytes
}

fn run<D: StreamDecoder>(c: &mut Criterion, name: &str, bytes: &[u8], mut make: impl FnMut() -> D) {
    let mut g = c.benchmark_group("parse");
    g.throughput(Throughput::Bytes(bytes.len() as u64));
    g.bench_function(name, |b| {
        b.iter(|| {
            let mut d = make();
            let mut n = 0u64;
            for (k, chunk) in bytes.chunks(256).enumerate() {
                d.push(chunk, k as u64, &mut |_| n += 1);
            }
            n
        })
    });
    g.finish();
}

fn parsers(c: &mut Criterion) {
    let clock = ArrivalClock::for_baud(115_200);
    let y = stream(&encode::ydlidar_revolution(500, 40, SampleFormat::Distance, |a| 1000.0 + a), 20, &[0xAA, 0xA5]);
    run(c, "ydlidar_20_revolutions", &y, || YdlidarDecoder::new(YdlidarConfig::default(), clock.clone()));
    let l = stream(&encode::ld06_revolution(38, 0, |a| 500.0 + a), 20, &[0x54]);
    run(c, "ld06_20_revolutions", &l, || Ld06Decoder::new(Ld06Config::default(), clock.clone()));
    let w = stream(&encode::witmotion_sample([1, 2, 2048], 2500, [3, 4, 5]), 1000, &[0x55]);
    run(c, "witmotion_1000_samples", &w, || WitmotionDecoder::new(WitmotionConfig::default(), clock.clone()));
    let imu = mavlink::dialects::ardupilotmega::MavMessage::HIGHRES_IMU(Default::default());
    let m = stream(&encode::mavlink_v2(&imu, 0), 1000, &[0xFD, 0xFE]);
    run(c, "mavlink_1000_highres_imu", &m, || MavlinkImuDecoder::new(MavlinkConfig::default(), clock.clone()));
}

criterion_group!(benches, parsers);
criterion_main!(benches);
