//! `Bus::any_polled_subscriber`: a subscriber of any topic that opens no listener, whatever
//! the bus's wait mode (so publishers send it no wake-up), and still receives every sample
//! when polled.

use kestrel_runtime::bus::{Bus, Delivery};
use kestrel_types::{ImuSample, Topic};

#[test]
fn a_polled_subscriber_has_no_listener_and_receives_what_is_published() {
    let prefix = format!("kt_polled_{}", std::process::id());
    let bus = Bus::new("kt-polled", &prefix).expect("bus");
    for topic in Topic::ALL {
        let polled = bus.any_polled_subscriber(topic).expect("polled subscriber");
        assert!(polled.as_wakeable().listener().is_none(), "{topic}: a polled subscriber opened a listener");
        assert_eq!(polled.topic(), topic);
    }
    let woken = bus.any_subscriber(Topic::ImuRaw).expect("subscriber");
    assert!(woken.as_wakeable().listener().is_some(), "a WaitSet bus's subscriber listens");

    let polled = bus.any_polled_subscriber(Topic::ImuRaw).expect("polled subscriber");
    let publisher = bus.publisher(kestrel_types::IMU_RAW, Delivery::Lossy).expect("publisher");
    for seq in 0..10u64 {
        publisher.publish(&ImuSample::new(1_000 + seq, seq, [0.0; 3], [0.0, 0.0, 9.81])).expect("publish");
    }
    let mut seqs = Vec::new();
    polled.drain_any(usize::MAX, &mut |s| seqs.push(s.seq())).expect("drain");
    assert_eq!(seqs, (0..10).collect::<Vec<_>>());
    assert_eq!(polled.gap_stats().missed, 0);
}
