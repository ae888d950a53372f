//! The WebSocket server (the `foxglove` crate's), its channels, and what the viewer learns
//! from it: who subscribed to what, and how many messages each client's queue dropped.
//!
//! The crate keeps one bounded queue per client (`message_backlog_size` messages) and a task
//! per client that writes it to the socket; when a queue is full the client's oldest
//! messages are dropped, so a client on a slow link falls behind and loses messages, never
//! the pipeline. `log` only copies the message into each subscribed client's queue. The
//! patched crate (`daemons/vendor/foxglove`) counts each client's drops.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};

use foxglove::websocket::{ChannelView, Client, ClientId, ServerListener};
use foxglove::{ChannelBuilder, ChannelId, Context, Encode, RawChannel, Schema, SinkId, WebSocketServer};

use crate::config::ViewerConfig;

/// Why the server could not start.
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    /// A channel could not be made.
    #[error("cannot create the channel {topic}")]
    Channel {
        /// The channel's topic.
        topic: String,
        /// The crate's error.
        #[source]
        source: foxglove::FoxgloveError,
    },
    /// The server could not listen (the address is in use, or not this machine's).
    #[error("cannot listen on {addr}")]
    Listen {
        /// The address.
        addr: SocketAddr,
        /// The crate's error.
        #[source]
        source: foxglove::FoxgloveError,
    },
}

/// The topics of the viewer's channels for this prefix's own pipeline; a remote vehicle
/// `V`'s are the same under `/V` ([`channel_topic`]).
pub const TOPICS: [&str; 10] =
    ["/tf", "/pose", "/path", "/scan", "/points", "/map", "/motion", "/health", "/imu", "/range"];

/// The topic of channel `topic` (one of [`TOPICS`]) for `vehicle` (`None`: this prefix's
/// own pipeline): `/tf`, or `/V/tf`.
pub fn channel_topic(vehicle: Option<&str>, topic: &str) -> String {
    match vehicle {
        Some(v) => format!("/{v}{topic}"),
        None => topic.to_string(),
    }
}

/// The viewer's channels of one pipeline (this prefix's own or a remote vehicle's).
#[derive(Debug, Clone)]
pub struct Channels {
    /// `/tf`: `foxglove.FrameTransforms`.
    pub tf: Arc<RawChannel>,
    /// `/pose`: `foxglove.PoseInFrame`.
    pub pose: Arc<RawChannel>,
    /// `/path`: `foxglove.PosesInFrame`, the corrected trajectory so far.
    pub path: Arc<RawChannel>,
    /// `/scan`: `foxglove.LaserScan`, each revolution in the LiDAR frame.
    pub scan: Arc<RawChannel>,
    /// `/points`: `foxglove.PointCloud`, each corrected scan in the world.
    pub points: Arc<RawChannel>,
    /// `/map`: `foxglove.PointCloud`, the mapper's voxels.
    pub map: Arc<RawChannel>,
    /// `/motion`: `foxglove.Log`, standstill begin and end.
    pub motion: Arc<RawChannel>,
    /// `/health`: JSON, rates and gaps of every topic, the sources' reports, the clients' drops.
    pub health: Arc<RawChannel>,
    /// `/imu`: JSON, `imu/raw`'s rates and accelerations, for plotting.
    pub imu: Arc<RawChannel>,
    /// `/range`: JSON, `range/down`'s distances (a drone's height), for plotting.
    pub range: Arc<RawChannel>,
}

fn json(ctx: &Arc<Context>, topic: String, name: &str, schema: &'static str) -> Result<Arc<RawChannel>, ServerError> {
    ChannelBuilder::new(&topic)
        .context(ctx)
        .message_encoding("json")
        .schema(Schema::new(name, "jsonschema", schema.as_bytes()))
        .build_raw()
        .map_err(|source| ServerError::Channel { topic, source })
}

