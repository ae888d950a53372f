//! rosbag2 with the MCAP storage (the default since ROS 2 Iron), or any MCAP file of
//! `cdr` or `ros1` messages, with the `mcap` crate; and rosbag2 with the sqlite3 storage
//! (`.db3`, the default up to Humble) with `rusqlite` (SQLite built in: no system library).
//! A rosbag2 directory is read through its `.mcap` or `.db3` files in name order; its
//! `metadata.yaml` is not needed (each file names its topics and types itself).
//!
//! A `.db3` is read from its two tables that every rosbag2 version has: `topics (id, name,
//! type, serialization_format)` and `messages (topic_id, timestamp, data)`, in timestamp
//! order (as `ros2 bag play` does); only `cdr` topics are read.

use std::path::{Path, PathBuf};

use crate::BagError;
use crate::source::{Encoding, Raw};

/// A rosbag2 storage file's kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Storage {
    /// An MCAP file.
    Mcap,
    /// A sqlite3 database (`.db3`).
    Sqlite3,
}

/// True when `path` is a file that starts with SQLite's magic.
pub fn is_sqlite3(path: &Path) -> bool {
    use std::io::Read;
    let mut magic = [0u8; 16];
    path.is_file()
        && std::fs::File::open(path).and_then(|mut f| f.read_exact(&mut magic)).is_ok()
        && &magic == b"SQLite format 3\0"
}

/// The storage files of a rosbag2 directory, in name order (its `.mcap` files, or its `.db3`
/// files when it has no `.mcap`), or `path` itself.
pub fn files(path: &Path) -> Result<Vec<(PathBuf, Storage)>, BagError> {
    if !path.is_dir() {
        let storage = if is_sqlite3(path) { Storage::Sqlite3 } else { Storage::Mcap };
        return Ok(vec![(path.to_path_buf(), storage)]);
    }
    let io = |source| BagError::Io { path: path.to_path_buf(), source };
    let (mut mcap, mut db3) = (Vec::new(), Vec::new());
    for entry in std::fs::read_dir(path).map_err(io)? {
        let p = entry.map_err(io)?.path();
        match p.extension().and_then(|e| e.to_str()) {
            Some("mcap") => mcap.push((p, Storage::Mcap)),
            Some("db3") => db3.push((p, Storage::Sqlite3)),
            _ => {}
        }
    }
    let mut found = if mcap.is_empty() { db3 } else { mcap };
    if found.is_empty() {
        let what = "a directory without .mcap or .db3 files: not a rosbag2 bag".to_string();
        return Err(BagError::NotABag { path: path.to_path_buf(), what });
    }
    found.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(found)
}

/// Calls `f` with every message of the rosbag2 storage file `path`.
pub fn visit_file(path: &Path, storage: Storage, f: &mut dyn FnMut(Raw<'_>)) -> Result<(), BagError> {
    match storage {
        Storage::Mcap => visit(path, f),
        Storage::Sqlite3 => visit_db3(path, f),
    }
}

/// Calls `f` with every message of the sqlite3 storage file `path`, in timestamp order.
pub fn visit_db3(path: &Path, f: &mut dyn FnMut(Raw<'_>)) -> Result<(), BagError> {
    use rusqlite::{Connection, OpenFlags};
    let err = |source| BagError::Sqlite { path: path.to_path_buf(), source };
    let db = Connection::open_with_flags(path, OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX)
        .map_err(err)?;
    let mut topics = std::collections::HashMap::new();
    let mut query = db.prepare("SELECT id, name, type, serialization_format FROM topics").map_err(err)?;
    let mut rows = query.query([]).map_err(err)?;
    while let Some(row) = rows.next().map_err(err)? {
        let (id, name, ty, format): (i64, String, String, String) =
            (row.get(0).map_err(err)?, row.get(1).map_err(err)?, row.get(2).map_err(err)?, row.get(3).map_err(err)?);
        if format == "cdr" {
            topics.insert(id, (name, ty));
        }
    }
    let mut query = db.prepare("SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp, id").map_err(err)?;
    let mut rows = query.query([]).map_err(err)?;
    while let Some(row) = rows.next().map_err(err)? {
        let topic_id: i64 = row.get(0).map_err(err)?;
        let Some((topic, ty)) = topics.get(&topic_id) else { continue };
        let timestamp: i64 = row.get(1).map_err(err)?;
        let data = row.get_ref(2).map_err(err)?.as_blob().map_err(|e| err(e.into()))?;
        let receive_ns = u64::try_from(timestamp).unwrap_or(0);
        f(Raw { topic, type_name: ty, receive_ns, data, encoding: Encoding::Cdr });
    }
    Ok(())
}

/// Calls `f` with every message of the MCAP file `path`, in file order.
pub fn visit(path: &Path, f: &mut dyn FnMut(Raw<'_>)) -> Result<(), BagError> {
    let bytes = std::fs::read(path).map_err(|source| BagError::Io { path: path.to_path_buf(), source })?;
    let mcap_err = |source| BagError::Mcap { path: path.to_path_buf(), source };
    for message in mcap::MessageStream::new(&bytes).map_err(mcap_err)? {
        let m = message.map_err(mcap_err)?;
        let encoding = match m.channel.message_encoding.as_str() {
            "cdr" => Encoding::Cdr,
            "ros1" => Encoding::Ros1,
            _ => continue,
        };
        let Some(schema) = m.channel.schema.as_ref() else { continue };
        f(Raw { topic: &m.channel.topic, type_name: &schema.name, receive_ns: m.log_time, data: &m.data, encoding });
    }
    Ok(())
}
