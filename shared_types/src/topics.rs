//! The one table of kestrel's topics: each topic's path, its payload type (or chunk header
//! and element type) and its settings class, defined once in `topics!`, from which
//! come
//! - [`Topic`], the runtime name of a topic (for configuration, command lines, recordings);
//! - a typed constant per topic ([`IMU_RAW`]: [`SampleTopic<ImuSample>`], [`POINTS`]:
//!   [`ChunkTopic<PointChunkHeader, WorldPoint>`]), so that opening a port of the wrong type
//!   on a topic does not compile;
//! - [`SampleRef`] and [`Sample`], a borrowed and an owned sample of any topic, one variant
//!   per topic;
//! - [`Topic::visit`] and [`SampleRef::visit`], the only dispatch over topics: a consumer of
//!   "any topic" (recorder, replay, echo, the MCAP codec, the C client) implements
//!   [`TopicVisitor`] or [`SampleVisitor`] once, generically over the payload traits, and
//!   works for every topic of the table, including the next one.
//!
//! # Adding a topic
//! A line in the table below (its payload type, if new, declared with
//! [`layout!`](crate::layout) beside its struct and mirrored in `include/kestrel_types.h` and
//! `tools/clients/python/kestrel/types.py`, which tests compare with the Rust layout), then the code
//! that publishes it and the code that consumes it. A new settings class is a variant of
//! [`ServiceClass`] and its row in the runtime's settings table.

use core::fmt;
use core::marker::PhantomData;

use crate::{
    ChunkElement, ChunkHeader, Health, ImuSample, LidarScan, LinkHealth, MotionEvent, Payload, PointChunkHeader, Pose,
    PoseChunkHeader, RangeSample, SamplePayload, Stamped, WorldPoint,
};

/// Service-name prefix when none is configured.
pub const DEFAULT_PREFIX: &str = "kestrel";

/// How a topic's samples are shaped on the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TopicKind {
    /// One fixed-size payload per sample.
    Sample,
    /// A user header plus a variable-length slice of elements per sample.
    Chunk,
}

/// What a topic's traffic looks like, which decides its iceoryx2 settings (buffer depths,
/// port counts: the runtime's settings table has one row per class).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ServiceClass {
    /// A small sample at the IMU's rate (up to 1 kHz).
    Fast,
    /// A full LiDAR revolution (57 KB) at 10–40 Hz.
    Scans,
    /// Bursts of corrected poses after each standstill.
    CorrectedPoses,
    /// Bursts of world points after each standstill.
    PointBursts,
    /// The mapper's changed voxels.
    MapUpdates,
    /// Rare events (standstill begin and end).
    Events,
    /// A status report about once a second.
    Status,
}

/// A borrowed chunk: a header and its elements.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChunkRef<'a, H, E> {
    /// The header.
    pub header: &'a H,
    /// The elements.
    pub elements: &'a [E],
}

/// An owned chunk: a header and its elements.
#[derive(Debug, Clone, PartialEq)]
pub struct Chunk<H, E> {
    /// The header.
    pub header: H,
    /// The elements.
    pub elements: Vec<E>,
}

impl<H, E> Chunk<H, E> {
    /// The chunk borrowed.
    pub fn as_ref(&self) -> ChunkRef<'_, H, E> {
        ChunkRef { header: &self.header, elements: &self.elements }
    }
}

/// A topic whose samples are one `T` each: what a port of `T` is opened with.
pub struct SampleTopic<T: SamplePayload> {
    topic: Topic,
    wrap: for<'a> fn(&'a T) -> SampleRef<'a>,
    get: for<'a> fn(SampleRef<'a>) -> Option<&'a T>,
    own: fn(T::Owned) -> Sample,
}

/// A topic whose samples are a header `H` and a run of `E`.
pub struct ChunkTopic<H: ChunkHeader, E: ChunkElement> {
    topic: Topic,
    wrap: for<'a> fn(ChunkRef<'a, H, E>) -> SampleRef<'a>,
    get: for<'a> fn(SampleRef<'a>) -> Option<ChunkRef<'a, H, E>>,
    own: fn(Chunk<H, E>) -> Sample,
    _types: PhantomData<fn() -> (H, E)>,
}

