//! A receive loop in the event mode with anticipation on (`[bus] spin_budget`) against a
//! 1 kHz publisher: it learns the period and spins for the samples, and it still receives
//! every sample, in order, and ticks; with the budget at 0 it never spins. No timing is
//! asserted (the latency is `kestrel bench`'s), only what anticipation must never break.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use kestrel_runtime::bus::{Bus, Delivery};
use kestrel_runtime::receive::{self, Flow, WaitMode, Wake};
use kestrel_runtime::{BusError, Wakeable};
use kestrel_types::{ImuSample, Topic};

const SAMPLES: u64 = 800;

/// Publishes SAMPLES IMU samples at 1 kHz to a loop with `budget`; returns the seqs it
/// received, its ticks and its anticipation figures.
fn run(name: &str, budget: f64) -> (Vec<u64>, u32, kestrel_runtime::anticipate::AnticipationStats) {
    let prefix = format!("kt_anticipation_{name}_{}", std::process::id());
    let bus = Bus::new(&format!("kt-anticipation-{name}"), &prefix).expect("bus").with_spin_budget(budget);
    let sub = bus.subscriber(kestrel_types::IMU_RAW).expect("subscriber");
    let done = Arc::new(AtomicBool::new(false));
    let publisher = {
        let (prefix, done, name) = (prefix.clone(), Arc::clone(&done), name.to_string());
        std::thread::spawn(move || {
            let bus = Bus::new(&format!("kt-anticipation-{name}-pub"), &prefix).expect("bus");
            let publisher = bus.publisher(kestrel_types::IMU_RAW, Delivery::Lossy).expect("publisher");
            let wait_until = Instant::now() + Duration::from_secs(10);
            while bus.port_counts(Topic::ImuRaw).expect("counts").is_none_or(|c| c.subscribers == 0) {
                assert!(Instant::now() < wait_until, "no subscriber");
                std::thread::sleep(Duration::from_millis(5));
            }
            let start = Instant::now();
            for seq in 0..SAMPLES {
                let deadline = start + Duration::from_millis(seq);
                if let Some(d) = deadline.checked_duration_since(Instant::now()) {
                    std::thread::sleep(d);
                }
                let s = ImuSample::new(kestrel_types::clock::monotonic_ns(), seq, [0.0; 3], [0.0, 0.0, 9.8]);
                publisher.publish(&s).expect("publish");
            }
            std::thread::sleep(Duration::from_millis(100));
            done.store(true, Ordering::SeqCst);
        })
    };
    let mut seqs = Vec::new();
    let mut ticks = 0;
    let sources: [&dyn Wakeable; 1] = [&sub];
    let deadline = Instant::now() + Duration::from_secs(20);
    receive::run::<BusError>(&sources, WaitMode::Event, Duration::from_millis(50), |wake| {
        if wake == Wake::Tick {
            ticks += 1;
        }
        while let Some(s) = sub.receive()? {
            seqs.push(s.payload().seq);
        }
        let over = (seqs.len() as u64 >= SAMPLES && done.load(Ordering::SeqCst)) || Instant::now() > deadline;
        Ok(if over { Flow::Stop } else { Flow::Continue })
    })
    .expect("receive loop");
    publisher.join().expect("publisher");
    let stats = sub.listener().expect("a listener").anticipation();
    (seqs, ticks, stats)
}

#[test]
fn an_anticipating_loop_receives_every_sample_in_order_and_still_ticks() {
    let (seqs, ticks, stats) = run("on", 0.2);
    assert_eq!(seqs, (0..SAMPLES).collect::<Vec<_>>());
    // 0.9 s of samples: the 50 ms tick kept coming.
    assert!(ticks >= 10, "{ticks} ticks");
    // It learnt the period and waited for samples by the timer: some were predicted, or a
    // window of 32 predictions came mostly outside the spin window and it paused (a loaded
    // machine's late timers: CI at 4c581cd, 0 caught and 1 pause), which needs predictions
    // made too. Only a learner that never predicted fails.
    let predicted = stats.caught + stats.early + stats.missed;
    assert!(predicted > 0 || stats.pauses > 0, "{stats:?}");
    // Never more spinning than the budget allows: 0.2 of each 1 ms period.
    assert!(stats.spin_ns <= SAMPLES * 200_000, "{stats:?}");
}

#[test]
fn without_a_budget_the_loop_never_spins() {
    let (seqs, _, stats) = run("off", 0.0);
    assert_eq!(seqs, (0..SAMPLES).collect::<Vec<_>>());
    assert_eq!(stats, Default::default());
}
