//! The typed ports a [`Bus`](super::Bus) opens: publishers and subscribers of one topic's
//! samples or chunks, each knowing its topic, counting what it could not deliver or what it
//! missed.

use core::cell::{Cell, RefCell};
use core::mem::MaybeUninit;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher as IoxPublisher;
use iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use iceoryx2::sample::Sample;
use kestrel_types::{ChunkElement, ChunkHeader, ChunkRef, ChunkTopic, SamplePayload, SampleTopic};

use super::{BusError, Delivery, port_err};
use crate::Ipc;
use crate::fast::Fast;
use crate::gaps::{GapStats, SeqTracker};
use crate::wake::{WakeListener, Wakeable};

/// How long a blocking publisher waits after its first sample for the subscribers that
/// existed before it to attach.
///
/// iceoryx2 0.10 drops a sample silently, without asking the back-pressure handler, when a
/// subscriber's buffer is full and that subscriber has not yet connected to a new
/// publisher (`NoConnectedReceiverAndBufferIsFull`): a subscriber connects on its next
/// receive. A blocking publisher that goes as fast as it can (a replay with `--max`) fills
/// a 2048-sample buffer in milliseconds, before a sleeping subscriber has woken. So after
/// its first sample, which wakes them, it gives them this long. Subscribers created later
/// connect to the publisher when they are created, so once is enough.
pub const ATTACH_GRACE: Duration = Duration::from_millis(300);

/// The once-per-publisher attach wait of blocking publishers.
#[derive(Debug)]
pub(super) struct AttachGrace(Cell<bool>);

impl AttachGrace {
    pub(super) fn for_delivery(delivery: Delivery) -> Self {
        Self(Cell::new(matches!(delivery, Delivery::Blocking { .. })))
    }

    fn after_send(&self) {
        if self.0.replace(false) {
            // In slices, with the watchdog told: a daemon's four outputs can each wait
            // once, back to back, longer than a short watchdog interval.
            let until = std::time::Instant::now() + ATTACH_GRACE;
            while let Some(left) = until.checked_duration_since(std::time::Instant::now()).filter(|d| !d.is_zero()) {
                std::thread::sleep(left.min(Duration::from_millis(50)));
                crate::systemd::keepalive();
            }
        }
    }
}

/// What every publisher holds besides its iceoryx2 port.
pub(super) struct PublisherParts {
    /// Wakes subscribers of [`crate::WaitMode::Event`] (kestrel's own, the C client).
    pub(super) notifier: Notifier<Fast>,
    /// Wakes WaitSets: kestrel's in [`crate::WaitMode::Waitset`], Python's, C++'s. With no
    /// listener attached a notify costs no syscall.
    pub(super) compat_notifier: Notifier<Ipc>,
    pub(super) dropped: Arc<AtomicU64>,
    pub(super) service: String,
    pub(super) attach: AttachGrace,
}

impl PublisherParts {
    fn wake(&self) -> Result<(), BusError> {
        self.notifier.notify().map(|_| ()).map_err(|e| port_err("notifying", &self.service, e))?;
        self.compat_notifier.notify().map(|_| ()).map_err(|e| port_err("notifying", &self.service, e))?;
        self.attach.after_send();
        Ok(())
    }
}

/// What every subscriber holds besides its iceoryx2 port.
pub(super) struct SubscriberParts {
    pub(super) listener: Option<WakeListener>,
    pub(super) gaps: RefCell<SeqTracker>,
    pub(super) service: String,
}

/// Publishes fixed-size samples of one topic and wakes the subscribers.
pub struct Publisher<T: SamplePayload> {
    pub(super) topic: SampleTopic<T>,
    pub(super) port: IoxPublisher<Ipc, T, ()>,
    pub(super) parts: PublisherParts,
}

impl<T: SamplePayload> Publisher<T> {
    /// Publishes a copy of `value`; returns the number of subscribers it reached.
    pub fn publish(&self, value: &T) -> Result<usize, BusError> {
        self.publish_in_place(|slot| value.write_into(slot))
    }

    /// Publishes a sample written straight into shared memory: `init` must initialise the
    /// slot and return it (large payloads such as scans are never built on the stack).
    pub fn publish_in_place(&self, init: impl FnOnce(&mut MaybeUninit<T>) -> &mut T) -> Result<usize, BusError> {
        let mut sample = self.port.loan_uninit().map_err(|e| port_err("loaning a sample", &self.parts.service, e))?;
        let slot = sample.payload_mut();
        let slot_ptr = slot.as_ptr();
        let written: *const T = init(slot);
        assert!(core::ptr::eq(written, slot_ptr), "publish_in_place: init must return the slot it was given");
        // SAFETY: `init` returned a `&mut T` to this very slot, so it is initialised.
        let sample = unsafe { sample.assume_init() };
        let reached = sample.send().map_err(|e| port_err("sending a sample", &self.parts.service, e))?;
        self.parts.wake()?;
        Ok(reached)
    }

    /// Samples not delivered to some subscriber because its buffer was full.
    pub fn dropped(&self) -> u64 {
        self.parts.dropped.load(Ordering::Relaxed)
    }

    /// The service this publisher writes to.
    pub fn service(&self) -> &str {
        &self.parts.service
    }

    /// The topic.
    pub fn topic(&self) -> SampleTopic<T> {
        self.topic
    }
}

/// Publishes chunks of one topic: a header `H` and a slice of `E` of any length.
pub struct ChunkPublisher<H: ChunkHeader, E: ChunkElement> {
    pub(super) topic: ChunkTopic<H, E>,
    pub(super) port: IoxPublisher<Ipc, [E], H>,
    pub(super) parts: PublisherParts,
}