fn protobuf<T: Encode>(ctx: &Arc<Context>, topic: String) -> Result<Arc<RawChannel>, ServerError> {
    ChannelBuilder::new(&topic)
        .context(ctx)
        .message_encoding("protobuf")
        .schema(T::get_schema())
        .build_raw()
        .map_err(|source| ServerError::Channel { topic, source })
}

/// The JSON Schema of `/health` (Foxglove shows the fields in its message path completion).
const HEALTH_SCHEMA: &str = r#"{
  "title": "kestrel.ViewerHealth",
  "description": "Once a second: every topic's rate and seq gaps as the viewer receives them, the acquisition sources', the autopilot link's and the bridge's own reports, the viewer's clients and what their queues dropped",
  "type": "object",
  "properties": {
    "stamp_ns": {"type": "integer"},
    "topics": {"type": "object", "additionalProperties": {"type": "object", "properties": {
      "topic": {"type": "string"}, "rate_hz": {"type": "number"}, "received": {"type": "integer"},
      "missed": {"type": "integer"}, "gaps": {"type": "integer"}}}},
    "sources": {"type": "object", "additionalProperties": {"type": "object"}},
    "viewer": {"type": "object", "properties": {
      "clients": {"type": "integer"}, "dropped": {"type": "integer"}, "map_voxels": {"type": "integer"},
      "per_client": {"type": "array", "items": {"type": "object"}}}}
  }
}"#;

/// The JSON Schema of `/imu`.
const IMU_SCHEMA: &str = r#"{
  "title": "kestrel.Imu",
  "description": "An imu/raw sample as the acquisition daemon published it (body frame, before calibration): angular rate, specific force, the sensor's temperature; null where the sample holds no value",
  "type": "object",
  "properties": {
    "stamp_ns": {"type": "integer", "description": "CLOCK_MONOTONIC, ns"},
    "seq": {"type": "integer"},
    "gyro_rad_s": {"type": "array", "items": {"type": ["number", "null"]}, "minItems": 3, "maxItems": 3},
    "accel_m_s2": {"type": "array", "items": {"type": ["number", "null"]}, "minItems": 3, "maxItems": 3},
    "temperature_c": {"type": ["number", "null"]},
    "gyro_saturated": {"type": "boolean", "description": "an axis at the end of its range"},
    "accel_saturated": {"type": "boolean", "description": "an axis at the end of its range"}
  }
}"#;

/// The JSON Schema of `/range`.
const RANGE_SCHEMA: &str = r#"{
  "title": "kestrel.Range",
  "description": "A range/down sample: the downward rangefinder's distance, null when it holds no valid one (below the minimum, no return, out of range)",
  "type": "object",
  "properties": {
    "stamp_ns": {"type": "integer", "description": "CLOCK_MONOTONIC, ns"},
    "seq": {"type": "integer"},
    "distance_m": {"type": ["number", "null"]},
    "valid": {"type": "boolean"},
    "strength": {"type": ["number", "null"]},
    "min_range_m": {"type": "number"},
    "max_range_m": {"type": ["number", "null"]}
  }
}"#;

impl Channels {
    fn new(ctx: &Arc<Context>, vehicle: Option<&str>) -> Result<Self, ServerError> {
        use foxglove::messages::{FrameTransforms, LaserScan, Log, PointCloud, PoseInFrame, PosesInFrame};
        let t = |topic| channel_topic(vehicle, topic);
        let health = t("/health");
        Ok(Self {
            tf: protobuf::<FrameTransforms>(ctx, t("/tf"))?,
            pose: protobuf::<PoseInFrame>(ctx, t("/pose"))?,
            path: protobuf::<PosesInFrame>(ctx, t("/path"))?,
            scan: protobuf::<LaserScan>(ctx, t("/scan"))?,
            points: protobuf::<PointCloud>(ctx, t("/points"))?,
            map: protobuf::<PointCloud>(ctx, t("/map"))?,
            motion: protobuf::<Log>(ctx, t("/motion"))?,
            health: json(ctx, health, "kestrel.ViewerHealth", HEALTH_SCHEMA)?,
            imu: json(ctx, t("/imu"), "kestrel.Imu", IMU_SCHEMA)?,
            range: json(ctx, t("/range"), "kestrel.Range", RANGE_SCHEMA)?,
        })
    }

