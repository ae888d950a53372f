//! Waking just before a periodic source's next sample: a semaphore listener that learns when
//! its samples arrive, sleeps until shortly before the next one is due and spins for it.
//!
//! A sleeping thread is woken by the kernel; on this 2-vCPU virtual machine that costs
//! 10–40 µs a hop (an idle vCPU must be woken by the host too), on bare metal with deep idle
//! states still several µs. A thread that is already running when the sample lands sees it
//! within a fraction of a µs, and the publisher's `sem_post` then finds no waiter and makes
//! no syscall. IMU samples, and the poses made from them, come at a steady rate, so the next
//! arrival can be predicted: a one-shot timer ([`Alarm`]) ends the sleep a `lead` before it,
//! and the listener polls its semaphore (`sem_trywait`, no syscall) until the sample is
//! there, or gives up at the end of the window and sleeps as before.
//!
//! The cost is bounded by the budget, a share of the source's period: the spin window, from
//! the wake-up on, never exceeds it. The prediction is the lower envelope of the latest
//! arrivals projected to the next slot (a sample is late by its publisher's own wake-up or
//! read, never early), the period comes from the span of the last `HISTORY` (64) arrivals, and
//! the lead is the 90th percentile of how late the timer woke the thread. A source that is
//! not periodic enough (fewer than a quarter of a window of [`WINDOW`] predictions within
//! their spin window) is left alone for [`PAUSE_NS`] and then learnt again.
//!
//! It is off by default (`[bus] spin_budget = 0`) because on this project's 2-vCPU virtual
//! machine it loses (`kestrel bench --modes event --spin-budget B`, 2026-12-23): the
//! one-shot timer itself wakes the thread 28 µs late at the median and 63 µs at p99 (an idle
//! vCPU is woken by the host, like any other wake-up), the bench's publisher is as late
//! behind its own deadlines, so a window that catches most samples costs 5–10 % of a core
//! per process, and three busy threads on two vCPUs then delay the publisher itself:
//! end-to-end p50 / p99 went from 36.7 / 93 µs (budget 0) to 42.7 / 101 (0.05), 52.4 / 173
//! (0.1) and 49.4 / 270 µs (0.2); with the estimator alone anticipating, its hop fell from
//! 22 to 14 µs but the consumer's rose from 12 to 19 µs. On a machine whose timers are
//! punctual and with a core to spare it is worth measuring there with the same command.

use kestrel_types::clock::monotonic_ns;

use crate::alarm::Alarm;

/// The default share of a source's period a listener may spend spinning around each
/// expected sample (the `[bus] spin_budget` key): 0, off (see the module's last paragraph).
pub const DEFAULT_SPIN_BUDGET: f64 = kestrel_config::DEFAULT_SPIN_BUDGET;

/// Predictions per adaptation step.
pub const WINDOW: u32 = 32;
/// How long an unpredictable source is left alone before it is learnt again.
pub const PAUSE_NS: u64 = 1_000_000_000;
/// Arrivals remembered: the period comes from their span, the prediction from the latest
/// [`ENVELOPE`] of them.
const HISTORY: usize = 64;
/// Arrivals whose projection to the next slot make the prediction: a sample is never early
/// (its publisher is late by a wake-up or a read, never early), so the earliest projections
/// (the second earliest, to pass over one odd sample) say when the next one can come first.
const ENVELOPE: usize = 16;
/// Timer wake-ups whose lateness the lead covers (its 90th percentile).
const LATENESS: usize = 32;
/// Spare time added to the lead.
const MARGIN_NS: u64 = 2_000;
/// Sources faster than this are not anticipated (the window would be a few hundred ns);
/// slower ones than [`MAX_PERIOD_NS`] neither (nothing to gain).
const MIN_PERIOD_NS: u64 = 50_000;
const MAX_PERIOD_NS: u64 = 1_000_000_000;

/// How an arrival was seen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Arrival {
    /// Caught while spinning: its time is exact.
    Caught,
    /// Before the spin began (it woke the thread, or was there at the first look): its time
    /// is when the thread saw it, later than the arrival.
    Early,
    /// With no prediction in force (learning, paused, or after a miss).
    Unplanned,
}

/// What anticipation did so far (for `kestrel bench` and the tests).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AnticipationStats {
    /// Samples caught while spinning.
    pub caught: u64,
    /// Samples that came before the spin began.
    pub early: u64,
    /// Spins that ended without a sample.
    pub missed: u64,
    /// Nanoseconds spent spinning.
    pub spin_ns: u64,
    /// Times the source was found too irregular and left alone for a while.
    pub pauses: u64,
    /// The current lead, ns (0 while not anticipating).
    pub lead_ns: u64,
}

