//! What a receive loop waits on: subscribers with their paired listener ([`Wakeable`]),
//! and how it waits ([`WaitMode`]). The bus's ports implement it; the receive loop uses it.

use std::time::{Duration, Instant};

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2_cal::event::event_state::EventActivation;
pub use kestrel_config::WaitMode;

use crate::Ipc;
use crate::alarm::Alarm;
use crate::fast::Fast;
use crate::settings::EVENT_NOTIFIER_DEAD;

/// A subscriber's listener: of the topic's `ipc::Service` event service (a file
/// descriptor, for a WaitSet), or of its [`Fast`] one (a semaphore, waited on directly).
#[derive(Debug)]
pub enum WakeListener {
    /// For [`WaitMode::Waitset`].
    Waitset(Listener<Ipc>),
    /// For [`WaitMode::Event`].
    Event(Listener<Fast>),
}

impl WakeListener {
    /// The listener a WaitSet can attach, if this is one.
    pub fn for_waitset(&self) -> Option<&Listener<Ipc>> {
        match self {
            Self::Waitset(l) => Some(l),
            Self::Event(_) => None,
        }
    }

    /// Sleeps until a publisher notifies or `timeout` passes, consuming every pending
    /// notification; returns (woken, a publisher's process died). On a semaphore listener
    /// this starts an [`Alarm`] for the call (iceoryx2's own `timed_wait` there polls).
    pub fn timed_wait(&self, timeout: Duration) -> Result<(bool, bool), ListenerWaitError> {
        let mut died = false;
        let mut on_event = |e: EventActivation| {
            died |= e.id.as_value() == EVENT_NOTIFIER_DEAD;
        };
        let n = match self {
            Self::Waitset(l) => l.timed_wait(&mut on_event, timeout)?,
            Self::Event(l) => {
                let until = Instant::now() + timeout;
                // Checked before the alarm so that a zero timeout costs no timer.
                let n = l.try_wait(&mut on_event)?;
                if n > 0 || timeout.is_zero() {
                    n
                } else {
                    let _alarm = Alarm::start(timeout.min(crate::receive::POLL_INTERVAL))
                        .map_err(|_| ListenerWaitError::InternalFailure)?;
                    loop {
                        match l.blocking_wait(&mut on_event) {
                            Ok(n) if n > 0 => break n,
                            Ok(_) | Err(ListenerWaitError::InterruptSignal) if Instant::now() < until => {}
                            Ok(_) | Err(ListenerWaitError::InterruptSignal) => break 0,
                            Err(e) => return Err(e),
                        }
                    }
                }
            }
        };
        Ok((n > 0, died))
    }

    /// Sleeps until a publisher notifies or a signal arrives (an [`Alarm`] of the calling
    /// thread), consuming every pending notification; returns (woken, a publisher's process
    /// died). A signal is `Ok((false, _))`.
    pub fn wait(&self) -> Result<(bool, bool), ListenerWaitError> {
        let mut died = false;
        let mut on_event = |e: EventActivation| {
            died |= e.id.as_value() == EVENT_NOTIFIER_DEAD;
        };
        let n = match self {
            Self::Waitset(l) => l.blocking_wait(&mut on_event),
            Self::Event(l) => l.blocking_wait(&mut on_event),
        };
        match n {
            Ok(n) => Ok((n > 0, died)),
            Err(ListenerWaitError::InterruptSignal) => Ok((false, died)),
            Err(e) => Err(e),
        }
    }

    /// Consumes pending notifications without sleeping; returns (any, a publisher's
    /// process died).
    pub fn try_wait(&self) -> Result<(bool, bool), ListenerWaitError> {
        let mut died = false;
        let mut on_event = |e: EventActivation| {
            died |= e.id.as_value() == EVENT_NOTIFIER_DEAD;
        };
        let n = match self {
            Self::Waitset(l) => l.try_wait(&mut on_event)?,
            Self::Event(l) => l.try_wait(&mut on_event)?,
        };
        Ok((n > 0, died))
    }
}

/// Anything the receive loop can wait on: a subscriber with its paired listener.
pub trait Wakeable {
    /// The listener of the paired event service (none when opened for busy-polling or
    /// never to be woken).
    fn listener(&self) -> Option<&WakeListener>;
    /// True when at least one sample waits.
    fn has_samples(&self) -> bool;
    /// Consumes pending wake-ups; returns true when a publisher's process died.
    fn clear_wakeups(&self) -> bool {
        // A failing listener only means no wake-up to consume; the samples are read anyway.
        self.listener().and_then(|l| l.try_wait().ok()).is_some_and(|(_, died)| died)
    }
}
