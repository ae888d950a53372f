//! Waiting for a moment on kestrel's clock, for sources that publish at recorded or
//! simulated times.

use std::time::Duration;

use kestrel_types::clock;

/// Sleeps until `CLOCK_MONOTONIC` reads `stamp_ns`, but at most `at_most` (so a loop still
/// sees shutdown requests and housekeeping in time). Returns at once for a past stamp.
pub fn sleep_until(stamp_ns: u64, at_most: Duration) {
    let wait = Duration::from_nanos(stamp_ns.saturating_sub(clock::monotonic_ns())).min(at_most);
    if !wait.is_zero() {
        std::thread::sleep(wait);
    }
}
