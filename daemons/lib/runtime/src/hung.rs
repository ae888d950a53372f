//! Services and tags that a process killed while it created them left half made, which
//! iceoryx2's own dead-node clean-up cannot see. [`clean_up`] runs at every `Bus::new`,
//! before iceoryx2's clean-up: it removes such service descriptions (`remove`) and
//! finishes a dead node's tags (`finish_dead_nodes_tags`).
//!
//! iceoryx2 0.10 creates a service in this order: the node's tag for it, the service's
//! description (a file in `<root>/services`, made owner read-write and made read-only once
//! written: that is how others know it is finished), then the service's resources and its
//! state in shared memory. A creator killed between writing the description and making it
//! read-only (there is an `fsync` in between, so the window is wide: a kill 5–65 ms into
//! `kestrel-estimator`'s start hit it 4 times in 122 tries here) leaves a description that
//! is never finished. The dead-node clean-up reads it as "not a service" and removes only
//! the tag; every later open of the service waits the creation timeout and fails with
//! `HangsInCreation`, so the daemon could never start again until someone deleted the file.
//!
//! A creator killed a moment earlier, between making the file and writing it, leaves an
//! empty one: the same, and the clean-up fails on the dead node for ever as well.
//!
//! `remove` deletes such descriptions of this bus prefix's services (and the empty ones,
//! whoever's they were) when no node that is not dead holds a tag for the service. A
//! creator makes its tag before the description, so a description being written right now
//! always has its creator's live tag beside it; one without any has nothing behind it
//! either, because the description is finished before anything else of the service is made.
//!
//! (The other half-made state, the service's shared-memory state created but not yet sized,
//! made the clean-up itself wait for ever when run as root; the vendored iceoryx2-cal's
//! patch bounds that wait, and the clean-up then removes the service as corrupted.)

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use iceoryx2::config::Config;
use iceoryx2::node::{Node, NodeState, NodeView};
use iceoryx2::prelude::{CallbackProgression, ipc::Service as Ipc};

/// The mode of a static storage (a description, a tag) while its creator writes it
/// (iceoryx2-cal's `static_storage::file` `INIT_PERMISSIONS`); a finished one has no owner
/// write bit.
const UNFINISHED_MODE: u32 = 0o600;

/// The mode of a finished tag: the vendored iceoryx2-cal's static storages are made owner
/// and group read-only once written (`static_storage::file` `FINAL_PERMISSIONS`).
const FINISHED_MODE: u32 = 0o440;

/// The node directories, by whether the node is dead.
struct NodeDirs {
    /// Dead nodes (those being cleaned up too).
    dead: Vec<PathBuf>,
    /// Every other node: alive, or whose state cannot be told (another user's).
    not_dead: Vec<PathBuf>,
}

impl NodeDirs {
    fn list(config: &Config) -> Self {
        let dir = PathBuf::from(config.global.node_dir().to_string());
        let mut nodes = NodeDirs { dead: Vec::new(), not_dead: Vec::new() };
        let _ = Node::<Ipc>::list(config, |state| {
            let (id, list) = match &state {
                NodeState::Dead(view) => (*view.id(), &mut nodes.dead),
                NodeState::Alive(view) => (*view.id(), &mut nodes.not_dead),
                NodeState::Inaccessible(id) | NodeState::Undefined(id) => (*id, &mut nodes.not_dead),
            };
            list.push(dir.join(id.value().to_string()));
            CallbackProgression::Continue
        });
        nodes
    }
}

/// Removes `prefix`'s half-made service descriptions (`remove`), then finishes the tags dead
/// nodes left unfinished (`finish_dead_nodes_tags`), saying what was done in the log.
pub fn clean_up(config: &Config, prefix: &str) {
    let nodes = NodeDirs::list(config);
    let (removed, unremovable) = remove(config, prefix, &nodes.not_dead);
    for h in removed {
        tracing::warn!(
            service = %h.service,
            file = %h.file.display(),
            "removed a service description left unfinished {:.1} s ago by a process killed while it created the service",
            h.unfinished_for.as_secs_f64()
        );
    }
    for (file, e) in unremovable {
        tracing::warn!(file = %file.display(), "a service description left unfinished by a killed process cannot be removed: {e}");
    }
    let (finished, unfinishable) = finish_dead_nodes_tags(config, &nodes.dead);
    if finished > 0 {
        tracing::info!(
            finished,
            "finished the tags dead iceoryx2 nodes left unfinished, so that they can be cleaned up"
        );
    }
    for (file, e) in unfinishable {
        tracing::warn!(file = %file.display(), "a tag a dead iceoryx2 node left unfinished cannot be finished: {e}");
    }
}

