//! The estimator's publishers, as the estimator's sink.

use kestrel_method::EstimatorSink;
use kestrel_method::estimator::POSE_CHUNK;
use kestrel_runtime::health::Reporter;
use kestrel_runtime::{Bus, BusError, ChunkPublisher, Delivery, Publisher};
use kestrel_types::{MotionEvent, PointChunkHeader, Pose, PoseChunkHeader, Topic, WorldPoint, clock};

/// The topics the estimator is the one publisher of, claimed before it publishes, and by
/// `kestrel run` before it starts anything: the four publishers of `Outputs` and its
/// health report.
pub const CLAIMS: &[Topic] =
    &[Topic::PoseLive, Topic::Motion, Topic::PoseCorrected, Topic::Points, Topic::EstimatorHealth];

/// Corrected poses wait here until a chunk is full or a tick flushes them: one message per
/// 1024 poses rather than one per sample while standing still.
pub struct Outputs {
    live: Publisher<Pose>,
    motion: Publisher<MotionEvent>,
    corrected: ChunkPublisher<PoseChunkHeader, Pose>,
    points: ChunkPublisher<PointChunkHeader, WorldPoint>,
    /// `estimator/health`.
    pub health: Reporter,
    pending: Vec<Pose>,
    live_seq: u64,
    motion_seq: u64,
    points_seq: u64,
    corrected_seq: u64,
}

impl Outputs {
    /// Opens the four publishers and the health report, once no other live estimator
    /// publishes on them.
    pub fn new(bus: &Bus, delivery: Delivery) -> Result<Self, BusError> {
        for &topic in CLAIMS {
            bus.claim(topic)?;
        }
        Ok(Self {
            live: bus.publisher(kestrel_types::POSE_LIVE, delivery)?,
            motion: bus.publisher(kestrel_types::MOTION, delivery)?,
            corrected: bus.chunk_publisher(kestrel_types::POSE_CORRECTED, delivery)?,
            points: bus.chunk_publisher(kestrel_types::POINTS, delivery)?,
            health: Reporter::new(bus, kestrel_types::ESTIMATOR_HEALTH, "estimator")?,
            // A whole phase buffer could arrive at once; room for a few chunks suffices,
            // full chunks are published as soon as they are complete.
            pending: Vec::with_capacity(4 * POSE_CHUNK),
            live_seq: 0,
            motion_seq: 0,
            points_seq: 0,
            corrected_seq: 0,
        })
    }

    /// Publishes the live pose, stamped with the time it leaves. Each topic's `seq` counts
    /// what this daemon published on it (the estimator's own counters also count what it
    /// did not publish, such as repeated stamps).
    pub fn live(&mut self, mut pose: Pose) -> Result<(), BusError> {
        pose.seq = self.live_seq;
        self.live_seq += 1;
        pose.source_stamp_ns = clock::monotonic_ns();
        self.live.publish(&pose).map(drop)
    }

    /// Samples not delivered to some subscriber, per output: `[pose/live, motion,
    /// pose/corrected, points]` (lossy delivery to a full subscriber, or a blocked publish
    /// that gave up).
    pub fn dropped(&self) -> [u64; 4] {
        [self.live.dropped(), self.motion.dropped(), self.corrected.dropped(), self.points.dropped()]
    }

    fn publish_chunks(&mut self, all: bool) -> Result<(), BusError> {
        let full = self.pending.len() / POSE_CHUNK;
        let count = if all { self.pending.len().div_ceil(POSE_CHUNK) } else { full };
        let mut published = 0;
        for index in 0..count {
            let start = index * POSE_CHUNK;
            let end = (start + POSE_CHUNK).min(self.pending.len());
            let chunk = &self.pending[start..end];
            let header = PoseChunkHeader {
                seq: self.corrected_seq,
                first_stamp_ns: chunk[0].stamp_ns,
                last_stamp_ns: chunk[chunk.len() - 1].stamp_ns,
                pose_count: chunk.len() as u32,
                correction_epoch: chunk[chunk.len() - 1].correction_epoch,
                chunk_index: index as u32,
                chunk_count: count as u32,
            };
            self.corrected_seq += 1;
            self.corrected.publish(&header, chunk)?;
            published = end;
        }
        self.pending.drain(..published);
        Ok(())
    }

    /// Publishes the complete chunks of corrected poses.
    pub fn flush_full(&mut self) -> Result<(), BusError> {
        self.publish_chunks(false)
    }

    /// Publishes every pending corrected pose.
    pub fn flush_all(&mut self) -> Result<(), BusError> {
        self.publish_chunks(true)
    }
}

impl EstimatorSink for Outputs {
    type Error = BusError;

    fn motion(&mut self, event: &MotionEvent) -> Result<(), BusError> {
        let event = MotionEvent { seq: self.motion_seq, ..*event };
        self.motion_seq += 1;
        self.motion.publish(&event).map(drop)
    }

    fn corrected(&mut self, poses: &[Pose]) -> Result<(), BusError> {
        self.pending.extend_from_slice(poses);
        if self.pending.len() >= 4 * POSE_CHUNK { self.publish_chunks(false) } else { Ok(()) }
    }

    fn points(&mut self, header: &PointChunkHeader, points: &[WorldPoint]) -> Result<(), BusError> {
        let header = PointChunkHeader { seq: self.points_seq, ..*header };
        self.points_seq += 1;
        self.points.publish(&header, points).map(drop)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_estimator_publishes_exactly_the_topics_it_claims() {
        let prefix = format!("kt_estimator_claims_{}", std::process::id());
        let bus = Bus::new("kt-estimator-claims", &prefix).expect("bus");
        let _outputs = Outputs::new(&bus, Delivery::Lossy).expect("outputs");
        for topic in Topic::ALL {
            let publishers = bus.port_counts(topic).expect("inspect").map_or(0, |c| c.publishers);
            assert_eq!(publishers > 0, CLAIMS.contains(&topic), "{topic}: {publishers} publisher(s)");
        }
    }
}