    /// Every channel, in the order of [`TOPICS`].
    pub fn all(&self) -> [&Arc<RawChannel>; 10] {
        [
            &self.tf,
            &self.pose,
            &self.path,
            &self.scan,
            &self.points,
            &self.map,
            &self.motion,
            &self.health,
            &self.imu,
            &self.range,
        ]
    }

    /// Whether `id` is one of these channels'.
    pub fn owns(&self, id: ChannelId) -> bool {
        self.all().iter().any(|c| c.id() == id)
    }
}

/// A client the viewer has seen subscribe, and what its queue dropped when last asked.
#[derive(Debug)]
struct Known {
    client: Client,
    dropped: u64,
    queued: usize,
    gone: bool,
}

/// One client's figures for `/health` and the log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClientDrops {
    /// The crate's id of the client.
    pub id: u32,
    /// Messages its queue dropped so far.
    pub dropped: u64,
    /// Messages waiting in its queue.
    pub queued: usize,
    /// The client has disconnected (its figures are its last).
    pub gone: bool,
}

/// What the server's callbacks (on its own threads) hand to the viewer's loop.
#[derive(Debug, Default)]
struct Shared {
    clients: HashMap<ClientId, Known>,
    /// New subscriptions to channels whose whole state a subscriber gets first.
    catch_up: Vec<(ChannelId, SinkId)>,
    /// Those channels (every pipeline's `/map` and `/path`).
    catch_up_channels: Vec<ChannelId>,
}

/// The server's listener: records clients and the subscriptions that want a catch-up.
#[derive(Debug, Default)]
struct Listener {
    shared: Mutex<Shared>,
    /// Set when `catch_up` has entries: the loop looks without locking on every sample.
    pending: AtomicBool,
}

impl Listener {
    fn shared(&self) -> std::sync::MutexGuard<'_, Shared> {
        // A panic elsewhere while holding the lock leaves plain data behind.
        self.shared.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

impl ServerListener for Listener {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        let mut shared = self.shared();
        shared.clients.entry(client.id()).or_insert_with(|| Known {
            client: client.clone(),
            dropped: 0,
            queued: 0,
            gone: false,
        });
        if shared.catch_up_channels.contains(&channel.id())
            && let Some(sink) = client.sink_id()
        {
            shared.catch_up.push((channel.id(), sink));
            self.pending.store(true, Ordering::Release);
        }
        tracing::info!(client = %client.id(), channel = channel.topic(), "client subscribed");
    }

    fn on_unsubscribe(&self, client: Client, channel: ChannelView) {
        tracing::info!(client = %client.id(), channel = channel.topic(), "client unsubscribed");
    }
}

/// The running server.
pub struct Server {
    handle: Option<foxglove::WebSocketServerHandle>,
    /// The server and the channels hold it weakly only: it lives as long as the server.
    context: Arc<Context>,
    listener: Arc<Listener>,
    addr: SocketAddr,
}

impl std::fmt::Debug for Server {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Server").field("addr", &self.addr).finish_non_exhaustive()
    }
}

impl Server {
    /// Starts listening on `addr` (port 0: any free port), with no channels yet
    /// ([`Server::add_channels`]).
    pub fn start(config: &ViewerConfig, addr: SocketAddr) -> Result<Self, ServerError> {
        let ctx = Context::new();
        let listener = Arc::new(Listener::default());
        let handle = WebSocketServer::new()
            .name(config.server.name.clone())
            .bind(addr.ip().to_string(), addr.port())
            .context(&ctx)
            .message_backlog_size(config.server.queue_messages)
            .listener(Arc::clone(&listener) as Arc<dyn ServerListener>)
            .start_blocking()
            .map_err(|source| ServerError::Listen { addr, source })?;
        let addr = SocketAddr::new(addr.ip(), handle.port());
        Ok(Self { handle: Some(handle), context: ctx, listener, addr })
    }