impl<T: SamplePayload> SampleTopic<T> {
    /// The topic.
    pub const fn topic(self) -> Topic {
        self.topic
    }
    /// The part of the service name after the prefix.
    pub fn path(self) -> &'static str {
        self.topic.path()
    }
    /// A value of this topic as a sample of any topic.
    pub fn wrap(self, value: &T) -> SampleRef<'_> {
        (self.wrap)(value)
    }
    /// The value, when `sample` is of this topic.
    pub fn get(self, sample: SampleRef<'_>) -> Option<&T> {
        (self.get)(sample)
    }
    /// An owned value of this topic as an owned sample.
    pub fn own(self, value: T::Owned) -> Sample {
        (self.own)(value)
    }
}

impl<H: ChunkHeader, E: ChunkElement> ChunkTopic<H, E> {
    /// The topic.
    pub const fn topic(self) -> Topic {
        self.topic
    }
    /// The part of the service name after the prefix.
    pub fn path(self) -> &'static str {
        self.topic.path()
    }
    /// A chunk of this topic as a sample of any topic.
    pub fn wrap<'a>(self, header: &'a H, elements: &'a [E]) -> SampleRef<'a> {
        (self.wrap)(ChunkRef { header, elements })
    }
    /// The chunk, when `sample` is of this topic.
    pub fn get(self, sample: SampleRef<'_>) -> Option<ChunkRef<'_, H, E>> {
        (self.get)(sample)
    }
    /// An owned chunk of this topic as an owned sample.
    pub fn own(self, header: H, elements: Vec<E>) -> Sample {
        (self.own)(Chunk { header, elements })
    }
}

impl<T: SamplePayload> Clone for SampleTopic<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T: SamplePayload> Copy for SampleTopic<T> {}
impl<H: ChunkHeader, E: ChunkElement> Clone for ChunkTopic<H, E> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<H: ChunkHeader, E: ChunkElement> Copy for ChunkTopic<H, E> {}

impl<T: SamplePayload> fmt::Debug for SampleTopic<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}<{}>", self.topic.path(), T::versioned_name())
    }
}
impl<H: ChunkHeader, E: ChunkElement> fmt::Debug for ChunkTopic<H, E> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}<{}+[{}]>", self.topic.path(), H::versioned_name(), E::versioned_name())
    }
}

impl<T: SamplePayload> From<SampleTopic<T>> for Topic {
    fn from(t: SampleTopic<T>) -> Topic {
        t.topic
    }
}
impl<H: ChunkHeader, E: ChunkElement> From<ChunkTopic<H, E>> for Topic {
    fn from(t: ChunkTopic<H, E>) -> Topic {
        t.topic
    }
}

/// Something done with a topic, whatever its types: [`Topic::visit`] calls the method of the
/// topic's shape with its typed constant.
pub trait TopicVisitor {
    /// What the visit gives.
    type Output;
    /// A topic of one `T` per sample.
    fn sample<T: SamplePayload>(self, topic: SampleTopic<T>) -> Self::Output;
    /// A topic of chunks.
    fn chunk<H: ChunkHeader, E: ChunkElement>(self, topic: ChunkTopic<H, E>) -> Self::Output;
}

