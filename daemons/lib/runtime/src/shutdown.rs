//! Clean exit on SIGINT and SIGTERM.
//!
//! One process-wide latch, set by the signal handler and read by every loop: the receive
//! loop, acquisition loops, a blocked publish. iceoryx2's own signal handling is switched
//! off on every node and wait set, because its flag is consumed by the first reader and a
//! second loop would never see the request.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Once, OnceLock};
use std::time::{Duration, Instant};

static REQUESTED: AtomicBool = AtomicBool::new(false);
static INSTALL: Once = Once::new();
/// When this process first saw the request (a signal handler cannot read the clock safely).
static SEEN_AT: OnceLock<Instant> = OnceLock::new();

/// Installs the SIGINT/SIGTERM handlers (idempotent). After this, the signals no longer
/// kill the process: they set the latch, and interrupted waits return early.
pub fn install() {
    INSTALL.call_once(|| {
        for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            // SAFETY: the action only stores to an atomic, which is async-signal-safe.
            let result =
                unsafe { signal_hook::low_level::register(signal, || REQUESTED.store(true, Ordering::SeqCst)) };
            // If the OS refuses, the default action (exit) remains: safe, only less clean.
            if let Err(e) = result {
                tracing::warn!(signal, error = %e, "cannot install the signal handler");
            }
        }
    });
}

/// True once SIGINT or SIGTERM arrived, or [`request`] was called.
pub fn requested() -> bool {
    let requested = REQUESTED.load(Ordering::SeqCst);
    if requested {
        SEEN_AT.get_or_init(Instant::now);
    }
    requested
}

/// How long ago this process first saw the stop request; `None` before it.
pub fn stopping_for() -> Option<Duration> {
    requested().then(|| SEEN_AT.get().map_or(Duration::ZERO, Instant::elapsed))
}

/// Asks every loop of this process to finish, as a signal would.
pub fn request() {
    REQUESTED.store(true, Ordering::SeqCst);
}