impl<H: ChunkHeader, E: ChunkElement> ChunkPublisher<H, E> {
    /// Publishes `header` and a copy of `items`; returns the subscribers reached.
    pub fn publish(&self, header: &H, items: &[E]) -> Result<usize, BusError> {
        let mut sample = self
            .port
            .loan_slice_uninit(items.len())
            .map_err(|e| port_err("loaning a chunk", &self.parts.service, e))?;
        *sample.user_header_mut() = *header;
        let sample = sample.write_from_slice(items);
        let reached = sample.send().map_err(|e| port_err("sending a chunk", &self.parts.service, e))?;
        self.parts.wake()?;
        Ok(reached)
    }

    /// Chunks not delivered to some subscriber because its buffer was full.
    pub fn dropped(&self) -> u64 {
        self.parts.dropped.load(Ordering::Relaxed)
    }

    /// The service this publisher writes to.
    pub fn service(&self) -> &str {
        &self.parts.service
    }

    /// The topic.
    pub fn topic(&self) -> ChunkTopic<H, E> {
        self.topic
    }
}

/// Receives fixed-size samples of one topic, counting `seq` gaps per publisher.
pub struct Subscriber<T: SamplePayload> {
    pub(super) topic: SampleTopic<T>,
    pub(super) port: IoxSubscriber<Ipc, T, ()>,
    pub(super) parts: SubscriberParts,
}

impl<T: SamplePayload> Subscriber<T> {
    /// The next sample, if one waits.
    pub fn receive(&self) -> Result<Option<Sample<Ipc, T, ()>>, BusError> {
        let sample = self.port.receive().map_err(|e| port_err("receiving", &self.parts.service, e))?;
        if let Some(s) = &sample {
            self.parts.gaps.borrow_mut().record(s.header().publisher_id(), s.payload().seq());
        }
        Ok(sample)
    }

    /// Hands every waiting sample to `f`; returns how many there were.
    pub fn drain(&self, f: impl FnMut(&T)) -> Result<usize, BusError> {
        self.drain_up_to(usize::MAX, f)
    }

    /// Hands at most `max` waiting samples to `f`; returns how many. A loop that must
    /// also do other things (ping its watchdog) takes a flood in slices this way.
    pub fn drain_up_to(&self, max: usize, mut f: impl FnMut(&T)) -> Result<usize, BusError> {
        let mut n = 0;
        while n < max
            && let Some(sample) = self.receive()?
        {
            f(sample.payload());
            n += 1;
        }
        Ok(n)
    }

    /// Received and missed totals.
    pub fn gap_stats(&self) -> GapStats {
        self.parts.gaps.borrow().stats()
    }

    /// The service this subscriber reads.
    pub fn service(&self) -> &str {
        &self.parts.service
    }

    /// The topic.
    pub fn topic(&self) -> SampleTopic<T> {
        self.topic
    }
}

impl<T: SamplePayload> Wakeable for Subscriber<T> {
    fn listener(&self) -> Option<&WakeListener> {
        self.parts.listener.as_ref()
    }
    fn has_samples(&self) -> bool {
        self.port.has_samples().unwrap_or(false)
    }
}

/// Receives chunks of one topic (header `H` plus a slice of `E`), counting `seq` gaps per
/// publisher.
pub struct ChunkSubscriber<H: ChunkHeader, E: ChunkElement> {
    pub(super) topic: ChunkTopic<H, E>,
    pub(super) port: IoxSubscriber<Ipc, [E], H>,
    pub(super) parts: SubscriberParts,
}

impl<H: ChunkHeader, E: ChunkElement> ChunkSubscriber<H, E> {
    /// The next chunk, if one waits.
    pub fn receive(&self) -> Result<Option<Sample<Ipc, [E], H>>, BusError> {
        let sample = self.port.receive().map_err(|e| port_err("receiving", &self.parts.service, e))?;
        if let Some(s) = &sample {
            self.parts.gaps.borrow_mut().record(s.header().publisher_id(), s.user_header().seq());
        }
        Ok(sample)
    }

    /// Hands every waiting chunk to `f`; returns how many there were.
    pub fn drain(&self, f: impl FnMut(ChunkRef<'_, H, E>)) -> Result<usize, BusError> {
        self.drain_up_to(usize::MAX, f)
    }

    /// Hands at most `max` waiting chunks to `f`; returns how many.
    pub fn drain_up_to(&self, max: usize, mut f: impl FnMut(ChunkRef<'_, H, E>)) -> Result<usize, BusError> {
        let mut n = 0;
        while n < max
            && let Some(sample) = self.receive()?
        {
            f(ChunkRef { header: sample.user_header(), elements: sample.payload() });
            n += 1;
        }
        Ok(n)
    }

    /// Received and missed totals.
    pub fn gap_stats(&self) -> GapStats {
        self.parts.gaps.borrow().stats()
    }

    /// The service this subscriber reads.
    pub fn service(&self) -> &str {
        &self.parts.service
    }

    /// The topic.
    pub fn topic(&self) -> ChunkTopic<H, E> {
        self.topic
    }
}

impl<H: ChunkHeader, E: ChunkElement> Wakeable for ChunkSubscriber<H, E> {
    fn listener(&self) -> Option<&WakeListener> {
        self.parts.listener.as_ref()
    }
    fn has_samples(&self) -> bool {
        self.port.has_samples().unwrap_or(false)
    }
}
