//! ROS 1 bags (format 2.0) with the `rosbag` crate: connections from the index section,
//! messages from the chunks (bz2 and lz4 chunks are decompressed by the crate).
//!
//! The crate trusts the bag header's `index_pos` and panics when it lies past the file's end
//! (a bag cut short: a copy stopped early, a full disk) or is 0 (a `.bag.active` whose
//! recorder was killed before writing its index). [`index_check`] reads the header first and
//! says so, with the ROS tool that repairs it; any other panic of the crate on a damaged file
//! is caught and reported as an error.

use std::collections::HashMap;
use std::path::Path;

use rosbag::{ChunkRecord, IndexRecord, MessageRecord, RosBag};

use crate::BagError;
use crate::msg::Ros1Reader;
use crate::source::{Encoding, Raw};

/// True when `path` starts with the ROS 1 bag magic `#ROSBAG V2.0`.
pub fn is_ros1(path: &Path) -> bool {
    use std::io::Read;
    let mut magic = [0u8; 12];
    std::fs::File::open(path).and_then(|mut f| f.read_exact(&mut magic)).is_ok() && &magic == b"#ROSBAG V2.0"
}

/// How much of a bag's start [`index_check`] reads: rosbag pads its header record to 4 KiB.
pub const HEAD_BYTES: usize = 64 * 1024;

/// The bag header's `index_pos` against the file: why the crate could not read the bag, if
/// it could not. Format 2.0: the magic line, then the header record (`u32` header length,
/// fields `u32` length + `name=value`, `u32` data length, padding), whose `index_pos` field
/// (`u64`) is where the index section starts; the chunks lie between the record and it.
/// `head` is the file's start (its first [`HEAD_BYTES`] or all of it), `file_len` its length.
pub fn index_check(head: &[u8], file_len: u64) -> Result<(), String> {
    const MAGIC_LEN: usize = 13;
    let short = |_| format!("the bag header is cut short (the file has {file_len} bytes)");
    let mut r = Ros1Reader::new(head);
    r.take(MAGIC_LEN).map_err(short)?;
    let header = r.bytes().map_err(short)?;
    let data_len = r.u32().map_err(short)? as usize;
    let start = r.position() + data_len;
    let mut fields = Ros1Reader::new(header);
    let mut index_pos = None;
    while let Ok(field) = fields.bytes() {
        if let Some(v) = field.strip_prefix(b"index_pos=") {
            index_pos = <[u8; 8]>::try_from(v).ok().map(u64::from_le_bytes);
        }
    }
    let index_pos = index_pos.ok_or("the bag header has no index_pos")?;
    let fix = "`rosbag reindex FILE` (ROS 1) rebuilds the index from the chunks";
    if index_pos == 0 {
        return Err(format!(
            "the bag was never closed: its recorder stopped before writing the index (a .bag.active file); {fix}"
        ));
    }
    if index_pos > file_len {
        return Err(format!(
            "the bag is cut short: its index starts at byte {index_pos}, past the file's end at {file_len} (a copy stopped early, a full disk); {fix}"
        ));
    }
    if index_pos < start as u64 {
        return Err(format!("the bag header's index_pos {index_pos} lies inside the header (ends at byte {start})"));
    }
    Ok(())
}

/// Calls `f` with every message of the bag, in file order.
pub fn visit(path: &Path, f: &mut dyn FnMut(Raw<'_>)) -> Result<(), BagError> {
    let io = |source| BagError::Io { path: path.to_path_buf(), source };
    let (head, file_len) = {
        use std::io::Read;
        let file = std::fs::File::open(path).map_err(io)?;
        let len = file.metadata().map_err(io)?.len();
        let mut head = Vec::with_capacity(HEAD_BYTES);
        file.take(HEAD_BYTES as u64).read_to_end(&mut head).map_err(io)?;
        (head, len)
    };
    index_check(&head, file_len).map_err(|what| BagError::NotABag { path: path.to_path_buf(), what })?;
    // The crate indexes its memory map by the file's own offsets: a damaged file it does not
    // check must be an error here, not the end of the program.
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| read(path, f))).unwrap_or_else(|panic| {
        let why = panic
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| panic.downcast_ref::<&str>().copied())
            .unwrap_or("a panic");
        Err(BagError::NotABag {
            path: path.to_path_buf(),
            what: format!("a damaged ROS 1 bag (the rosbag crate: {why})"),
        })
    })
}

fn read(path: &Path, f: &mut dyn FnMut(Raw<'_>)) -> Result<(), BagError> {
    let ros1 = |source| BagError::Ros1 { path: path.to_path_buf(), source };
    let bag = RosBag::new(path).map_err(|source| BagError::Io { path: path.to_path_buf(), source })?;
    let mut connections: HashMap<u32, (String, String)> = HashMap::new();
    for record in bag.index_records() {
        if let IndexRecord::Connection(c) = record.map_err(ros1)? {
            connections.insert(c.id, (c.topic.to_string(), c.tp.to_string()));
        }
    }
    for record in bag.chunk_records() {
        let ChunkRecord::Chunk(chunk) = record.map_err(ros1)? else { continue };
        for m in chunk.messages() {
            match m.map_err(ros1)? {
                MessageRecord::Connection(c) => {
                    connections.entry(c.id).or_insert_with(|| (c.topic.to_string(), c.tp.to_string()));
                }
                MessageRecord::MessageData(m) => {
                    let Some((topic, ty)) = connections.get(&m.conn_id) else {
                        return Err(BagError::NotABag {
                            path: path.to_path_buf(),
                            what: format!("a message of connection {} that the bag never defines", m.conn_id),
                        });
                    };
                    f(Raw { topic, type_name: ty, receive_ns: m.time, data: m.data, encoding: Encoding::Ros1 });
                }
            }
        }
    }
    Ok(())
}
