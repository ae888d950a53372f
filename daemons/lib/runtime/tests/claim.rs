//! `Bus::claim`: a topic another live process publishes on is refused, with the other
//! node's name; one's own publisher, subscribers and a publisher that is gone are not in
//! the way. (A crashed process's leftover publisher is covered end to end: the e2e tests
//! kill daemons with SIGKILL and SIGABRT and their restarts claim the same topics.)

use kestrel_runtime::bus::{Bus, BusError, Delivery};
use kestrel_types::Topic;

#[test]
fn a_topic_published_by_another_live_node_cannot_be_claimed() {
    let prefix = format!("kt_claim_{}", std::process::id());
    let first = Bus::new("kt-claim-first", &prefix).expect("bus");
    let second = Bus::new("kt-claim-second", &prefix).expect("bus");
    // Nobody yet, and a service with only subscribers: free.
    second.claim(Topic::ImuRaw).expect("no service yet");
    let _sub = second.subscriber(kestrel_types::IMU_RAW).expect("subscriber");
    first.claim(Topic::ImuRaw).expect("only a subscriber");

    let publisher = first.publisher(kestrel_types::IMU_RAW, Delivery::Lossy).expect("publisher");
    first.claim(Topic::ImuRaw).expect("its own publisher is no rival");
    match second.claim(Topic::ImuRaw) {
        Err(BusError::AlreadyPublished { service, by }) => {
            assert_eq!(service, format!("{prefix}/imu/raw"));
            assert_eq!(by, "kt-claim-first");
        }
        other => panic!("claimed a topic another node publishes: {other:?}"),
    }
    let message = second.claim(Topic::ImuRaw).expect_err("refused").to_string();
    assert!(message.contains("kestrel list") && message.contains("prefix"), "{message}");
    // Other topics are not affected.
    second.claim(Topic::PoseLive).expect("another topic");

    drop(publisher);
    second.claim(Topic::ImuRaw).expect("the publisher is gone");
}
