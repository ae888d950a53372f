//! The parsers allocate nothing per frame: after creation, feeding thousands of frames
//! (with faults mixed in) makes no heap allocation. Counted with a global allocator.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

use kestrel_drivers::encode::{self, Corrupt};
use kestrel_drivers::ld06::{Ld06Config, Ld06Decoder};
use kestrel_drivers::mavlink_imu::{MavlinkConfig, MavlinkImuDecoder};
use kestrel_drivers::phidgets::{Firmware, PhidgetsDecoder};
use kestrel_drivers::witmotion::{self, WitmotionConfig, WitmotionDecoder};
use kestrel_drivers::ydlidar::{SampleFormat, YdlidarConfig, YdlidarDecoder};
use kestrel_drivers::{ArrivalClock, StreamDecoder};

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

// SAFETY: forwards to the system allocator, only counting.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by `f`.
fn allocations(f: impl FnOnce()) -> u64 {
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    f();
    ALLOCATIONS.load(Ordering::Relaxed) - before
}

fn faulty(frame: &[u8], repeat: usize, avoid: &[u8]) -> Vec<u8> {
    let mut c = Corrupt::new();
    for i in 0..repeat {
        c.frame(frame);
        if i % 50 == 7 {
            c.bad_checksum(frame).garbage(9, i as u64, avoid).truncated(frame, frame.len() / 2);
        }
    }
    c.bytes
}

fn feed<D: StreamDecoder>(d: &mut D, bytes: &[u8]) -> u64 {
    let mut items = 0u64;
    let n = allocations(|| {
        for (k, c) in bytes.chunks(97).enumerate() {
            d.push(c, k as u64 * 1000, &mut |_| items += 1);
        }
    });
    assert!(items > 0);
    n
}

#[test]
fn no_parser_allocates_per_frame() {
    // The counter counts.
    assert_eq!(allocations(|| drop(std::hint::black_box(vec![1u8; 10]))), 1);
    let ydlidar_rev = encode::ydlidar_revolution(500, 40, SampleFormat::Distance, |a| 1000.0 + a);
    let ydlidar = faulty(&ydlidar_rev, 200, &[0xAA, 0xA5]);
    let ld06 = faulty(&encode::ld06_revolution(38, 0, |a| 500.0 + a), 200, &[0x54]);
    let wit = faulty(&encode::witmotion_sample([1, 2, 2048], 2500, [3, 4, 5]), 3000, &[0x55]);
    let hb = mavlink::dialects::ardupilotmega::MavMessage::HEARTBEAT(Default::default());
    let imu = mavlink::dialects::ardupilotmega::MavMessage::HIGHRES_IMU(Default::default());
    let mut mav_frame = encode::mavlink_v2(&hb, 1);
    mav_frame.extend(encode::mavlink_v2(&imu, 2));
    let mav = faulty(&mav_frame, 2000, &[0xFD, 0xFE]);

    let clock = ArrivalClock::for_baud(115_200);
    let mut y = YdlidarDecoder::new(YdlidarConfig::default(), clock.clone());
    let mut l = Ld06Decoder::new(Ld06Config::default(), clock.clone());
    let mut w = WitmotionDecoder::new(WitmotionConfig::default(), clock.clone());
    let mut m = MavlinkImuDecoder::new(MavlinkConfig::default(), clock);
    assert_eq!(feed(&mut y, &ydlidar), 0, "ydlidar");
    assert_eq!(feed(&mut l, &ld06), 0, "ld06");
    assert_eq!(feed(&mut w, &wit), 0, "witmotion");
    assert_eq!(feed(&mut m, &mav), 0, "mavlink");
    assert!(StreamDecoder::stats(&y).checksum_errors > 0);

    let mut p = PhidgetsDecoder::new(Firmware::V4, 4_000_000);
    let report = encode::phidgets_v4_report(0x2A, 7, &[[1; 9], [2; 9]]);
    let n = allocations(|| {
        for k in 0..5000u64 {
            let _ = p.decode(&report, k, &mut |_| {});
        }
    });
    assert_eq!(n, 0, "phidgets");
    let _ = witmotion::G0;
}
