use crate::{
    Health, ImuSample, LidarScan, LinkHealth, MotionEvent, PointChunkHeader, Pose, PoseChunkHeader, RangeSample,
};

/// The two fields every payload (or chunk header) carries: its sequence number and its
/// stamp. Lets generic code count gaps and measure latency without knowing the type.
pub trait Stamped {
    /// Per-publisher sequence number, +1 per sample.
    fn seq(&self) -> u64;
    /// The time the data refers to, `CLOCK_MONOTONIC` ns.
    fn stamp_ns(&self) -> u64;
}

macro_rules! stamped {
    ($t:ty, $stamp:ident) => {
        impl Stamped for $t {
            fn seq(&self) -> u64 {
                self.seq
            }
            fn stamp_ns(&self) -> u64 {
                self.$stamp
            }
        }
    };
}

stamped!(ImuSample, stamp_ns);
stamped!(LidarScan, stamp_ns);
stamped!(Pose, stamp_ns);
stamped!(MotionEvent, stamp_ns);
stamped!(Health, stamp_ns);
stamped!(LinkHealth, stamp_ns);
stamped!(RangeSample, stamp_ns);
stamped!(PoseChunkHeader, last_stamp_ns);
stamped!(PointChunkHeader, last_stamp_ns);
