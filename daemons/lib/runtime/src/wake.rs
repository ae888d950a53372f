//! What a receive loop waits on: subscribers with their paired listener ([`Wakeable`]),
//! and how it waits ([`WaitMode`]). The bus's ports implement it; the receive loop uses it.

use core::cell::RefCell;
use std::time::{Duration, Instant};

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2_cal::event::event_state::EventActivation;
pub use kestrel_config::WaitMode;

use crate::Ipc;
use crate::alarm::Alarm;
use crate::anticipate::{AnticipationStats, Anticipator, Arrival};
use crate::fast::Fast;
use crate::settings::EVENT_NOTIFIER_DEAD;

/// A subscriber's listener: of the topic's `ipc::Service` event service (a file
/// descriptor, for a WaitSet), or of its [`Fast`] one (a semaphore, waited on directly,
/// with the anticipation of [`crate::anticipate`]).
#[derive(Debug)]
pub enum WakeListener {
    /// For [`WaitMode::Waitset`].
    Waitset(Listener<Ipc>),
    /// For [`WaitMode::Event`].
    Event(Listener<Fast>, Box<RefCell<Anticipator>>),
}

impl WakeListener {
    /// The listener a WaitSet can attach, if this is one.
    pub fn for_waitset(&self) -> Option<&Listener<Ipc>> {
        match self {
            Self::Waitset(l) => Some(l),
            Self::Event(..) => None,
        }
    }

    /// A semaphore listener that anticipates its samples with `spin_budget` of their period
    /// ([`crate::anticipate`]; 0: it only sleeps).
    pub fn event(listener: Listener<Fast>, spin_budget: f64) -> Self {
        Self::Event(listener, Box::new(RefCell::new(Anticipator::new(spin_budget))))
    }

    /// What anticipation did so far (zero for a WaitSet listener).
    pub fn anticipation(&self) -> AnticipationStats {
        match self {
            Self::Waitset(_) => AnticipationStats::default(),
            Self::Event(_, a) => a.borrow().stats(),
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
            Self::Event(l, a) => {
                let until = Instant::now() + timeout;
                // Checked before the alarm so that a zero timeout costs no timer.
                let n = l.try_wait(&mut on_event)?;
                if n > 0 || timeout.is_zero() {
                    if n > 0 && a.borrow().enabled() {
                        a.borrow_mut().arrived(kestrel_types::clock::monotonic_ns(), Arrival::Unplanned);
                    }
                    n
                } else {
                    let _alarm = Alarm::start(timeout.min(crate::receive::POLL_INTERVAL))
                        .map_err(|_| ListenerWaitError::InternalFailure)?;
                    loop {
                        let (woken, dead) = anticipating_wait(l, &mut a.borrow_mut())?;
                        died |= dead;
                        if woken {
                            break 1;
                        }
                        if Instant::now() >= until {
                            break 0;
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
        match self {
            Self::Waitset(l) => {
                let woken = woken(l.blocking_wait(&mut on_event))?;
                Ok((woken, died))
            }
            Self::Event(l, a) => anticipating_wait(l, &mut a.borrow_mut()),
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
            Self::Event(l, _) => l.try_wait(&mut on_event)?,
        };
        Ok((n > 0, died))
    }
}

/// One wait on a semaphore listener: until a sample, or a signal other than the
/// anticipation's own timer; sleeps until shortly before a predicted sample and spins for it
/// ([`crate::anticipate`]). Returns (woken, a publisher's process died).
fn anticipating_wait(l: &Listener<Fast>, a: &mut Anticipator) -> Result<(bool, bool), ListenerWaitError> {
    use kestrel_types::clock::monotonic_ns;
    let mut died = false;
    let mut on_event = |e: EventActivation| {
        died |= e.id.as_value() == EVENT_NOTIFIER_DEAD;
    };
    // Without a budget no clock is read: the plain sleep below.
    let planned = if a.enabled() {
        let now = monotonic_ns();
        a.plan(now).map(|plan| (plan, now))
    } else {
        None
    };
    if let Some((plan, now)) = planned {
        let mut asleep = false;
        if now < plan.wake_at {
            a.arm(plan.wake_at).map_err(|_| ListenerWaitError::InternalFailure)?;
            asleep = true;
            match l.blocking_wait(&mut on_event) {
                Ok(n) if n > 0 => {
                    a.arrived(monotonic_ns(), Arrival::Early);
                    return Ok((true, died));
                }
                Ok(_) | Err(ListenerWaitError::InterruptSignal) => {}
                Err(e) => return Err(e),
            }
            let now = monotonic_ns();
            if now < plan.wake_at {
                // Another signal (the loop's tick alarm): the caller looks at its clock; the
                // next call sleeps again until the wake-up.
                return Ok((false, died));
            }
            a.woke(plan.wake_at, now);
        }
        let start = monotonic_ns();
        let mut first = true;
        loop {
            if l.try_wait(&mut on_event)? > 0 {
                let t = monotonic_ns();
                a.spun(t - start);
                // There at the first look after a sleep: it came before the spin began.
                let how = if first && asleep { Arrival::Early } else { Arrival::Caught };
                a.arrived(t, how);
                return Ok((true, died));
            }
            first = false;
            let t = monotonic_ns();
            if t >= plan.spin_end {
                a.spun(t - start);
                a.missed();
                break;
            }
            core::hint::spin_loop();
        }
    }
    let woken = woken(l.blocking_wait(&mut on_event))?;
    if woken && a.enabled() {
        a.arrived(monotonic_ns(), Arrival::Unplanned);
    }
    Ok((woken, died))
}

/// A blocking wait's outcome: woken by a notification, or not (a signal ended it).
fn woken(waited: Result<u64, ListenerWaitError>) -> Result<bool, ListenerWaitError> {
    match waited {
        Ok(n) => Ok(n > 0),
        Err(ListenerWaitError::InterruptSignal) => Ok(false),
        Err(e) => Err(e),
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
