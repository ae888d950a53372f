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
        install_handler()?;
        let period = period.max(Duration::from_micros(100));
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
            let spec = libc::timespec {
                tv_sec: period.as_secs() as libc::time_t,
                tv_nsec: period.subsec_nanos() as libc::c_long,
            };
            let value = libc::itimerspec { it_interval: spec, it_value: spec };
            if libc::timer_settime(timer, 0, &value, std::ptr::null_mut()) != 0 {
                let e = std::io::Error::last_os_error();
                libc::timer_delete(timer);
                return Err(e);
            }
            Ok(Self { timer })
        }
    }
}

impl Drop for Alarm {
    fn drop(&mut self) {
        // SAFETY: the timer was created by `start` and is deleted once.
        unsafe { libc::timer_delete(self.timer) };
    }
}
