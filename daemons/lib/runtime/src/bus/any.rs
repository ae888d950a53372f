//! Ports of a topic chosen at run time: what the consumers of "any topic" (the recorder,
//! replay, `kestrel echo`, the C client) hold. Built from the typed ports by one
//! [`TopicVisitor`] each, so they work for every topic of the table.

use kestrel_types::{
    ChunkElement, ChunkHeader, ChunkTopic, SamplePayload, SampleRef, SampleTopic, Topic, TopicVisitor,
};

use super::{Bus, BusError, ChunkPublisher, ChunkSubscriber, Delivery, Publisher, Subscriber, Waking};
use crate::gaps::GapStats;
use crate::wake::Wakeable;

/// A subscriber of some topic, its samples handed out as [`SampleRef`]s.
pub trait AnySubscriber: Wakeable {
    /// The topic.
    fn topic(&self) -> Topic;
    /// Hands at most `max` waiting samples to `f`; returns how many.
    fn drain_any(&self, max: usize, f: &mut dyn FnMut(SampleRef<'_>)) -> Result<usize, BusError>;
    /// Received and missed totals.
    fn gap_stats(&self) -> GapStats;
    /// The subscriber as something a receive loop waits on.
    fn as_wakeable(&self) -> &dyn Wakeable;
}

/// A publisher of some topic that takes [`SampleRef`]s.
pub trait AnyPublisher {
    /// The topic.
    fn topic(&self) -> Topic;
    /// Publishes `sample`, which must be of this publisher's topic; returns the subscribers
    /// reached.
    fn publish_any(&self, sample: SampleRef<'_>) -> Result<usize, BusError>;
    /// Samples not delivered to some subscriber because its buffer was full.
    fn dropped(&self) -> u64;
}

impl<T: SamplePayload> AnySubscriber for Subscriber<T> {
    fn topic(&self) -> Topic {
        self.topic.topic()
    }
    fn drain_any(&self, max: usize, f: &mut dyn FnMut(SampleRef<'_>)) -> Result<usize, BusError> {
        let topic = self.topic;
        self.drain_up_to(max, |v| f(topic.wrap(v)))
    }
    fn gap_stats(&self) -> GapStats {
        Subscriber::gap_stats(self)
    }
    fn as_wakeable(&self) -> &dyn Wakeable {
        self
    }
}

impl<H: ChunkHeader, E: ChunkElement> AnySubscriber for ChunkSubscriber<H, E> {
    fn topic(&self) -> Topic {
        self.topic.topic()
    }
    fn drain_any(&self, max: usize, f: &mut dyn FnMut(SampleRef<'_>)) -> Result<usize, BusError> {
        let topic = self.topic;
        self.drain_up_to(max, |c| f(topic.wrap(c.header, c.elements)))
    }
    fn gap_stats(&self) -> GapStats {
        ChunkSubscriber::gap_stats(self)
    }
    fn as_wakeable(&self) -> &dyn Wakeable {
        self
    }
}

fn wrong_topic(service: &str, sample: SampleRef<'_>) -> BusError {
    BusError::WrongTopic { service: service.to_string(), topic: sample.topic() }
}

impl<T: SamplePayload> AnyPublisher for Publisher<T> {
    fn topic(&self) -> Topic {
        self.topic.topic()
    }
    fn publish_any(&self, sample: SampleRef<'_>) -> Result<usize, BusError> {
        let value = self.topic.get(sample).ok_or_else(|| wrong_topic(self.service(), sample))?;
        self.publish(value)
    }
    fn dropped(&self) -> u64 {
        Publisher::dropped(self)
    }
}

impl<H: ChunkHeader, E: ChunkElement> AnyPublisher for ChunkPublisher<H, E> {
    fn topic(&self) -> Topic {
        self.topic.topic()
    }
    fn publish_any(&self, sample: SampleRef<'_>) -> Result<usize, BusError> {
        let chunk = self.topic.get(sample).ok_or_else(|| wrong_topic(self.service(), sample))?;
        self.publish(chunk.header, chunk.elements)
    }
    fn dropped(&self) -> u64 {
        ChunkPublisher::dropped(self)
    }
}

/// Opens a subscriber of the visited topic.
pub(super) struct OpenSubscriber<'a>(pub(super) &'a Bus, pub(super) Waking);

impl TopicVisitor for OpenSubscriber<'_> {
    type Output = Result<Box<dyn AnySubscriber>, BusError>;
    fn sample<T: SamplePayload>(self, topic: SampleTopic<T>) -> Self::Output {
        Ok(Box::new(self.0.subscriber_waking(topic, self.1)?))
    }
    fn chunk<H: ChunkHeader, E: ChunkElement>(self, topic: ChunkTopic<H, E>) -> Self::Output {
        Ok(Box::new(self.0.chunk_subscriber_waking(topic, self.1)?))
    }
}

/// Opens a publisher of the visited topic.
pub(super) struct OpenPublisher<'a>(pub(super) &'a Bus, pub(super) Delivery);

impl TopicVisitor for OpenPublisher<'_> {
    type Output = Result<Box<dyn AnyPublisher>, BusError>;
    fn sample<T: SamplePayload>(self, topic: SampleTopic<T>) -> Self::Output {
        Ok(Box::new(self.0.publisher(topic, self.1)?))
    }
    fn chunk<H: ChunkHeader, E: ChunkElement>(self, topic: ChunkTopic<H, E>) -> Self::Output {
        Ok(Box::new(self.0.chunk_publisher(topic, self.1)?))
    }
}
