//! The map the mapper already holds when the viewer starts (a viewer restarted, or started
//! after the pipeline): asked for once over `map/save` into a file of the viewer's, read, and
//! used to fill the map copy where no update has come yet. On a thread with its own node,
//! so that the viewer keeps draining the bus while the mapper writes a large map.

use std::path::PathBuf;
use std::sync::mpsc;
use std::time::Duration;

use kestrel_runtime::Bus;
use kestrel_runtime::requests::RequestClient;
use kestrel_types::{MapSaveRequest, MapSaveResponse, RequestService, Topic, WorldPoint};

use crate::map::read_mapper_ply;

/// How long the mapper may take to write its map.
const ANSWER_TIMEOUT: Duration = Duration::from_secs(60);

type Error = Box<dyn std::error::Error + Send + Sync>;

fn fetch(prefix: &str) -> Result<Option<Vec<WorldPoint>>, Error> {
    let pid = std::process::id();
    let bus = Bus::new(&format!("kestrel-viewer-{pid}-map"), prefix)?;
    // No mapper yet: every voxel it makes will come as an update.
    if bus.port_counts(Topic::Map)?.is_none_or(|c| c.publishers == 0) {
        return Ok(None);
    }
    let path: PathBuf = std::env::temp_dir().join(format!("kestrel-viewer-{pid}-map.ply"));
    let text = path.to_str().ok_or("the temporary directory is not UTF-8")?;
    let request = MapSaveRequest::new(text).ok_or("the temporary file's path is too long")?;
    let client = RequestClient::<MapSaveRequest, MapSaveResponse>::new(&bus, RequestService::MapSave)?;
    let response = client.call(request, ANSWER_TIMEOUT)?.ok_or("kestrel-mapper did not answer")?;
    if response.ok != 1 {
        return Err(format!("kestrel-mapper could not write it: {}", response.message()).into());
    }
    let bytes = std::fs::read(&path);
    let _ = std::fs::remove_file(&path);
    Ok(Some(read_mapper_ply(&bytes?)?))
}

/// Starts the request; the map arrives on the receiver (nothing arrives when there is no
/// mapper, or it failed, which is logged).
pub fn start(prefix: &str) -> mpsc::Receiver<Vec<WorldPoint>> {
    let (tx, rx) = mpsc::channel();
    let prefix = prefix.to_string();
    let spawned = std::thread::Builder::new().name("map-snapshot".into()).spawn(move || match fetch(&prefix) {
        Ok(Some(points)) => {
            let _ = tx.send(points);
        }
        Ok(None) => {}
        Err(e) => tracing::warn!(
            "cannot take the mapper's map ({e}): voxels it made before the viewer started reach new /map subscribers once they change"
        ),
    });
    if let Err(e) = spawned {
        tracing::warn!("cannot start the map snapshot thread: {e}");
    }
    rx
}
