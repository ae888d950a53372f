//! A periodic signal to one thread, so that a wait on a semaphore listener ends at the tick.
//!
//! [`crate::fast::Fast`]'s listener offers two waits: `timed_wait`, which iceoryx2-bb-posix
//! implements for a `CLOCK_MONOTONIC` semaphore as an adaptive wait (thousands of
//! `sched_yield`s, then short sleeps, polling the semaphore: measured at 94 % of a core in
//! kestrel-estimator at 1 kHz), and `blocking_wait`, a plain `sem_wait` (a futex: no CPU
//! while asleep). `sem_wait` ends with `EINTR` when a signal handler installed without
//! `SA_RESTART` runs on the waiting thread, so an [`Alarm`] is a POSIX timer on
//! `CLOCK_MONOTONIC` that sends [`signal`] to the thread that started it, every period.
//!
//! A signal that lands while the thread is not asleep is lost for that wait: the thread then
//! sleeps until the next one, so a tick is at most one period late. Other blocking calls on
//! that thread can see `EINTR` too; Rust's standard I/O and iceoryx2's ports retry or
//! report them, and a kestrel receive loop blocks nowhere else.

use std::sync::Once;
use std::time::Duration;

/// The signal an [`Alarm`] sends: a real-time signal above glibc's own.
pub fn signal() -> libc::c_int {
    libc::SIGRTMIN() + 5
}

extern "C" fn on_alarm(_: libc::c_int) {}

fn install_handler() -> std::io::Result<()> {
    static INSTALL: Once = Once::new();
    let mut result = Ok(());
    INSTALL.call_once(|| {
        // SAFETY: a zeroed sigaction is valid; the handler is async-signal-safe (empty).
        unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = on_alarm as extern "C" fn(libc::c_int) as usize;
            // No SA_RESTART: that is the point, sem_wait must end.
            action.sa_flags = 0;
            libc::sigemptyset(&mut action.sa_mask);
            if libc::sigaction(signal(), &action, std::ptr::null_mut()) != 0 {
                result = Err(std::io::Error::last_os_error());
            }
        }
    });
    result
}

/// A POSIX timer that signals the thread that created it every period, until dropped.
#[derive(Debug)]
pub struct Alarm {
    timer: libc::timer_t,
}

impl Alarm {
    /// Starts signalling the calling thread every `period`.
    pub fn start(period: Duration) -> std::io::Result<Self> {
        let alarm = Self::unarmed()?;
        let period = period.max(Duration::from_micros(100));
        alarm.set(Timespec::Relative(period), period)?;
        Ok(alarm)
    }

    /// A timer of the calling thread that does not run until [`Alarm::at`].
    pub fn unarmed() -> std::io::Result<Self> {
        install_handler()?;
        // SAFETY: sigevent is plain data; the fields set are those SIGEV_THREAD_ID reads;
        // timer_create writes the timer id; gettid has no preconditions.
        unsafe {
            let mut event: libc::sigevent = std::mem::zeroed();
            event.sigev_notify = libc::SIGEV_THREAD_ID;
            event.sigev_signo = signal();
            event.sigev_notify_thread_id = libc::gettid();
            let mut timer: libc::timer_t = std::mem::zeroed();
            if libc::timer_create(libc::CLOCK_MONOTONIC, &mut event, &mut timer) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(Self { timer })
        }
    }

    /// Signals once at `deadline_ns` of `CLOCK_MONOTONIC` ([`kestrel_types::clock`]), then
    /// every `then` (zero: only once); replaces whatever was set before. One syscall.
    pub fn at(&self, deadline_ns: u64, then: Duration) -> std::io::Result<()> {
        self.set(Timespec::Absolute(deadline_ns), then)
    }

    fn set(&self, first: Timespec, interval: Duration) -> std::io::Result<()> {
        let spec = |d: Duration| libc::timespec {
            tv_sec: d.as_secs() as libc::time_t,
            tv_nsec: d.subsec_nanos() as libc::c_long,
        };
        let (flags, value) = match first {
            Timespec::Relative(d) => (0, spec(d)),
            // A deadline already past still fires (at once): the kernel takes it as is, but
            // a zero value would disarm the timer.
            Timespec::Absolute(ns) => (libc::TIMER_ABSTIME, spec(Duration::from_nanos(ns.max(1)))),
        };
        let value = libc::itimerspec { it_interval: spec(interval), it_value: value };
        // SAFETY: the timer was created by `unarmed` and lives as long as self.
        if unsafe { libc::timer_settime(self.timer, flags, &value, std::ptr::null_mut()) } != 0 {
            return Err(std::io::Error::last_os_error());
        }
        Ok(())
    }
}

enum Timespec {
    Relative(Duration),
    Absolute(u64),
}

// SAFETY: a timer id is a process-wide kernel handle, usable from any thread; the signal
// still goes to the thread that created it (the anticipation of `crate::anticipate` makes a
// new one when another thread waits).
unsafe impl Send for Alarm {}

impl Drop for Alarm {
    fn drop(&mut self) {
        // SAFETY: the timer was created by `unarmed` and is deleted once.
        unsafe { libc::timer_delete(self.timer) };
    }
}
