//! The receive loop over several subscribers: sleep on the first one's semaphore (the
//! default), wait on a WaitSet, or busy-poll.

use std::time::{Duration, Instant};

use iceoryx2::prelude::*;

use crate::Ipc;
use crate::bus::BusError;
use crate::shutdown;
use crate::wake::Wakeable;

pub use crate::wake::WaitMode;

/// Why the callback is called.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// Samples may be waiting: drain every subscriber.
    Data,
    /// The tick interval passed: housekeeping, watchdog, periodic output.
    Tick,
    /// The process of some publisher died; its samples stop.
    PublisherDied,
}

/// What the callback wants next.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Keep going.
    Continue,
    /// Leave the loop.
    Stop,
}

/// Why the loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// SIGINT/SIGTERM or [`shutdown::request`].
    Shutdown,
    /// The callback returned [`Flow::Stop`].
    Stopped,
}

fn waitset_err<E: std::error::Error + Send + Sync + 'static>(what: &'static str, e: E) -> BusError {
    BusError::Port { what, service: "(wait set)".to_string(), source: Box::new(e) }
}

/// Waits for samples on `sources` and calls `on_wake` until a shutdown request or
/// [`Flow::Stop`]. `on_wake(Wake::Data)` is called once at the start, for samples that
/// arrived before the loop, and `Wake::Tick` every `tick`.
///
/// The callback drains the subscribers itself (they take `&self`, so it can hold the same
/// references as `sources`).
///
/// In [`WaitMode::Event`] the loop sleeps on the first source alone (a semaphore listener
/// cannot join a WaitSet): put the one whose samples must be seen at once first. The others
/// are looked at on every wake-up and at least every [`POLL_INTERVAL`]; so is the first, for
/// publishers that notify only the `ipc::Service` event (foreign processes).
pub fn run<E: From<BusError>>(
    sources: &[&dyn Wakeable],
    mode: WaitMode,
    tick: Duration,
    mut on_wake: impl FnMut(Wake) -> Result<Flow, E>,
) -> Result<Exit, E> {
    if on_wake(Wake::Data)? == Flow::Stop {
        return Ok(Exit::Stopped);
    }
    match mode {
        WaitMode::Event => run_event(sources, tick, on_wake),
        WaitMode::Waitset => run_waitset(sources, tick, on_wake),
        WaitMode::BusyPoll => run_busy_poll(sources, tick, on_wake),
    }
}

fn run_waitset<E: From<BusError>>(
    sources: &[&dyn Wakeable],
    tick: Duration,
    mut on_wake: impl FnMut(Wake) -> Result<Flow, E>,
) -> Result<Exit, E> {
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|e| waitset_err("creating the wait set", e))?;
    let mut guards = Vec::with_capacity(sources.len());
    for s in sources {
        let Some(listener) = s.listener().and_then(|l| l.for_waitset()) else {
            return Err(BusError::NotWaitable.into());
        };
        guards.push(waitset.attach_notification(listener).map_err(|e| waitset_err("attaching a listener", e))?);
    }
    let mut fired = vec![false; sources.len()];
    let tick_guard = waitset.attach_interval(tick).map_err(|e| waitset_err("attaching the tick", e))?;
    loop {
        if shutdown::requested() {
            return Ok(Exit::Shutdown);
        }
        let mut data = false;
        let mut ticked = false;
        fired.iter_mut().for_each(|f| *f = false);
        waitset
            .wait_and_process_once(|id| {
                if id.has_event_from(&tick_guard) {
                    ticked = true;
                } else if let Some(i) = guards.iter().position(|g| id.has_event_from(g)) {
                    fired[i] = true;
                    data = true;
                }
                CallbackProgression::Continue
            })
            .map_err(|e| waitset_err("waiting", e))?;
        if data {
            // Only the listeners that fired have wake-ups to consume: one syscall each.
            let mut died = false;
            for (s, _) in sources.iter().zip(&fired).filter(|(_, f)| **f) {
                died |= s.clear_wakeups();
            }
            if died && on_wake(Wake::PublisherDied)? == Flow::Stop {
                return Ok(Exit::Stopped);
            }
            if on_wake(Wake::Data)? == Flow::Stop {
                return Ok(Exit::Stopped);
            }
        }
        if ticked && on_wake(Wake::Tick)? == Flow::Stop {
            return Ok(Exit::Stopped);
        }
    }
}