/// The state of one listener's anticipation.
#[derive(Debug)]
pub struct Anticipator {
    budget: f64,
    /// The latest arrivals, a ring.
    history: [u64; HISTORY],
    n_history: usize,
    /// Where the next arrival goes in `history`.
    head: usize,
    period: u64,
    /// The predicted earliest arrival of the next sample (0: none).
    next: u64,
    /// How late the timer woke the thread, a ring.
    lateness: [u64; LATENESS],
    n_lateness: usize,
    lead: u64,
    window_n: u32,
    window_near: u32,
    paused_until: u64,
    /// The one-shot timer, and the thread it signals.
    alarm: Option<(Alarm, libc::pid_t)>,
    stats: AnticipationStats,
}

/// When to wake and how long to spin for the next sample, CLOCK_MONOTONIC ns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Plan {
    /// End the sleep here.
    pub wake_at: u64,
    /// Give up spinning here.
    pub spin_end: u64,
}

fn median(values: &mut [u64]) -> u64 {
    values.sort_unstable();
    values[values.len() / 2]
}

impl Anticipator {
    /// `budget` is the share of the period the spin window may take (0 turns it off).
    pub(crate) fn new(budget: f64) -> Self {
        Self {
            budget: if budget.is_finite() { budget.clamp(0.0, 0.5) } else { 0.0 },
            history: [0; HISTORY],
            n_history: 0,
            head: 0,
            period: 0,
            next: 0,
            lateness: [0; LATENESS],
            n_lateness: 0,
            lead: 0,
            window_n: 0,
            window_near: 0,
            paused_until: 0,
            alarm: None,
            stats: AnticipationStats::default(),
        }
    }

    /// Whether it anticipates at all (a budget above 0).
    pub(crate) fn enabled(&self) -> bool {
        self.budget > 0.0
    }

    pub(crate) fn stats(&self) -> AnticipationStats {
        AnticipationStats { lead_ns: if self.next == 0 { 0 } else { self.lead }, ..self.stats }
    }

    /// The whole spin window, from the wake-up on.
    fn window(&self) -> u64 {
        (self.period as f64 * self.budget) as u64
    }

    /// The plan for the next sample at `now`, if one is predicted and not overdue.
    pub(crate) fn plan(&self, now: u64) -> Option<Plan> {
        if self.next == 0 || now < self.paused_until {
            return None;
        }
        let wake_at = self.next.saturating_sub(self.lead);
        let plan = Plan { wake_at, spin_end: wake_at + self.window() };
        // An overdue sample (a gap in the source) is waited for asleep.
        (now < plan.spin_end).then_some(plan)
    }

    /// Arms the one-shot timer of the calling thread for `at` (creating it on first use, or
    /// again when another thread waits now).
    pub(crate) fn arm(&mut self, at: u64) -> std::io::Result<()> {
        // SAFETY: gettid has no preconditions.
        let tid = unsafe { libc::gettid() };
        if self.alarm.as_ref().is_none_or(|(_, t)| *t != tid) {
            self.alarm = Some((Alarm::unarmed()?, tid));
        }
        match &self.alarm {
            Some((alarm, _)) => alarm.at(at, std::time::Duration::ZERO),
            None => Ok(()),
        }
    }

    /// The timer meant for `wake_at` woke the thread at `now`.
    pub(crate) fn woke(&mut self, wake_at: u64, now: u64) {
        self.lateness[self.n_lateness % LATENESS] = now.saturating_sub(wake_at);
        self.n_lateness += 1;
        let n = self.n_lateness.min(LATENESS);
        let mut late = self.lateness;
        let late = &mut late[..n];
        late.sort_unstable();
        let p90 = late[(n - 1) * 9 / 10];
        self.lead = (p90 + MARGIN_NS).min(self.window());
    }

    pub(crate) fn spun(&mut self, ns: u64) {
        self.stats.spin_ns += ns;
    }

    /// The spin ended without a sample.
    pub(crate) fn missed(&mut self) {
        self.stats.missed += 1;
        // The late sample, when it comes, is taken as unplanned.
        self.next = 0;
        self.end_of_prediction(monotonic_ns(), false);
    }

    /// The `back`-th latest arrival (0: the latest).
    fn arrival(&self, back: usize) -> u64 {
        self.history[(self.head + HISTORY - 1 - back) % HISTORY]
    }

    /// The period from the span of the history: the median interval says how many periods
    /// a span of 16 arrivals holds, that span's period how many the whole history holds.
    fn learn_period(&self) -> Option<u64> {
        let n = self.n_history.min(HISTORY);
        if n < ENVELOPE + 1 {
            return None;
        }
        let mut intervals = [0u64; ENVELOPE];
        for (i, v) in intervals.iter_mut().enumerate() {
            *v = self.arrival(i).saturating_sub(self.arrival(i + 1));
        }
        let mut period = median(&mut intervals);
        for span in [ENVELOPE, n - 1] {
            let dt = self.arrival(0).saturating_sub(self.arrival(span));
            let periods = (dt as f64 / period.max(1) as f64).round();
            if periods < 1.0 {
                return None;
            }
            period = (dt as f64 / periods) as u64;
        }
        Some(period)
    }