/// Something done with a sample of any topic: [`SampleRef::visit`] calls the method of the
/// sample's shape with its topic and typed value.
pub trait SampleVisitor<'a> {
    /// What the visit gives.
    type Output;
    /// A sample of one `T`.
    fn sample<T: SamplePayload>(self, topic: SampleTopic<T>, value: &'a T) -> Self::Output;
    /// A chunk.
    fn chunk<H: ChunkHeader, E: ChunkElement>(self, topic: ChunkTopic<H, E>, chunk: ChunkRef<'a, H, E>)
    -> Self::Output;
}

/// The per-shape pieces of one table entry.
macro_rules! shape {
    (ref $a:lifetime; sample $t:ty) => { &$a $t };
    (ref $a:lifetime; chunk $h:ty, $e:ty) => { ChunkRef<$a, $h, $e> };
    (owned; sample $t:ty) => { <$t as SamplePayload>::Owned };
    (owned; chunk $h:ty, $e:ty) => { Chunk<$h, $e> };
    (typed; sample $t:ty) => { SampleTopic<$t> };
    (typed; chunk $h:ty, $e:ty) => { ChunkTopic<$h, $e> };
    (kind; sample $t:ty) => { TopicKind::Sample };
    (kind; chunk $h:ty, $e:ty) => { TopicKind::Chunk };
    (payload_name; sample $t:ty) => { <$t as Payload>::versioned_name() };
    (payload_name; chunk $h:ty, $e:ty) => { <$e as Payload>::versioned_name() };
    (header_name; sample $t:ty) => { None };
    (header_name; chunk $h:ty, $e:ty) => { Some(<$h as Payload>::versioned_name()) };
    (stamped $v:ident; sample $t:ty) => { *$v };
    (stamped $v:ident; chunk $h:ty, $e:ty) => { $v.header };
    (to_owned $v:ident; sample $t:ty) => { $v.to_owned_sample() };
    (to_owned $v:ident; chunk $h:ty, $e:ty) => { Chunk { header: *$v.header, elements: $v.elements.to_vec() } };
    (as_ref $v:ident; sample $t:ty) => { <<$t as SamplePayload>::Owned as core::borrow::Borrow<$t>>::borrow($v) };
    (as_ref $v:ident; chunk $h:ty, $e:ty) => { $v.as_ref() };
    (visit $visitor:ident, $konst:ident; sample $t:ty) => { $visitor.sample($konst) };
    (visit $visitor:ident, $konst:ident; chunk $h:ty, $e:ty) => { $visitor.chunk($konst) };
    (visit_ref $visitor:ident, $konst:ident, $v:ident; sample $t:ty) => { $visitor.sample($konst, $v) };
    (visit_ref $visitor:ident, $konst:ident, $v:ident; chunk $h:ty, $e:ty) => { $visitor.chunk($konst, $v) };
    (constant $variant:ident; sample $t:ty) => {{
        fn get<'a>(s: SampleRef<'a>) -> Option<&'a $t> {
            match s {
                SampleRef::$variant(v) => Some(v),
                _ => None,
            }
        }
        fn wrap<'a>(v: &'a $t) -> SampleRef<'a> {
            SampleRef::$variant(v)
        }
        SampleTopic { topic: Topic::$variant, wrap, get, own: Sample::$variant }
    }};
    (constant $variant:ident; chunk $h:ty, $e:ty) => {{
        fn get<'a>(s: SampleRef<'a>) -> Option<ChunkRef<'a, $h, $e>> {
            match s {
                SampleRef::$variant(c) => Some(c),
                _ => None,
            }
        }
        fn wrap<'a>(c: ChunkRef<'a, $h, $e>) -> SampleRef<'a> {
            SampleRef::$variant(c)
        }
        ChunkTopic { topic: Topic::$variant, wrap, get, own: Sample::$variant, _types: PhantomData }
    }};
}

