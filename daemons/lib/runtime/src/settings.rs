//! The one set of iceoryx2 service settings every kestrel process uses.
//!
//! iceoryx2 refuses to open a service whose settings are stricter than its creator's, and its
//! defaults (a 2-deep subscriber buffer) silently lose samples at sensor rates. So the
//! settings live here, per topic, and nowhere else: every process that opens a topic asks
//! this table and gets the same answer.

use kestrel_types::{ServiceClass, Topic};

/// The settings of one publish-subscribe service and of its two paired event services (the
/// `ipc::Service` one named like the topic and the [`crate::fast::Fast`] one, `<topic>/wake`:
/// both take the same notifier, listener and node limits).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServiceSettings {
    /// Samples a subscriber can hold unread before the publisher drops (lossy ports) or
    /// waits (blocking ports).
    pub subscriber_buffer: usize,
    /// Samples a late subscriber receives from before it connected.
    pub history: usize,
    /// Publishers the service accepts at once.
    pub max_publishers: usize,
    /// Subscribers the service accepts at once (every `kestrel echo`/`hz` takes one).
    pub max_subscribers: usize,
    /// Nodes (processes) that may have the service open at once.
    pub max_nodes: usize,
    /// Samples a subscriber may hold borrowed at once.
    pub max_borrowed: usize,
    /// For chunk topics, the slice length a publisher starts with; it grows by powers of
    /// two when a larger chunk is loaned.
    pub initial_chunk_len: usize,
}

/// Event id a publisher's notifier sends after every publish.
pub const EVENT_DATA: usize = 0;
/// Event id the service emits when a notifier's process died (a publisher crashed).
pub const EVENT_NOTIFIER_DEAD: usize = 1;
/// Largest event id in use.
pub const EVENT_ID_MAX: usize = 1;

/// The settings for `topic`: those of its [`ServiceClass`].
pub fn settings(topic: impl Into<Topic>) -> ServiceSettings {
    class_settings(topic.into().class())
}

/// The settings of a class of topics.
///
/// Buffers hold about two seconds at the highest rate a topic runs at (IMU 1 kHz, scans
/// 10–12 Hz); corrected poses and points arrive in bursts after each standstill, so their
/// buffers hold a whole burst of a long motion phase.
pub fn class_settings(class: ServiceClass) -> ServiceSettings {
    let base = ServiceSettings {
        subscriber_buffer: 64,
        history: 0,
        max_publishers: 2,
        max_subscribers: 16,
        max_nodes: 32,
        max_borrowed: 2,
        initial_chunk_len: 0,
    };
    match class {
        ServiceClass::Fast => ServiceSettings { subscriber_buffer: 2048, ..base },
        // 57 KB a scan: keep the preallocated worst case (buffer × subscribers) near 30 MB.
        ServiceClass::Scans => ServiceSettings { subscriber_buffer: 48, max_subscribers: 10, ..base },
        ServiceClass::CorrectedPoses => {
            ServiceSettings { subscriber_buffer: 256, max_subscribers: 8, initial_chunk_len: 1024, ..base }
        }
        ServiceClass::PointBursts => {
            ServiceSettings { subscriber_buffer: 1024, max_subscribers: 8, initial_chunk_len: 1024, ..base }
        }
        ServiceClass::MapUpdates => {
            ServiceSettings { subscriber_buffer: 256, max_subscribers: 8, history: 0, initial_chunk_len: 4096, ..base }
        }
        ServiceClass::Events => ServiceSettings { subscriber_buffer: 256, ..base },
        ServiceClass::Status => ServiceSettings { subscriber_buffer: 16, ..base },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buffers_hold_two_seconds_of_the_fast_topics() {
        assert!(settings(Topic::ImuRaw).subscriber_buffer >= 2000);
        assert!(settings(Topic::PoseLive).subscriber_buffer >= 2000);
        assert!(settings(Topic::LidarScan).subscriber_buffer >= 24);
    }

    #[test]
    fn every_topic_has_a_buffer_at_least_its_history() {
        for t in Topic::ALL {
            let s = settings(t);
            assert!(s.subscriber_buffer >= s.history.max(1), "{t:?}");
            assert!(s.max_subscribers >= 4, "{t:?}");
        }
    }

    #[test]
    fn chunk_topics_start_with_a_slice_length() {
        for t in Topic::ALL {
            let chunk = t.kind() == kestrel_types::TopicKind::Chunk;
            assert_eq!(settings(t).initial_chunk_len > 0, chunk, "{t:?}");
        }
    }
}