    /// A sample was seen at `t`.
    pub(crate) fn arrived(&mut self, t: u64, how: Arrival) {
        if self.budget <= 0.0 {
            return;
        }
        let predicted = self.next != 0;
        self.history[self.head] = t;
        self.head = (self.head + 1) % HISTORY;
        self.n_history += 1;
        match how {
            Arrival::Caught => self.stats.caught += 1,
            Arrival::Early if predicted => self.stats.early += 1,
            _ => {}
        }
        if predicted {
            // An early sample was predicted well and found the thread asleep (or just
            // waking): the timer was late, not the prediction wrong.
            self.end_of_prediction(t, how != Arrival::Unplanned);
        }
        if t < self.paused_until {
            self.next = 0;
            return;
        }
        self.period = match self.learn_period() {
            Some(p) if (MIN_PERIOD_NS..=MAX_PERIOD_NS).contains(&p) => p,
            _ => {
                self.next = 0;
                return;
            }
        };
        if self.lead == 0 {
            self.lead = self.window() / 2;
        }
        // The second earliest projection of the latest arrivals to the next slot.
        let (mut first, mut second) = (u64::MAX, u64::MAX);
        for back in 0..ENVELOPE {
            let projected = self.arrival(back) + (back as u64 + 1) * self.period;
            if projected < first {
                second = first;
                first = projected;
            } else if projected < second {
                second = projected;
            }
        }
        self.next = second;
    }

    /// Counts one prediction into the window; pauses at its end when most samples came
    /// outside the spin window.
    fn end_of_prediction(&mut self, now: u64, near: bool) {
        self.window_n += 1;
        self.window_near += u32::from(near);
        if self.window_n < WINDOW {
            return;
        }
        if self.window_near < WINDOW / 4 {
            self.stats.pauses += 1;
            self.paused_until = now + PAUSE_NS;
            self.next = 0;
            self.n_history = 0;
        }
        self.window_n = 0;
        self.window_near = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: u64 = 1_000_000;
    const T0: u64 = 5_000_000_000;

    /// Lateness of the k-th sample behind its slot: 10–40 µs, never early, a fixed pattern.
    fn late(k: u64) -> u64 {
        10_000 + (k * 7_919) % 30_000
    }

    /// An anticipator that saw `n` samples of a 1 kHz source late by [`late`].
    fn learnt(budget: f64, n: u64) -> Anticipator {
        let mut a = Anticipator::new(budget);
        for k in 0..n {
            a.arrived(T0 + k * P + late(k), Arrival::Caught);
        }
        a
    }

    #[test]
    fn the_period_of_a_late_source_is_learnt_exactly() {
        let a = learnt(0.05, HISTORY as u64 + 10);
        assert!(a.period.abs_diff(P) < 1_000, "{}", a.period);
    }

    #[test]
    fn the_prediction_is_the_earliest_the_next_sample_comes_and_fits_the_budget() {
        let n = HISTORY as u64;
        let a = learnt(0.05, n);
        let slot = T0 + n * P;
        let plan = a.plan(slot - P / 2).expect("a plan");
        // Never later than the slot plus the least lateness seen (10 µs) and a little.
        assert!(a.next <= slot + 15_000 && a.next >= slot, "next {} slot {slot}", a.next);
        assert!(plan.wake_at < a.next && plan.spin_end - plan.wake_at <= P / 20 + 1_000, "{plan:?}");
    }

    #[test]
    fn without_a_budget_nothing_is_predicted() {
        let a = learnt(0.0, HISTORY as u64);
        assert_eq!(a.plan(T0 + HISTORY as u64 * P - P / 2), None);
    }

    #[test]
    fn the_lead_covers_how_late_the_timer_wakes_within_the_window() {
        let mut a = learnt(0.05, HISTORY as u64);
        for k in 0..LATENESS as u64 {
            a.woke(1_000, 1_000 + 5_000 + (k % 10) * 1_000);
        }
        // 90th percentile 13 µs, plus the margin.
        assert_eq!(a.lead, 13_000 + MARGIN_NS);
        for _ in 0..LATENESS {
            a.woke(1_000, 1_000 + 400_000);
        }
        assert_eq!(a.lead, a.window());
    }

    #[test]
    fn an_irregular_source_is_left_alone_for_a_while() {
        let mut a = learnt(0.05, HISTORY as u64);
        let mut t = T0 + HISTORY as u64 * P;
        for _ in 0..2 * WINDOW {
            a.missed();
            t += 3 * P / 2;
            a.arrived(t, Arrival::Unplanned);
        }
        assert!(a.stats().pauses >= 1);
        assert_eq!(a.plan(t + P / 2), None);
    }

    #[test]
    fn an_overdue_sample_is_waited_for_asleep() {
        let n = HISTORY as u64;
        let a = learnt(0.05, n);
        assert!(a.plan(T0 + n * P + P / 10).is_none());
    }
}
