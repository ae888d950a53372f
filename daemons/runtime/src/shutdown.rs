//! Clean exit on SIGINT and SIGTERM.
//!
//! One process-wide latch, set by the signal handler and read by every loop: the receive
//! loop, acquisition loops, a blocked publish. iceoryx2's own signal handling is switched
//! off on every node and wait set, because its flag is consumed by the first reader and a
//! second loop would never see the request.

use std::sync::Once;
use std::sync::atomic::{AtomicBool, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);
static INSTALL: Once = Once::new();

/// Installs the SIGINT/SIGTERM handlers (idempotent). After this, the signals no longer
/// kill the process: they set the latch, and interrupted waits return early.
pub fn install() {
    INSTALL.call_once(|| {
        for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            // SAFETY: the action only stores to an atomic, which is async-signal-safe.
            let result = unsafe {
                signal_hook::low_level::register(signal, || REQUESTED.store(true, Ordering::SeqCst))
            };
            // If the OS refuses, the default action (exit) remains: safe, only less clean.
            if let Err(e) = result {
                tracing::warn!(signal, error = %e, "cannot install the signal handler");
            }
        }
    });
}

/// True once SIGINT or SIGTERM arrived, or [`request`] was called.
pub fn requested() -> bool {
    REQUESTED.load(Ordering::SeqCst)
}

/// Asks every loop of this process to finish, as a signal would.
pub fn request() {
    REQUESTED.store(true, Ordering::SeqCst);
}
