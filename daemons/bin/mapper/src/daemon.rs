//! The mapper's configuration and loop.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use kestrel_runtime::config::{BusConfig, Invalid, Validate, check_range};
use kestrel_runtime::daemon::{Context, DaemonConfig};
use kestrel_runtime::health::{Counts, Reporter};
use kestrel_runtime::receive::{self, Flow, Wake};
use kestrel_runtime::requests::RequestServer;
use kestrel_runtime::{Delivery, Wakeable};
use kestrel_types::{
    Frame, MapSaveRequest, MapSaveResponse, PointChunkHeader, RequestService, Topic, WorldPoint, clock,
};
use serde::Deserialize;

use crate::ply::write_map;
use crate::voxel_map::VoxelMap;

/// `config/mapper.toml`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapperConfig {
    /// Service prefix and wait mode.
    pub bus: BusConfig,
    /// The map.
    pub mapper: MapSection,
}

/// The `[mapper]` section.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapSection {
    /// Edge of a voxel, m.
    pub voxel_m: f64,
    /// Voxels kept at most; the least recently seen are evicted beyond. The memory bound:
    /// about 140 bytes a voxel (examples/map_memory.rs).
    pub max_voxels: usize,
    /// PLY file written at exit; empty for none.
    pub save_on_exit: String,
    /// Publish changed voxels on `map` this often, ms; 0 disables map updates.
    pub update_interval_ms: u64,
    /// Voxels per `map` chunk.
    pub update_chunk: usize,
}

impl Default for MapSection {
    fn default() -> Self {
        Self {
            voxel_m: 0.05,
            max_voxels: 2_000_000,
            save_on_exit: String::new(),
            update_interval_ms: 500,
            update_chunk: 4096,
        }
    }
}

impl Validate for MapperConfig {
    fn validate(&self) -> Result<(), Invalid> {
        self.bus.validate()?;
        let m = &self.mapper;
        check_range("mapper.voxel_m", m.voxel_m, 0.001, 10.0)?;
        check_range("mapper.max_voxels", m.max_voxels, 10, 500_000_000)?;
        check_range("mapper.update_interval_ms", m.update_interval_ms, 0, 3_600_000)?;
        check_range("mapper.update_chunk", m.update_chunk, 1, 1 << 20)
    }
}

impl DaemonConfig for MapperConfig {
    fn bus(&self) -> &BusConfig {
        &self.bus
    }
}

/// Error of the mapper's body.
pub type BoxError = Box<dyn std::error::Error + Send + Sync>;

fn save(map: &VoxelMap, path: &std::path::Path) -> MapSaveResponse {
    let points = map.points();
    match write_map(path, &points) {
        Ok(()) => {
            tracing::info!(path = %path.display(), voxels = points.len(), "map written");
            MapSaveResponse::new(
                true,
                points.len() as u64,
                &format!("wrote {} voxels to {}", points.len(), path.display()),
            )
        }
        Err(e) => {
            tracing::error!("{e}");
            MapSaveResponse::new(false, 0, &e.to_string())
        }
    }
}

/// Adds a chunk of world points; chunks in other frames are not for the map.
fn add(map: &mut VoxelMap, epoch: &mut u32, header: &PointChunkHeader, chunk: &[WorldPoint]) {
    if header.frame == Frame::World as u32 {
        map.insert(chunk);
        *epoch = (*epoch).max(header.correction_epoch);
    }
}

/// The topics the mapper is the one publisher of, claimed before it publishes, and by
/// `kestrel run` before it starts anything.
pub const CLAIMS: &[Topic] = &[Topic::Map, Topic::MapperHealth];

