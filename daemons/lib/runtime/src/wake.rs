//! What a receive loop waits on: subscribers with their paired listener ([`Wakeable`]),
//! and how it waits ([`WaitMode`]). The bus's ports implement it; the receive loop uses it.

use iceoryx2::port::listener::Listener;
pub use kestrel_config::WaitMode;

use crate::Ipc;
use crate::settings::EVENT_NOTIFIER_DEAD;

/// Anything the receive loop can wait on: a subscriber with its paired listener.
pub trait Wakeable {
    /// The listener of the paired event service (none when opened for busy-polling).
    fn listener(&self) -> Option<&Listener<Ipc>>;
    /// True when at least one sample waits.
    fn has_samples(&self) -> bool;
    /// Consumes pending wake-ups; returns true when a publisher's process died.
    fn clear_wakeups(&self) -> bool {
        let mut publisher_died = false;
        if let Some(listener) = self.listener() {
            // A failing listener only means no wake-up to consume; the samples are read anyway.
            let _ = listener.try_wait(|event| {
                if event.id.as_value() == EVENT_NOTIFIER_DEAD {
                    publisher_died = true;
                }
            });
        }
        publisher_died
    }
}