/// Generates everything of the module doc from the table.
macro_rules! topics {
    ($( $(#[$doc:meta])* $variant:ident $konst:ident $path:literal $class:ident ($($shape:tt)+); )*) => {
        /// Every publish-subscribe service kestrel offers. Each is paired with an event
        /// service of the same name that is notified after every publish.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum Topic {
            $( $(#[$doc])* $variant, )*
        }

        $(
            $(#[$doc])*
            pub const $konst: shape!(typed; $($shape)+) = shape!(constant $variant; $($shape)+);
        )*

        /// A borrowed sample of one topic: what writers and publishers of any topic take.
        #[derive(Debug, Clone, Copy, PartialEq)]
        pub enum SampleRef<'a> {
            $( $(#[$doc])* $variant(shape!(ref 'a; $($shape)+)), )*
        }

        /// An owned sample of one topic, e.g. decoded from a recording.
        #[derive(Debug, Clone, PartialEq)]
        pub enum Sample {
            $( $(#[$doc])* $variant(shape!(owned; $($shape)+)), )*
        }

        impl Topic {
            /// All topics, in a stable order.
            pub const ALL: [Topic; [$(Topic::$variant),*].len()] = [$(Topic::$variant),*];

            /// The part of the service name after the prefix, e.g. `imu/raw`.
            pub fn path(self) -> &'static str {
                match self { $( Topic::$variant => $path, )* }
            }

            /// Whether samples are fixed-size or header plus slice.
            pub fn kind(self) -> TopicKind {
                match self { $( Topic::$variant => shape!(kind; $($shape)+), )* }
            }

            /// The class that decides the topic's service settings.
            pub fn class(self) -> ServiceClass {
                match self { $( Topic::$variant => ServiceClass::$class, )* }
            }

            /// The iceoryx2 type name of the payload (of the slice element for chunk topics).
            pub fn payload_type_name(self) -> &'static str {
                match self { $( Topic::$variant => shape!(payload_name; $($shape)+), )* }
            }

            /// The iceoryx2 type name of the user header, for chunk topics.
            pub fn header_type_name(self) -> Option<&'static str> {
                match self { $( Topic::$variant => shape!(header_name; $($shape)+), )* }
            }

            /// Calls the method of `visitor` for this topic's shape with its typed constant.
            pub fn visit<V: TopicVisitor>(self, visitor: V) -> V::Output {
                match self { $( Topic::$variant => shape!(visit visitor, $konst; $($shape)+), )* }
            }
        }

        impl<'a> SampleRef<'a> {
            /// The topic this sample travels on.
            pub fn topic(&self) -> Topic {
                match self { $( SampleRef::$variant(_) => Topic::$variant, )* }
            }

            /// The payload's (or chunk header's) `seq`.
            pub fn seq(&self) -> u64 {
                match self { $( SampleRef::$variant(v) => Stamped::seq(shape!(stamped v; $($shape)+)), )* }
            }

            /// The time the data refers to (chunks: their last stamp), `CLOCK_MONOTONIC` ns.
            pub fn stamp_ns(&self) -> u64 {
                match self { $( SampleRef::$variant(v) => Stamped::stamp_ns(shape!(stamped v; $($shape)+)), )* }
            }

            /// An owned copy.
            pub fn to_sample(&self) -> Sample {
                match self { $( SampleRef::$variant(v) => Sample::$variant(shape!(to_owned v; $($shape)+)), )* }
            }

            /// Calls the method of `visitor` for this sample's shape with its topic and value.
            pub fn visit<V: SampleVisitor<'a>>(self, visitor: V) -> V::Output {
                match self { $( SampleRef::$variant(v) => shape!(visit_ref visitor, $konst, v; $($shape)+), )* }
            }
        }

        impl Sample {
            /// The sample borrowed, e.g. to write it to another recording or publish it.
            pub fn as_ref(&self) -> SampleRef<'_> {
                match self { $( Sample::$variant(v) => SampleRef::$variant(shape!(as_ref v; $($shape)+)), )* }
            }
        }
    };
}

topics! {
    /// `imu/raw`: raw IMU samples.
    ImuRaw IMU_RAW "imu/raw" Fast (sample ImuSample);
    /// `lidar/scan`: raw LiDAR revolutions.
    LidarScan LIDAR_SCAN "lidar/scan" Scans (sample LidarScan);
    /// `pose/live`: the live pose, one per IMU sample.
    PoseLive POSE_LIVE "pose/live" Fast (sample Pose);
    /// `pose/corrected`: the corrected trajectory of a motion phase, after each standstill.
    PoseCorrected POSE_CORRECTED "pose/corrected" CorrectedPoses (chunk PoseChunkHeader, Pose);
    /// `motion`: standstill begin and end.
    Motion MOTION "motion" Events (sample MotionEvent);
    /// `points`: world-frame points of corrected scans.
    Points POINTS "points" PointBursts (chunk PointChunkHeader, WorldPoint);
    /// `map`: the mapper's voxel-map updates.
    Map MAP "map" MapUpdates (chunk PointChunkHeader, WorldPoint);
    /// `imu/health`: status of the IMU source.
    ImuHealth IMU_HEALTH "imu/health" Status (sample Health);
    /// `lidar/health`: status of the LiDAR source.
    LidarHealth LIDAR_HEALTH "lidar/health" Status (sample Health);
    /// `mavlink/health`: status of kestrel-mavlink's link to the autopilot.
    MavlinkHealth MAVLINK_HEALTH "mavlink/health" Status (sample LinkHealth);
    /// `bridge/health`: status of kestrel-bridge's link to the other machines.
    BridgeHealth BRIDGE_HEALTH "bridge/health" Status (sample Health);
    /// `estimator/health`: what kestrel-estimator took, refused and lost.
    EstimatorHealth ESTIMATOR_HEALTH "estimator/health" Status (sample Health);
    /// `mapper/health`: what kestrel-mapper took, refused and lost.
    MapperHealth MAPPER_HEALTH "mapper/health" Status (sample Health);
    /// `recorder/health`: what kestrel-recorder received, wrote and lost.
    RecorderHealth RECORDER_HEALTH "recorder/health" Status (sample Health);
    /// `range/down`: a downward rangefinder's distances (a drone's height above the floor).
    RangeDown RANGE_DOWN "range/down" Fast (sample RangeSample);
    /// `range/health`: status of the rangefinder source.
    RangeHealth RANGE_HEALTH "range/health" Status (sample Health);
}

impl Topic {
    /// The topic whose path is `path` (`imu/raw`), or whose full service name under
    /// `prefix` is `path` (`kestrel/imu/raw`).
    pub fn from_name(prefix: &str, path: &str) -> Option<Topic> {
        let rel = path.strip_prefix(prefix).and_then(|rest| rest.strip_prefix('/')).unwrap_or(path);
        Topic::ALL.into_iter().find(|t| t.path() == rel)
    }

    /// The position of this topic in [`Topic::ALL`], for tables indexed by topic.
    pub fn index(self) -> usize {
        self as usize
    }
}

impl fmt::Display for Topic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.path())
    }
}

