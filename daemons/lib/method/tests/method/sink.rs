//! What the estimator hands out, collected: the sink the method's tests run it into.

use kestrel_method::EstimatorSink;
use kestrel_types::{MotionEvent, PointChunkHeader, Pose, WorldPoint};

/// Every motion event, corrected pose, point chunk header and point, in order.
#[derive(Default)]
pub struct Collect {
    pub events: Vec<MotionEvent>,
    pub corrected: Vec<Pose>,
    pub chunks: Vec<PointChunkHeader>,
    pub points: Vec<WorldPoint>,
}

impl EstimatorSink for Collect {
    type Error = std::convert::Infallible;
    fn motion(&mut self, e: &MotionEvent) -> Result<(), Self::Error> {
        self.events.push(*e);
        Ok(())
    }
    fn corrected(&mut self, p: &[Pose]) -> Result<(), Self::Error> {
        self.corrected.extend_from_slice(p);
        Ok(())
    }
    fn points(&mut self, h: &PointChunkHeader, p: &[WorldPoint]) -> Result<(), Self::Error> {
        self.chunks.push(*h);
        self.points.extend_from_slice(p);
        Ok(())
    }
}
