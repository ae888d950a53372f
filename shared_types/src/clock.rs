//! The one clock of kestrel: `CLOCK_MONOTONIC` in nanoseconds.
//!
//! Every stamp on the bus comes from here, so a stamp from one process can be compared with
//! a stamp from another on the same host. Python reads the same clock with
//! `time.clock_gettime_ns(time.CLOCK_MONOTONIC)`, C with `clock_gettime(CLOCK_MONOTONIC)`.

/// Nanoseconds of `CLOCK_MONOTONIC` (time since boot, not counting suspend).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux,
    // so the call cannot fail.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Seconds from nanoseconds, for printing and for the method's `f64` arithmetic.
pub fn ns_to_s(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

/// Nanoseconds from seconds, rounded to the nearest nanosecond; negative input gives 0.
pub fn s_to_ns(s: f64) -> u64 {
    if s <= 0.0 { 0 } else { (s * 1e9).round() as u64 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_never_goes_back() {
        let a = monotonic_ns();
        let b = monotonic_ns();
        assert!(b >= a);
        assert!(a > 0);
    }

    #[test]
    fn seconds_round_trip() {
        assert_eq!(s_to_ns(1.5), 1_500_000_000);
        assert_eq!(s_to_ns(-3.0), 0);
        assert!((ns_to_s(2_500_000_000) - 2.5).abs() < 1e-12);
    }
}