impl Sample {
    /// The topic this sample travels on.
    pub fn topic(&self) -> Topic {
        self.as_ref().topic()
    }

    /// The payload's (or chunk header's) `seq`.
    pub fn seq(&self) -> u64 {
        self.as_ref().seq()
    }

    /// The time the data refers to, `CLOCK_MONOTONIC` ns.
    pub fn stamp_ns(&self) -> u64 {
        self.as_ref().stamp_ns()
    }
}

/// The first path segment of the topics kestrel-bridge brings in from other machines:
/// vehicle `V`'s `pose/live` is `remote/V/pose/live` under the local prefix.
pub const REMOTE: &str = "remote";

/// The prefix under which the topics of remote vehicle `vehicle` appear locally:
/// `kestrel/remote/V` for the default prefix. Its services are named as the vehicle's own
/// under that prefix ([`service_name`]), so every tool, client and daemon that takes a
/// prefix works on a remote vehicle's topics unchanged.
pub fn remote_prefix(prefix: &str, vehicle: &str) -> String {
    let prefix = prefix.trim_end_matches('/');
    if prefix.is_empty() { format!("{REMOTE}/{vehicle}") } else { format!("{prefix}/{REMOTE}/{vehicle}") }
}

/// Whether `name` can be a vehicle's name: one segment of a service name and of a Zenoh key
/// expression (1 to 48 letters, digits, `_` or `-`).
pub fn valid_vehicle_name(name: &str) -> bool {
    !name.is_empty() && name.len() <= 48 && name.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
}

/// The vehicle whose remote prefix ([`remote_prefix`]) `remote` is, under `prefix`.
pub fn remote_vehicle<'a>(prefix: &str, remote: &'a str) -> Option<&'a str> {
    let prefix = prefix.trim_end_matches('/');
    let rest = if prefix.is_empty() { remote } else { remote.strip_prefix(prefix)?.strip_prefix('/')? };
    rest.strip_prefix(REMOTE)?.strip_prefix('/').filter(|v| !v.is_empty() && !v.contains('/'))
}

/// A topic a user named, local or remote: `pose/live`, `kestrel/pose/live`, or
/// `remote/V/pose/live` (also with the prefix in front), as the prefix its service lives
/// under and the topic. The one place a remote topic's name is taken apart.
pub fn resolve_name(prefix: &str, name: &str) -> Option<(String, Topic)> {
    let prefix = prefix.trim_end_matches('/');
    let rel = name.strip_prefix(prefix).and_then(|rest| rest.strip_prefix('/')).unwrap_or(name);
    if let Some(topic) = Topic::ALL.into_iter().find(|t| t.path() == rel) {
        return Some((prefix.to_string(), topic));
    }
    let (vehicle, path) = rel.strip_prefix(REMOTE)?.strip_prefix('/')?.split_once('/')?;
    let topic = Topic::ALL.into_iter().find(|t| t.path() == path)?;
    (!vehicle.is_empty()).then(|| (remote_prefix(prefix, vehicle), topic))
}

