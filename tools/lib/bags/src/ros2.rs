//! rosbag2 with the MCAP storage (the default since ROS 2 Iron), or any MCAP file of
//! `cdr` or `ros1` messages, with the `mcap` crate; and rosbag2 with the sqlite3 storage
//! (`.db3`, the default up to Humble) with `rusqlite` (SQLite built in: no system library).
//! A rosbag2 directory is read through its `.mcap` or `.db3` files in name order; its
//! `metadata.yaml` is not needed (each file names its topics and types itself).
//!
//! A `.db3` is read from its two tables that every rosbag2 version has: `topics (id, name,
//! type, serialization_format)` and `messages (topic_id, timestamp, data)`, in timestamp
//! order (as `ros2 bag play` does); only `cdr` topics are read.
//!
//! `ros2 bag record --compression-format zstd`: with `--compression-mode message` each
//! message is a zstd frame (told from CDR by the frame's magic, so `metadata.yaml` is not
//! needed), decompressed on reading; with `--compression-mode file` each storage file is
//! `NAME.db3.zstd` (or `.mcap.zstd`), decompressed into a temporary file that is removed
//! after reading.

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

/// The zstd frame magic, little-endian `0xFD2FB528`.
const ZSTD_MAGIC: [u8; 4] = [0x28, 0xb5, 0x2f, 0xfd];

/// A CDR message's bytes: decompressed when rosbag2 compressed it (`--compression-mode
/// message`); CDR begins with its encapsulation header (`00 00` or `00 01`), never this magic.
fn message_bytes<'a>(data: &'a [u8], scratch: &'a mut Vec<u8>, path: &Path) -> Result<&'a [u8], BagError> {
    if !data.starts_with(&ZSTD_MAGIC) {
        return Ok(data);
    }
    scratch.clear();
    zstd::stream::copy_decode(data, &mut *scratch)
        .map_err(|source| BagError::Io { path: path.to_path_buf(), source })?;
    Ok(scratch)
}

/// The storage of a rosbag2 storage file name, and whether it is `.zstd`-compressed.
fn storage_of(name: &str) -> Option<(Storage, bool)> {
    let (base, compressed) = match name.strip_suffix(".zstd") {
        Some(base) => (base, true),
        None => (name, false),
    };
    if base.ends_with(".mcap") {
        Some((Storage::Mcap, compressed))
    } else if base.ends_with(".db3") {
        Some((Storage::Sqlite3, compressed))
    } else {
        None
    }
}

/// True when `path` is a file that starts with SQLite's magic.
pub fn is_sqlite3(path: &Path) -> bool {
    use std::io::Read;
    let mut magic = [0u8; 16];
    path.is_file()
        && std::fs::File::open(path).and_then(|mut f| f.read_exact(&mut magic)).is_ok()
        && &magic == b"SQLite format 3\0"
}

/// One storage file of a rosbag2.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StorageFile {
    /// The file.
    pub path: PathBuf,
    /// Its storage.
    pub storage: Storage,
    /// Compressed whole with zstd (`--compression-mode file`: `NAME.db3.zstd`).
    pub zstd: bool,
}

/// The storage files of a rosbag2 directory, in name order (its `.mcap` files, or its `.db3`
/// files when it has no `.mcap`; either `.zstd`-compressed), or `path` itself; never empty.
pub fn files(path: &Path) -> Result<Vec<StorageFile>, BagError> {
    if !path.is_dir() {
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        let (storage, zstd) = match storage_of(name) {
            Some((storage, true)) => (storage, true),
            _ if is_sqlite3(path) => (Storage::Sqlite3, false),
            _ => (Storage::Mcap, false),
        };
        return Ok(vec![StorageFile { path: path.to_path_buf(), storage, zstd }]);
    }
    let io = |source| BagError::Io { path: path.to_path_buf(), source };
    let (mut mcap, mut db3) = (Vec::new(), Vec::new());
    for entry in std::fs::read_dir(path).map_err(io)? {
        let p = entry.map_err(io)?.path();
        let Some((storage, zstd)) = storage_of(p.file_name().and_then(|n| n.to_str()).unwrap_or("")) else {
            continue;
        };
        let file = StorageFile { path: p, storage, zstd };
        if storage == Storage::Mcap { mcap.push(file) } else { db3.push(file) }
    }
    let mut found = if mcap.is_empty() { db3 } else { mcap };
    if found.is_empty() {
        let what = "a directory without .mcap or .db3 files: not a rosbag2 bag".to_string();
        return Err(BagError::NotABag { path: path.to_path_buf(), what });
    }
    found.sort_by_cached_key(|f| split_order(&f.path));
    Ok(found)
}