/// The daemon body.
pub fn run(ctx: &mut Context<MapperConfig>) -> Result<(), BoxError> {
    let cfg = ctx.config.mapper.clone();
    let bus = &ctx.bus;
    let points = bus.chunk_subscriber(kestrel_types::POINTS)?;
    for &topic in CLAIMS {
        bus.claim(topic)?;
    }
    let updates = bus.chunk_publisher(kestrel_types::MAP, Delivery::Lossy)?;
    let mut health = Reporter::new(bus, kestrel_types::MAPPER_HEALTH, "mapper")?;
    // `mapper/health`: point chunks taken, points refused (non-finite), chunks missed and
    // map updates not delivered.
    let counts = |map: &VoxelMap, updates: &kestrel_runtime::ChunkPublisher<PointChunkHeader, WorldPoint>| {
        let gaps = points.gap_stats();
        Counts {
            taken: gaps.received,
            refused: map.stats().rejected,
            time_gaps: 0,
            restarts: gaps.new_publishers,
            lost: gaps.missed + updates.dropped(),
        }
    };
    let server = RequestServer::<MapSaveRequest, MapSaveResponse>::new(bus, RequestService::MapSave)?;
    let mut map = VoxelMap::new(cfg.voxel_m, cfg.max_voxels);
    if cfg.update_interval_ms == 0 {
        map = map.without_updates();
    }
    let mut scratch = Vec::with_capacity(cfg.update_chunk);
    let mut update_seq = 0u64;
    let mut last_update = Instant::now();
    let update_interval = Duration::from_millis(cfg.update_interval_ms);
    let mut epoch = 0u32;

    let tick = ctx.systemd.suggested_tick(ctx.config.bus.tick());
    ctx.systemd.ready();
    let systemd = &mut ctx.systemd;
    let sources: [&dyn Wakeable; 1] = [&points];
    receive::run::<BoxError>(&sources, ctx.config.bus.wait, tick, |wake| {
        match wake {
            Wake::Data => {
                points.drain(|c| add(&mut map, &mut epoch, c.header, c.elements))?;
            }
            Wake::PublisherDied => tracing::warn!("a publisher of points died"),
            Wake::Tick => {
                systemd.tick();
                health.offer(counts(&map, &updates))?;
                server.serve(|request| save(&map, std::path::Path::new(request.path())))?;
                if cfg.update_interval_ms > 0 && last_update.elapsed() >= update_interval {
                    last_update = Instant::now();
                    let now = clock::monotonic_ns();
                    let voxel_um = PointChunkHeader::voxel_um_of(cfg.voxel_m);
                    map.take_updates(cfg.update_chunk, &mut scratch, |chunk| {
                        let header = PointChunkHeader {
                            seq: update_seq,
                            first_stamp_ns: now,
                            last_stamp_ns: now,
                            scan_seq: 0,
                            frame: Frame::World as u32,
                            point_count: chunk.len() as u32,
                            correction_epoch: epoch,
                            voxel_um,
                        };
                        update_seq += 1;
                        updates.publish(&header, chunk).map(drop)
                    })?;
                }
            }
        }
        Ok(Flow::Continue)
    })?;

    // Points already delivered when the stop came belong in the map.
    points.drain(|c| add(&mut map, &mut epoch, c.header, c.elements))?;
    health.publish(counts(&map, &updates))?;
    let stats = map.stats();
    let gaps = points.gap_stats();
    tracing::info!(
        voxels = map.len(),
        points = stats.points,
        rejected = stats.rejected,
        evicted = stats.evicted,
        chunks = gaps.received,
        missed_chunks = gaps.missed,
        "mapper finished"
    );
    if !cfg.save_on_exit.is_empty() {
        let response = save(&map, &PathBuf::from(&cfg.save_on_exit));
        if response.ok == 0 {
            return Err(response.message().to_string().into());
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn the_shipped_config_file_is_the_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../config/mapper.toml");
        let text = std::fs::read_to_string(&path).expect("config/mapper.toml");
        let c: MapperConfig = kestrel_runtime::config::parse(&text, &path).expect("parses");
        let d = MapSection::default();
        assert_eq!(c.bus, BusConfig::default());
        assert_eq!(
            (
                c.mapper.voxel_m,
                c.mapper.max_voxels,
                c.mapper.save_on_exit.as_str(),
                c.mapper.update_interval_ms,
                c.mapper.update_chunk
            ),
            (d.voxel_m, d.max_voxels, d.save_on_exit.as_str(), d.update_interval_ms, d.update_chunk)
        );
    }

    #[test]
    fn a_bad_value_names_its_key() {
        let e = kestrel_runtime::config::parse::<MapperConfig>("[mapper]\nvoxel_m = 0\n", Path::new("m.toml"))
            .expect_err("range")
            .to_string();
        assert!(e.contains("mapper.voxel_m") && e.contains("m.toml"), "{e}");
    }
}