/// The iceoryx2 service name of `topic` under `prefix`: `kestrel/imu/raw` for the default.
///
/// This is the only place service names are made; every process and tool calls it.
pub fn service_name(prefix: &str, topic: impl Into<Topic>) -> String {
    let topic = topic.into();
    let prefix = prefix.trim_end_matches('/');
    if prefix.is_empty() { topic.path().to_string() } else { format!("{prefix}/{}", topic.path()) }
}

/// The name of `topic`'s fast wake-up event service: [`service_name`] plus `/wake`
/// (`kestrel/imu/raw/wake`).
///
/// Every publisher notifies two event services after each sample: the one named like the
/// topic, of iceoryx2's default `ipc::Service` event type (unix datagrams, so it can join a
/// WaitSet; the PyPI Python and C++ bindings attach to it), and this one, of kestrel's own
/// semaphore event type in shared memory, which wakes a sleeping listener several times
/// faster but has no file descriptor. No topic path ends in `wake`, so the names never meet.
pub fn wake_service_name(prefix: &str, topic: impl Into<Topic>) -> String {
    format!("{}/{WAKE_SUFFIX}", service_name(prefix, topic))
}

/// The last path element of [`wake_service_name`].
pub const WAKE_SUFFIX: &str = "wake";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_the_promised_scheme() {
        assert_eq!(service_name(DEFAULT_PREFIX, Topic::ImuRaw), "kestrel/imu/raw");
        assert_eq!(wake_service_name(DEFAULT_PREFIX, Topic::ImuRaw), "kestrel/imu/raw/wake");
        for t in Topic::ALL {
            assert!(!t.path().ends_with(WAKE_SUFFIX), "{t:?}");
        }
        assert_eq!(service_name("kestrel", Topic::LidarScan), "kestrel/lidar/scan");
        assert_eq!(service_name("kestrel", Topic::PoseLive), "kestrel/pose/live");
        assert_eq!(service_name("kestrel", Topic::PoseCorrected), "kestrel/pose/corrected");
        assert_eq!(service_name("kestrel", Topic::Motion), "kestrel/motion");
        assert_eq!(service_name("kestrel", Topic::Points), "kestrel/points");
        assert_eq!(service_name("kestrel", MAP), "kestrel/map");
        assert_eq!(service_name("veh1/kestrel/", Topic::Map), "veh1/kestrel/map");
    }

    #[test]
    fn from_name_accepts_paths_and_full_names() {
        for t in Topic::ALL {
            assert_eq!(Topic::from_name("kestrel", t.path()), Some(t));
            assert_eq!(Topic::from_name("kestrel", &service_name("kestrel", t)), Some(t));
            assert_eq!(Topic::from_name("a/b", &service_name("a/b", t)), Some(t));
        }
        assert_eq!(Topic::from_name("kestrel", "kestrel/nope"), None);
    }

    #[test]
    fn remote_names_resolve_to_the_remote_prefix() {
        assert_eq!(resolve_name("kestrel", "pose/live"), Some(("kestrel".into(), Topic::PoseLive)));
        assert_eq!(resolve_name("kestrel", "kestrel/points"), Some(("kestrel".into(), Topic::Points)));
        let remote = Some(("kestrel/remote/v1".to_string(), Topic::PoseLive));
        assert_eq!(resolve_name("kestrel", "remote/v1/pose/live"), remote);
        assert_eq!(resolve_name("kestrel", "kestrel/remote/v1/pose/live"), remote);
        assert_eq!(service_name(&remote_prefix("kestrel", "v1"), Topic::PoseLive), "kestrel/remote/v1/pose/live");
        assert_eq!(resolve_name("", "remote/v1/map"), Some(("remote/v1".into(), Topic::Map)));
        assert_eq!(resolve_name("kestrel", "remote/v1/nope"), None);
        assert_eq!(resolve_name("kestrel", "remote//pose/live"), None);
        assert_eq!(resolve_name("kestrel", "remote/pose/live"), None);
        for prefix in ["kestrel", "ground/station", ""] {
            assert_eq!(remote_vehicle(prefix, &remote_prefix(prefix, "v-1")), Some("v-1"));
        }
        assert_eq!(remote_vehicle("kestrel", "other/remote/v1"), None);
        assert_eq!(remote_vehicle("kestrel", "kestrel/remote/v1/pose"), None);
        assert_eq!(remote_vehicle("kestrel", "kestrel/remote/"), None);
        assert!(valid_vehicle_name("uav_2-b") && !valid_vehicle_name("") && !valid_vehicle_name("a/b"));
        assert!(!valid_vehicle_name(&"x".repeat(49)) && !valid_vehicle_name("*"));
    }

    #[test]
    fn the_table_keeps_the_promised_type_names_and_order() {
        let names: Vec<(&str, &str, Option<&str>)> =
            Topic::ALL.iter().map(|t| (t.path(), t.payload_type_name(), t.header_type_name())).collect();
        assert_eq!(
            names,
            vec![
                ("imu/raw", "kestrel.ImuSample.v1", None),
                ("lidar/scan", "kestrel.LidarScan.v1", None),
                ("pose/live", "kestrel.Pose.v1", None),
                ("pose/corrected", "kestrel.Pose.v1", Some("kestrel.PoseChunkHeader.v1")),
                ("motion", "kestrel.MotionEvent.v1", None),
                ("points", "kestrel.WorldPoint.v1", Some("kestrel.PointChunkHeader.v1")),
                ("map", "kestrel.WorldPoint.v1", Some("kestrel.PointChunkHeader.v1")),
                ("imu/health", "kestrel.Health.v1", None),
                ("lidar/health", "kestrel.Health.v1", None),
                ("mavlink/health", "kestrel.LinkHealth.v1", None),
                ("bridge/health", "kestrel.Health.v1", None),
                ("estimator/health", "kestrel.Health.v1", None),
                ("mapper/health", "kestrel.Health.v1", None),
                ("recorder/health", "kestrel.Health.v1", None),
                ("range/down", "kestrel.RangeSample.v1", None),
                ("range/health", "kestrel.Health.v1", None),
            ]
        );
        for (i, t) in Topic::ALL.iter().enumerate() {
            assert_eq!(t.index(), i);
        }
    }

    #[test]
    fn typed_constants_wrap_and_unwrap_only_their_own_samples() {
        let imu = ImuSample::new(5, 6, [0.0; 3], [0.0, 0.0, 9.81]);
        let s = IMU_RAW.wrap(&imu);
        assert_eq!(s.topic(), Topic::ImuRaw);
        assert_eq!((s.seq(), s.stamp_ns()), (6, 5));
        assert_eq!(IMU_RAW.get(s), Some(&imu));
        assert!(POSE_LIVE.get(s).is_none());
        let health = <Health as SamplePayload>::zeroed();
        assert!(IMU_HEALTH.get(LIDAR_HEALTH.wrap(&health)).is_none(), "same type, other topic");
        let header = PointChunkHeader { seq: 3, point_count: 1, ..Default::default() };
        let points = [WorldPoint::default()];
        let c = MAP.wrap(&header, &points);
        assert_eq!((c.topic(), c.seq()), (Topic::Map, 3));
        assert!(POINTS.get(c).is_none());
        assert_eq!(c.to_sample().as_ref(), c);
        assert_eq!(MAP.get(c).map(|c| c.elements.len()), Some(1));
    }

    #[test]
    fn visiting_reaches_every_topic_with_its_shape() {
        struct Shape;
        impl TopicVisitor for Shape {
            type Output = (Topic, TopicKind, usize);
            fn sample<T: SamplePayload>(self, t: SampleTopic<T>) -> Self::Output {
                (t.topic(), TopicKind::Sample, core::mem::size_of::<T>())
            }
            fn chunk<H: ChunkHeader, E: ChunkElement>(self, t: ChunkTopic<H, E>) -> Self::Output {
                (t.topic(), TopicKind::Chunk, core::mem::size_of::<E>())
            }
        }
        for t in Topic::ALL {
            let (topic, kind, _) = t.visit(Shape);
            assert_eq!((topic, kind), (t, t.kind()));
        }
        assert_eq!(Topic::LidarScan.visit(Shape).2, 57_384);
    }
}