/// The order of a split bag's files: rosbag2 names them `NAME_0`, `NAME_1`, … `NAME_10`, so
/// the number after the last `_` counts as a number (name order would put `_10` before `_2`).
fn split_order(path: &Path) -> (String, u64, String) {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("").to_string();
    let stem = name.split('.').next().unwrap_or("");
    match stem.rsplit_once('_').map(|(head, n)| (head, n.parse::<u64>())) {
        Some((head, Ok(n))) => (head.to_string(), n, name),
        _ => (stem.to_string(), 0, name),
    }
}

/// Calls `f` with every message of a rosbag2 storage file.
pub fn visit_file(file: &StorageFile, f: &mut dyn FnMut(Raw<'_>)) -> Result<(), BagError> {
    let io = |source| BagError::Io { path: file.path.clone(), source };
    let decompressed = if file.zstd {
        // A temporary file, not memory: SQLite opens files, and a bag can be gigabytes. It
        // keeps the storage's name at its end and is removed when dropped, whatever happens.
        let stem = file.path.file_stem().and_then(|n| n.to_str()).unwrap_or("storage");
        let mut tmp =
            tempfile::Builder::new().prefix("kestrel-bag-").suffix(&format!("-{stem}")).tempfile().map_err(io)?;
        let input = std::fs::File::open(&file.path).map_err(io)?;
        zstd::stream::copy_decode(input, tmp.as_file_mut()).map_err(io)?;
        Some(tmp)
    } else {
        None
    };
    let path = decompressed.as_ref().map_or(file.path.as_path(), |t| t.path());
    match file.storage {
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
    let mut scratch = Vec::new();
    let mut rows = query.query([]).map_err(err)?;
    while let Some(row) = rows.next().map_err(err)? {
        let topic_id: i64 = row.get(0).map_err(err)?;
        let Some((topic, ty)) = topics.get(&topic_id) else { continue };
        let timestamp: i64 = row.get(1).map_err(err)?;
        let data = row.get_ref(2).map_err(err)?.as_blob().map_err(|e| err(e.into()))?;
        let data = message_bytes(data, &mut scratch, path)?;
        let receive_ns = u64::try_from(timestamp).unwrap_or(0);
        f(Raw { topic, type_name: ty, receive_ns, data, encoding: Encoding::Cdr });
    }
    Ok(())
}

/// Calls `f` with every message of the MCAP file `path`, in file order.
pub fn visit(path: &Path, f: &mut dyn FnMut(Raw<'_>)) -> Result<(), BagError> {
    let bytes = std::fs::read(path).map_err(|source| BagError::Io { path: path.to_path_buf(), source })?;
    let mcap_err = |source| BagError::Mcap { path: path.to_path_buf(), source };
    let mut scratch = Vec::new();
    for message in mcap::MessageStream::new(&bytes).map_err(mcap_err)? {
        let m = message.map_err(mcap_err)?;
        let encoding = match m.channel.message_encoding.as_str() {
            "cdr" => Encoding::Cdr,
            "ros1" => Encoding::Ros1,
            _ => continue,
        };
        let Some(schema) = m.channel.schema.as_ref() else { continue };
        // A ROS 1 message could begin with the zstd magic (its header's seq); CDR never does.
        let data = if encoding == Encoding::Cdr { message_bytes(&m.data, &mut scratch, path)? } else { &m.data };
        f(Raw { topic: &m.channel.topic, type_name: &schema.name, receive_ns: m.log_time, data, encoding });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_split_bag_s_files_are_read_in_their_numbers_order_of_one_storage() {
        let scratch = tempfile::tempdir().expect("dir");
        let dir = scratch.path();
        for n in [0, 1, 2, 10, 11] {
            std::fs::write(dir.join(format!("run_{n}.db3")), b"").expect("write");
        }
        std::fs::write(dir.join("metadata.yaml"), b"").expect("write");
        let names: Vec<String> = files(dir)
            .expect("files")
            .iter()
            .map(|f| f.path.file_name().and_then(|n| n.to_str()).unwrap_or("").to_string())
            .collect();
        assert_eq!(names, ["run_0.db3", "run_1.db3", "run_2.db3", "run_10.db3", "run_11.db3"]);
        // An MCAP beside them is the bag (a converted one): the .db3 files are left alone.
        std::fs::write(dir.join("run_0.mcap.zstd"), b"").expect("write");
        let found = files(dir).expect("files");
        assert_eq!((found.len(), found[0].storage, found[0].zstd), (1, Storage::Mcap, true));
    }
}
