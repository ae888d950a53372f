//! Request-response services: commands a tool sends to a daemon and waits for an answer.

use crate::payload::ZeroCopySend;

use crate::assert_layout;

/// Bytes of a path in [`MapSaveRequest`].
pub const MAP_SAVE_PATH_LEN: usize = 512;
/// Bytes of the message in [`MapSaveResponse`].
pub const MAP_SAVE_MESSAGE_LEN: usize = 240;

/// The request-response services kestrel offers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RequestService {
    /// Ask the mapper to write its map: [`MapSaveRequest`] → [`MapSaveResponse`].
    MapSave,
}

impl RequestService {
    /// The part of the service name after the prefix.
    pub fn path(self) -> &'static str {
        match self {
            RequestService::MapSave => "map/save",
        }
    }
}

/// The iceoryx2 service name of a request-response service under `prefix`.
pub fn request_service_name(prefix: &str, service: RequestService) -> String {
    let prefix = prefix.trim_end_matches('/');
    if prefix.is_empty() { service.path().to_string() } else { format!("{prefix}/{}", service.path()) }
}

fn to_fixed<const N: usize>(s: &str) -> Option<[u8; N]> {
    if s.len() >= N || s.as_bytes().contains(&0) {
        return None;
    }
    let mut out = [0u8; N];
    out[..s.len()].copy_from_slice(s.as_bytes());
    Some(out)
}

fn from_fixed(bytes: &[u8]) -> &str {
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    match core::str::from_utf8(&bytes[..end]) {
        Ok(s) => s,
        Err(e) => core::str::from_utf8(&bytes[..e.valid_up_to()]).unwrap_or(""),
    }
}

/// Write the map as binary PLY to `path` (absolute, UTF-8, NUL-terminated).
///
/// Type name `kestrel.MapSaveRequest.v1`, 512 bytes: `char path[512]`.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("kestrel.MapSaveRequest.v1")]
#[repr(C)]
pub struct MapSaveRequest {
    /// Absolute path of the PLY file to write, NUL-padded.
    pub path: [u8; MAP_SAVE_PATH_LEN],
}
assert_layout!(MapSaveRequest, size = 512, align = 1);

impl MapSaveRequest {
    /// A request for `path`; `None` when it is too long or contains NUL.
    pub fn new(path: &str) -> Option<Self> {
        to_fixed(path).map(|path| Self { path })
    }

    /// The requested path.
    pub fn path(&self) -> &str {
        from_fixed(&self.path)
    }
}

/// The mapper's answer to a [`MapSaveRequest`].
///
/// Type name `kestrel.MapSaveResponse.v1`, 256 bytes, alignment 8: `uint32_t ok` at 0
/// (1 = written), `uint32_t reserved` at 4, `uint64_t points` at 8, `char message[240]` at 16.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("kestrel.MapSaveResponse.v1")]
#[repr(C)]
pub struct MapSaveResponse {
    /// 1 when the file was written, 0 otherwise.
    pub ok: u32,
    /// Always 0.
    pub reserved: u32,
    /// Points (voxels) written.
    pub points: u64,
    /// What happened, e.g. the I/O error; UTF-8, NUL-padded.
    pub message: [u8; MAP_SAVE_MESSAGE_LEN],
}
assert_layout!(MapSaveResponse, size = 256, align = 8);

impl MapSaveResponse {
    /// A response; the message is cut to fit.
    pub fn new(ok: bool, points: u64, message: &str) -> Self {
        let mut end = message.len().min(MAP_SAVE_MESSAGE_LEN - 1);
        while !message.is_char_boundary(end) {
            end -= 1;
        }
        let mut bytes = [0u8; MAP_SAVE_MESSAGE_LEN];
        bytes[..end].copy_from_slice(&message.as_bytes()[..end]);
        Self { ok: u32::from(ok), reserved: 0, points, message: bytes }
    }

    /// The message.
    pub fn message(&self) -> &str {
        from_fixed(&self.message)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_round_trip_and_overlong_ones_are_refused() {
        assert_eq!(MapSaveRequest::new("/tmp/map.ply").map(|r| r.path().to_string()), Some("/tmp/map.ply".into()));
        assert!(MapSaveRequest::new(&"x".repeat(600)).is_none());
        assert!(MapSaveRequest::new("a\0b").is_none());
    }

    #[test]
    fn responses_cut_long_messages() {
        let r = MapSaveResponse::new(false, 0, &"é".repeat(200));
        assert!(r.message().len() < MAP_SAVE_MESSAGE_LEN);
        assert_eq!(r.ok, 0);
        assert_eq!(request_service_name("kestrel", RequestService::MapSave), "kestrel/map/save");
    }
}
