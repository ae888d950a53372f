//! rosbag2 with the MCAP storage (the default since ROS 2 Iron), or any MCAP file of
//! `cdr` or `ros1` messages, with the `mcap` crate. A rosbag2 directory is read through its
//! `.mcap` files in name order; its `metadata.yaml` is not needed (each MCAP file names its
//! channels' topics and types itself).

use std::path::{Path, PathBuf};

use crate::BagError;
use crate::source::{Encoding, Raw};

/// The MCAP files of a rosbag2 directory, in name order, or `path` itself.
pub fn files(path: &Path) -> Result<Vec<PathBuf>, BagError> {
    if !path.is_dir() {
        return Ok(vec![path.to_path_buf()]);
    }
    let io = |source| BagError::Io { path: path.to_path_buf(), source };
    let mut mcap = Vec::new();
    let mut db3 = false;
    for entry in std::fs::read_dir(path).map_err(io)? {
        let p = entry.map_err(io)?.path();
        match p.extension().and_then(|e| e.to_str()) {
            Some("mcap") => mcap.push(p),
            Some("db3") => db3 = true,
            _ => {}
        }
    }
    if mcap.is_empty() {
        let what = if db3 {
            "a rosbag2 directory with the sqlite3 storage (.db3), which kestrel does not read: convert it to MCAP first (`ros2 bag convert`, or `rosbags-convert --dst-storage mcap`)".to_string()
        } else {
            "a directory without .mcap files: not a rosbag2 bag".to_string()
        };
        return Err(BagError::NotABag { path: path.to_path_buf(), what });
    }
    mcap.sort();
    Ok(mcap)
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
