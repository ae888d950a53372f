//! A stop request does not throw away what a daemon drains at its stop: blocked publishes
//! keep waiting for a subscriber that is still taking samples for `STOP_DRAIN`, and only
//! then give up (so a stuck subscriber cannot hold a stop up for long).
//!
//! Its own test binary: the stop latch is process-wide.
//!
//! Regression: `kestrel demo` under CI load lost the last 1 973 live poses — the estimator
//! drained its full 2 048-sample input after SIGINT, and every publish into the recorder's
//! full buffer gave up at once because a stop had been requested.

use std::sync::mpsc;
use std::time::{Duration, Instant};

use kestrel_runtime::bus::{Bus, Delivery, STOP_DRAIN};
use kestrel_runtime::settings::settings;
use kestrel_runtime::shutdown;
use kestrel_types::{ImuSample, Topic};

fn sample(seq: u64) -> ImuSample {
    ImuSample::new(1_000_000 + seq, seq, [0.0; 3], [0.0, 0.0, 9.81])
}

#[test]
fn a_stop_request_neither_drops_what_a_live_subscriber_takes_nor_waits_for_a_stuck_one() {
    // One test, not two: the stop latch cannot be reset, and the order matters.
    let prefix = format!("kt_stopdrain_{}", std::process::id());
    let buffer = settings(Topic::ImuRaw).subscriber_buffer as u64;
    let (to_reader, commands) = mpsc::channel::<()>();
    let (replies, from_reader) = mpsc::channel::<u64>();
    let reader_prefix = prefix.clone();
    // The subscriber lives in its own thread with its own node, as the recorder in its own
    // process: it takes the first sample (which attaches it, as a running recorder is),
    // lets its buffer fill, and after the stop request takes samples for a while.
    let reader = std::thread::spawn(move || -> Vec<u64> {
        let bus = Bus::new("kt-stopdrain-reader", &reader_prefix).expect("bus");
        let sub = bus.subscriber(kestrel_types::IMU_RAW).expect("subscriber");
        let mut seqs = Vec::new();
        replies.send(0).expect("reply");
        commands.recv().expect("attach");
        while seqs.is_empty() {
            sub.drain(|s| seqs.push(s.seq)).expect("drain");
        }
        replies.send(seqs.len() as u64).expect("reply");
        commands.recv().expect("go");
        let until = Instant::now() + Duration::from_millis(1500);
        while Instant::now() < until {
            sub.drain(|s| seqs.push(s.seq)).expect("drain");
            std::thread::sleep(Duration::from_millis(1));
        }
        seqs
    });
    from_reader.recv().expect("subscribed");

    let bus = Bus::new("kt-stopdrain-writer", &prefix).expect("bus");
    let publisher = bus
        .publisher(kestrel_types::IMU_RAW, Delivery::Blocking { give_up_after: Duration::from_secs(600) })
        .expect("publisher");
    publisher.publish(&sample(0)).expect("publish");
    to_reader.send(()).expect("attach");
    assert_eq!(from_reader.recv().expect("attached"), 1);
    for seq in 1..=buffer {
        publisher.publish(&sample(seq)).expect("publish");
    }
    // The buffer is full; the stop comes, and only then does the subscriber read on.
    shutdown::request();
    to_reader.send(()).expect("go");
    let extra = 200;
    for seq in buffer + 1..=buffer + extra {
        assert_eq!(publisher.publish(&sample(seq)).expect("publish"), 1, "sample {seq} reached nobody");
    }
    assert_eq!(publisher.dropped(), 0, "publishes after the stop request were given up");
    let seqs = reader.join().expect("reader");
    let expected: Vec<u64> = (0..=buffer + extra).collect();
    assert!(
        seqs == expected,
        "received {} samples, {:?}..{:?}; expected {}",
        seqs.len(),
        seqs.first(),
        seqs.last(),
        expected.len()
    );

    // A subscriber that takes nothing after attaching: with a 600 s give-up this would hang;
    // once the stop drain is over, the publish gives up instead, and counts it.
    let stuck = bus.subscriber(kestrel_types::IMU_RAW).expect("subscriber");
    let next = buffer + extra + 1;
    publisher.publish(&sample(next)).expect("publish");
    assert!(stuck.receive().expect("receive").is_some_and(|s| s.seq == next));
    for seq in next + 1..=next + buffer + 3 {
        publisher.publish(&sample(seq)).expect("publish");
    }
    assert_eq!(publisher.dropped(), 3);
    assert!(shutdown::stopping_for().is_some_and(|t| t >= STOP_DRAIN));
}