/// The longest a [`WaitMode::Event`] loop sleeps without looking at its sources: the latency
/// of the sources it does not sleep on, when the first one is quiet.
pub const POLL_INTERVAL: Duration = Duration::from_millis(5);

fn run_event<E: From<BusError>>(
    sources: &[&dyn Wakeable],
    tick: Duration,
    mut on_wake: impl FnMut(Wake) -> Result<Flow, E>,
) -> Result<Exit, E> {
    // Without sources the loop only ticks (a WaitSet with nothing attached does the same).
    let listener = match sources.first() {
        None => None,
        Some(first) => match first.listener().filter(|l| l.for_waitset().is_none()) {
            Some(l) => Some(l),
            None => return Err(BusError::NotWaitable.into()),
        },
    };
    // The alarm ends each sleep at least every POLL_INTERVAL (and so the tick is at most
    // that late); a futex wait costs no CPU, unlike the listener's own timed wait.
    let period = tick.min(POLL_INTERVAL);
    let _alarm = match listener {
        Some(_) => Some(crate::alarm::Alarm::start(period).map_err(|e| waitset_err("starting the alarm", e))?),
        None => None,
    };
    let mut next_tick = Instant::now() + tick;
    loop {
        if shutdown::requested() {
            return Ok(Exit::Shutdown);
        }
        let now = Instant::now();
        if now >= next_tick {
            next_tick = now + tick;
            if on_wake(Wake::Tick)? == Flow::Stop {
                return Ok(Exit::Stopped);
            }
            continue;
        }
        let Some(listener) = listener else {
            std::thread::sleep((next_tick - now).min(POLL_INTERVAL));
            continue;
        };
        let (woken, mut died) = listener.wait().map_err(|e| waitset_err("waiting on the listener", e))?;
        let mut data = woken;
        for s in sources.iter().skip(1) {
            died |= s.clear_wakeups();
        }
        if !data {
            data = sources.iter().any(|s| s.has_samples());
        }
        if died && on_wake(Wake::PublisherDied)? == Flow::Stop {
            return Ok(Exit::Stopped);
        }
        if data && on_wake(Wake::Data)? == Flow::Stop {
            return Ok(Exit::Stopped);
        }
    }
}

fn run_busy_poll<E: From<BusError>>(
    sources: &[&dyn Wakeable],
    tick: Duration,
    mut on_wake: impl FnMut(Wake) -> Result<Flow, E>,
) -> Result<Exit, E> {
    let mut next_tick = Instant::now() + tick;
    let mut empty_polls = 0u32;
    loop {
        if shutdown::requested() {
            return Ok(Exit::Shutdown);
        }
        let any = sources.iter().any(|s| s.has_samples());
        if any && on_wake(Wake::Data)? == Flow::Stop {
            return Ok(Exit::Stopped);
        }
        let now = Instant::now();
        if now >= next_tick {
            next_tick = now + tick;
            if on_wake(Wake::Tick)? == Flow::Stop {
                return Ok(Exit::Stopped);
            }
        }
        if any {
            empty_polls = 0;
        } else {
            empty_polls = empty_polls.wrapping_add(1);
            // Not a bare spin: on a companion computer with fewer free cores than spinning
            // threads, the publisher we wait for must get the CPU, so every
            // YIELD_EVERY-th empty poll yields it (with a core to spare a yield returns at
            // once). A yield on every poll, as before, cost a syscall between a sample's
            // arrival and its sight: 6–7 µs for the first hop of `kestrel bench`.
            if empty_polls.is_multiple_of(YIELD_EVERY) {
                std::thread::yield_now();
            } else {
                core::hint::spin_loop();
            }
        }
    }
}

/// Empty polls of a busy-polling loop between two yields of the CPU (a few µs of polling).
pub const YIELD_EVERY: u32 = 64;
