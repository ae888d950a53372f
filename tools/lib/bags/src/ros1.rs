//! ROS 1 bags (format 2.0) with the `rosbag` crate: connections from the index section,
//! messages from the chunks (bz2 and lz4 chunks are decompressed by the crate).

use std::collections::HashMap;
use std::path::Path;

use rosbag::{ChunkRecord, IndexRecord, MessageRecord, RosBag};

use crate::BagError;
use crate::source::{Encoding, Raw};

/// True when `path` starts with the ROS 1 bag magic `#ROSBAG V2.0`.
pub fn is_ros1(path: &Path) -> bool {
    use std::io::Read;
    let mut magic = [0u8; 12];
    std::fs::File::open(path).and_then(|mut f| f.read_exact(&mut magic)).is_ok() && &magic == b"#ROSBAG V2.0"
}

/// Calls `f` with every message of the bag, in file order.
pub fn visit(path: &Path, f: &mut dyn FnMut(Raw<'_>)) -> Result<(), BagError> {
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
