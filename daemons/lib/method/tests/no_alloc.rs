//! The hot paths allocate nothing after start-up: a counting global allocator watches
//! `push_imu` and `push_scan` through standstills, corrections, releases and projections.
//! Its own test binary, since a global allocator is per binary.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use kestrel_method::estimator::{DEFAULT_SCAN_QUEUE, Input, replay};
use kestrel_method::{Calibration, Estimator, EstimatorConfig, EstimatorSink};
use kestrel_types::{MotionEvent, PointChunkHeader, Pose, WorldPoint};

#[path = "method/data.rs"]
mod data;

struct Counting;

thread_local! {
    static WATCHING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn count() {
    let _ = WATCHING.try_with(|w| {
        if w.get() {
            let _ = ALLOCATIONS.try_with(|a| a.set(a.get() + 1));
        }
    });
}

// SAFETY: forwards every call to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Counts what it is given without allocating.
#[derive(Default)]
struct Tally {
    events: usize,
    poses: usize,
    points: usize,
}

impl EstimatorSink for Tally {
    type Error = std::convert::Infallible;
    fn motion(&mut self, _: &MotionEvent) -> Result<(), Self::Error> {
        self.events += 1;
        Ok(())
    }
    fn corrected(&mut self, p: &[Pose]) -> Result<(), Self::Error> {
        self.poses += p.len();
        Ok(())
    }
    fn points(&mut self, _: &PointChunkHeader, p: &[WorldPoint]) -> Result<(), Self::Error> {
        self.points += p.len();
        Ok(())
    }
}

fn watched<R>(f: impl FnOnce() -> R) -> (R, u64) {
    ALLOCATIONS.with(|a| a.set(0));
    WATCHING.with(|w| w.set(true));
    let r = f();
    WATCHING.with(|w| w.set(false));
    (r, ALLOCATIONS.with(|a| a.get()))
}

fn run_watched(config: EstimatorConfig) -> (Tally, u64) {
    let (imu, scans) = data::lidar_scenario();
    let estimator = Estimator::new(config, &Calibration::identity()).expect("valid");
    // The input stage the daemon and `kestrel process` drive, with its boxes made here.
    let mut input = Input::new(estimator, DEFAULT_SCAN_QUEUE);
    let mut sink = Tally::default();
    let (Ok(()), allocations) = watched(|| {
        replay(&mut input, imu.iter().copied(), scans.iter(), std::iter::empty(), &mut sink, |_, _| {}, |_| {})
    });
    (sink, allocations)
}

#[test]
fn the_watcher_sees_allocations() {
    let (v, n) = watched(|| vec![1u8; 10]);
    assert_eq!(v.len(), 10);
    assert!(n >= 1);
}

#[test]
fn push_imu_and_push_scan_allocate_nothing_after_new() {
    let (sink, allocations) = run_watched(EstimatorConfig::default());
    assert!(
        sink.events >= 3 && sink.poses > 10_000 && sink.points > 100_000,
        "the run did the work: {} {} {}",
        sink.events,
        sink.poses,
        sink.points
    );
    assert_eq!(allocations, 0);
}

#[test]
fn overflowing_buffers_allocate_nothing_either() {
    // A phase buffer of 2 s and a scan buffer of 20 scans: the 30 s motion overflows both.
    let mut config = EstimatorConfig::default();
    config.integrator.max_phase_samples = 800;
    config.scans.max_scans = 20;
    config.scans.max_points = 20 * 700;
    let (sink, allocations) = run_watched(config);
    assert!(sink.poses > 10_000);
    assert_eq!(allocations, 0);
}

#[test]
fn the_scan_matching_correction_allocates_nothing_either() {
    // Real scans (the scan_tools demo) under the IMU scenario: every scan is deskewed,
    // matched against the submap, fused, offered as keyframe, and the history overflows
    // and is trimmed.
    let config = EstimatorConfig {
        correction: kestrel_method::estimator::Correction::ScanMatching,
        ..EstimatorConfig::default()
    };
    let (imu, scans) = data::lidar_scenario();
    let estimator = Estimator::new(config, &Calibration::identity()).expect("valid");
    let mut input = Input::new(estimator, DEFAULT_SCAN_QUEUE);
    let mut sink = Tally::default();
    let (Ok(()), allocations) = watched(|| {
        replay(&mut input, imu.iter().copied(), scans.iter(), std::iter::empty(), &mut sink, |_, _| {}, |_| {})
    });
    let stats = input.estimator().match_stats().expect("scan matching ran");
    assert!(
        stats.fused + stats.refused + stats.failed > 100 && sink.poses > 10_000 && sink.points > 100_000,
        "the run did the work: {stats:?}, {} poses, {} points",
        sink.poses,
        sink.points
    );
    assert_eq!(allocations, 0);
}