    /// The channels of one pipeline, `vehicle`'s (`None`: this prefix's own), advertised to
    /// the clients connected now and to every later one.
    pub fn add_channels(&self, vehicle: Option<&str>) -> Result<Channels, ServerError> {
        let channels = Channels::new(&self.context, vehicle)?;
        self.listener.shared().catch_up_channels.extend([channels.map.id(), channels.path.id()]);
        Ok(channels)
    }

    /// The address it listens on (with the port it got).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Clients connected now.
    pub fn client_count(&self) -> usize {
        self.handle.as_ref().map_or(0, foxglove::WebSocketServerHandle::client_count)
    }

    /// Subscriptions since the last call to channels whose whole state a new subscriber
    /// gets: `(channel, the subscriber's sink)`. Cheap when there are none.
    pub fn take_catch_up(&self, out: &mut Vec<(ChannelId, SinkId)>) {
        if self.listener.pending.swap(false, Ordering::Acquire) {
            out.append(&mut self.listener.shared().catch_up);
        }
    }

    /// Every client seen, with its drops; a client that left keeps its last figures.
    pub fn client_drops(&self, out: &mut Vec<ClientDrops>) {
        out.clear();
        let mut shared = self.listener.shared();
        for (id, known) in &mut shared.clients {
            if !known.gone {
                match (known.client.dropped_messages(), known.client.queued_messages()) {
                    (Some(d), Some(q)) => {
                        known.dropped = d;
                        known.queued = q;
                    }
                    _ => {
                        known.gone = true;
                        known.queued = 0;
                    }
                }
            }
            out.push(ClientDrops {
                id: u32::from(*id),
                dropped: known.dropped,
                queued: known.queued,
                gone: known.gone,
            });
        }
        out.sort_by_key(|c| c.id);
    }

    /// Stops listening and closes every connection.
    pub fn stop(mut self) {
        if let Some(handle) = self.handle.take() {
            handle.stop().wait_blocking();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_channel_is_made_and_named_in_topics() {
        let ctx = Context::new();
        let c = Channels::new(&ctx, None).expect("channels");
        let v = Channels::new(&ctx, Some("v1")).expect("a vehicle's channels");
        let topics = |c: &Channels| -> Vec<String> { c.all().iter().map(|ch| ch.topic().to_string()).collect() };
        assert_eq!(topics(&c), TOPICS);
        assert_eq!(topics(&v), TOPICS.map(|t| format!("/v1{t}")));
        assert!(c.owns(c.map.id()) && !c.owns(v.map.id()) && v.owns(v.health.id()));
        for schema in [HEALTH_SCHEMA, IMU_SCHEMA, RANGE_SCHEMA] {
            assert!(serde_json::from_str::<serde_json::Value>(schema).is_ok(), "not JSON: {schema}");
        }
    }

    #[test]
    fn the_shipped_layout_shows_only_channels_the_viewer_serves() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../config/foxglove-layout.json");
        let layout: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).expect("config/foxglove-layout.json")).expect("JSON");
        let panels = layout["configById"].as_object().expect("configById");
        let mut named = Vec::new();
        for (id, config) in panels {
            if let Some(topics) = config["topics"].as_object() {
                named.extend(topics.keys().cloned());
            }
            for p in config["paths"].as_array().into_iter().flatten() {
                named.push(p["value"].as_str().unwrap_or("").split('.').next().unwrap_or("").to_string());
            }
            for key in ["topicToRender", "topicPath"] {
                if let Some(t) = config[key].as_str() {
                    named.push(t.to_string());
                }
            }
            let layout_text = layout["layout"].to_string();
            assert!(layout_text.contains(&format!("\"{id}\"")), "panel {id} is not in the layout tree");
        }
        assert!(named.len() >= 8, "{named:?}");
        for t in named {
            assert!(TOPICS.contains(&t.as_str()), "the layout shows {t}, which the viewer does not serve");
        }
    }
}