/// Finishes the service and port tags that dead nodes left unfinished, so that iceoryx2's
/// clean-up of those nodes can run; returns how many were finished and the files that
/// could not be.
///
/// A node makes a tag (an empty file, owner read-write until it is synced, then read-only)
/// before it makes or opens the service or port the tag names. Killed at that `fsync`, it
/// leaves the tag unfinished; iceoryx2's clean-up does not list unfinished files, so it
/// cleans up everything else of the node, cannot remove the node's directory (not empty),
/// and fails on that node at every later start, for ever, with the node's ports still
/// counted in their services (29 such nodes after 150 kills of the estimator in its first
/// 65 ms). A finished tag is cleaned up as any other: a service tag whose service was never
/// made is simply removed, a port tag's port resources removed if there are any.
fn finish_dead_nodes_tags(config: &Config, dead: &[PathBuf]) -> (usize, Vec<(PathBuf, std::io::Error)>) {
    let file_prefix = config.global.prefix.to_string();
    let suffixes = [config.global.node.service_tag_suffix.to_string(), config.global.node.port_tag_suffix.to_string()];
    let (mut finished, mut failed) = (0, Vec::new());
    for node in dead {
        let Ok(entries) = std::fs::read_dir(node) else { continue };
        for e in entries.flatten() {
            let Ok(name) = e.file_name().into_string() else { continue };
            if !name.starts_with(&file_prefix) || !suffixes.iter().any(|s| name.ends_with(s.as_str())) {
                continue;
            }
            if !e.metadata().is_ok_and(|m| is_unfinished(&m)) {
                continue;
            }
            match std::fs::set_permissions(e.path(), std::fs::Permissions::from_mode(FINISHED_MODE)) {
                Ok(()) => finished += 1,
                Err(err) if err.kind() == std::io::ErrorKind::NotFound => {}
                Err(err) => failed.push((e.path(), err)),
            }
        }
    }
    (finished, failed)
}

/// A description removed by [`remove`].
struct Removed {
    /// The service's name.
    service: String,
    /// The description's file.
    file: PathBuf,
    /// How long it had been unfinished (since it was last written).
    unfinished_for: Duration,
}

/// Removes the unfinished service descriptions of `prefix`'s services (names `prefix/…`),
/// and the empty ones (killed before a word was written: whose they were cannot be told),
/// for which none of the `holders` (the node directories of every node not dead) holds a
/// tag. Returns what was removed and the files that could not be removed, with why.
fn remove(config: &Config, prefix: &str, holders: &[PathBuf]) -> (Vec<Removed>, Vec<(PathBuf, std::io::Error)>) {
    let (mut removed, mut failed) = (Vec::new(), Vec::new());
    for Unfinished { service, file, hash, modified } in unfinished(config, prefix) {
        let tag = format!("{}{hash}{}", config.global.prefix, config.global.node.service_tag_suffix);
        if holders.iter().any(|node| node.join(&tag).exists()) {
            continue;
        }
        let unfinished_for = SystemTime::now().duration_since(modified).unwrap_or_default();
        match std::fs::remove_file(&file) {
            Ok(()) => removed.push(Removed { service, file, unfinished_for }),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => failed.push((file, e)),
        }
    }
    (removed, failed)
}

fn is_unfinished(m: &std::fs::Metadata) -> bool {
    m.is_file() && m.permissions().mode() & 0o777 == UNFINISHED_MODE
}

/// An unfinished description found by [`unfinished`].
struct Unfinished {
    /// The service it names (or says it names none).
    service: String,
    /// Its file.
    file: PathBuf,
    /// The service's hash, from the file name (its tags carry it too).
    hash: String,
    /// When it was last written.
    modified: SystemTime,
}

/// The unfinished descriptions of `prefix`'s services now, and the empty ones.
fn unfinished(config: &Config, prefix: &str) -> Vec<Unfinished> {
    let dir = PathBuf::from(config.global.service_dir().to_string());
    let file_prefix = config.global.prefix.to_string();
    let suffix = config.global.service.static_config_storage_suffix.to_string();
    let Ok(entries) = std::fs::read_dir(&dir) else { return Vec::new() };
    let mine = format!("{prefix}/");
    entries
        .filter_map(|e| {
            let e = e.ok()?;
            let name = e.file_name().into_string().ok()?;
            let hash = name.strip_prefix(&file_prefix)?.strip_suffix(&suffix)?.to_string();
            let meta = e.metadata().ok()?;
            if !is_unfinished(&meta) {
                return None;
            }
            let file = e.path();
            let service = match service_name(&file)? {
                // Killed before it wrote a word: whose it was cannot be told, and nobody can
                // ever finish it (see `remove`).
                Named::Empty => format!("(unknown, an empty description {hash})"),
                Named::Service(service) => service.starts_with(&mine).then_some(service)?,
            };
            Some(Unfinished { service, file, hash, modified: meta.modified().ok()? })
        })
        .collect()
}

/// What an unfinished description says.
enum Named {
    /// Nothing: its creator was killed before it wrote.
    Empty,
    /// The service it describes.
    Service(String),
}

/// The `service_name` a description names (iceoryx2 writes it as TOML); `None` when the
/// file cannot be read or names none (then it is not ours to judge).
fn service_name(file: &Path) -> Option<Named> {
    let text = std::fs::read_to_string(file).ok()?;
    if text.is_empty() {
        return Some(Named::Empty);
    }
    let table: toml::Table = text.parse().ok()?;
    table.get("service_name")?.as_str().map(|s| Named::Service(s.to_string()))
}
