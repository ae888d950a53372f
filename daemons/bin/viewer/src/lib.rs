//! The kestrel-viewer daemon: serves the live pipeline to Foxglove and Lichtblick over
//! WebSocket (the `foxglove` crate's server, protocol `foxglove.sdk.v1`), on
//! `ws://127.0.0.1:8765` unless configured otherwise.
//!
//! It subscribes to every topic of the table and sends, in Foxglove's own schemas
//! (protobuf): `/tf` (world → body from `pose/live` at `tf_hz`, body → lidar from the
//! configuration), `/pose`, `/path` (the corrected trajectory so far), `/scan` (each
//! revolution in the LiDAR frame), `/points` (each corrected scan in the world), `/map` (the
//! mapper's voxels: the whole map to a new subscriber, then the updates), `/motion`
//! (standstills, as log lines), `/health` (JSON: every topic's rate and gaps, the sources', the
//! autopilot link's and the bridge's reports, each client's drops), and for plotting `/imu`
//! (JSON: `imu/raw` at `imu_hz`) and `/range` (JSON: every `range/down` sample). A viewer that starts after the mapper asks it for the map
//! it already has (`map/save`).
//!
//! Remote vehicles too (`[vehicles] remote`): a vehicle `V` whose topics kestrel-bridge
//! brings in (`remote/V/…` under the prefix) gets the same channels under `/V` (`/V/tf`,
//! `/V/pose`, …, its own `/V/health`) with frames `V/body` and `V/lidar` in the one world, so
//! one viewer on a ground station shows a fleet; `"*"` takes every vehicle as it appears.
//!
//! The pipeline never waits for a viewer: the viewer drains the bus as samples arrive, and
//! each client has a bounded queue that drops its oldest messages, counted, when the client
//! falls behind. With no client subscribed, nothing is encoded.
//!
//! Not for: recording (kestrel-recorder writes MCAP, which Foxglove opens too), or control:
//! the viewer advertises no services and takes nothing from its clients.
//!
//! # Adding a channel
//! A channel in `server::Channels` (its topic and Foxglove schema), its conversion in
//! `convert` (with a test), and what sends it in `View::on_sample`, for the topic of the
//! table it comes from; a panel for it in `config/foxglove-layout.json`.

pub mod config;
pub mod convert;
pub mod daemon;
pub mod map;
pub mod server;
pub mod snapshot;
pub mod view;
