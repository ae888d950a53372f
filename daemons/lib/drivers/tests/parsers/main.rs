//! The parsers against published protocol vectors and against encoded streams with link
//! faults mixed in.

mod ld06;
mod mavlink;
mod phidgets;
mod tlog;
mod witmotion;
mod ydlidar;

use std::path::PathBuf;

/// `../shared/data/protocol_vectors/NAME` as bytes.
pub fn vector(name: &str) -> Vec<u8> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../../shared/data/protocol_vectors").join(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.split_whitespace().map(|h| u8::from_str_radix(h, 16).expect("hex byte")).collect()
}
