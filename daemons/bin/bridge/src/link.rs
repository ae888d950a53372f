//! The Zenoh session: its configuration from `[zenoh]` (or a whole Zenoh configuration
//! file), the key expressions, and whether any other machine is connected.

use std::time::Duration;

use zenoh::Wait;

use crate::config::BridgeConfig;

/// The first chunk of every key expression the bridge uses.
pub const KEY_ROOT: &str = "kestrel";

/// How long a reliable publication may wait for a congested link before Zenoh gives the
/// link up and reconnects, µs: long enough to ride out a burst of points on a slow radio,
/// short enough that a dead link does not hold the bridge for Zenoh's default 5 s.
const BLOCK_BEFORE_CLOSE_US: u64 = 2_000_000;

/// How long a link may stay silent before Zenoh takes it for dead, ms (Zenoh's default:
/// 10 s). A vehicle's radio that is gone for seconds is gone: the bridge says so in
/// `bridge/health` and reconnects within a second of it coming back, instead of a TCP
/// connection hanging on for 10 s.
const LEASE_MS: u64 = 4_000;

/// The link could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The Zenoh configuration (the file, or a value of `[zenoh]`) was refused.
    #[error("Zenoh configuration: {0}")]
    Config(String),
    /// The session did not open (e.g. the listen endpoint is taken).
    #[error("cannot open the Zenoh session: {0}")]
    Open(String),
    /// A publisher or subscriber could not be declared.
    #[error("cannot declare the Zenoh {what} on `{key}`: {message}")]
    Declare {
        /// Publisher or subscriber.
        what: &'static str,
        /// The key expression.
        key: String,
        /// Zenoh's error.
        message: String,
    },
}

/// `kestrel/<vehicle>/<topic>`; `vehicle` may be `*`.
pub fn key(vehicle: &str, topic: kestrel_types::Topic) -> String {
    format!("{KEY_ROOT}/{vehicle}/{}", topic.path())
}

/// The vehicle a key expression of [`key`]'s form names.
pub fn vehicle_of(key: &str) -> Option<&str> {
    key.strip_prefix(KEY_ROOT)?.strip_prefix('/')?.split('/').next().filter(|v| !v.is_empty())
}

/// The Zenoh configuration of `config`: the file, if any, then `mode`, `listen` and
/// `connect` over it; without a file, no multicast scouting either (the default listens on
/// this machine only and announces itself nowhere).
pub fn zenoh_config(config: &BridgeConfig) -> Result<zenoh::Config, LinkError> {
    let z = &config.zenoh;
    let err = |e: zenoh::Error| LinkError::Config(e.to_string());
    let json = |v: &[String]| serde_json_list(v);
    let mut c = if z.config_file.as_os_str().is_empty() {
        let mut c = zenoh::Config::default();
        c.insert_json5("scouting/multicast/enabled", "false").map_err(err)?;
        c.insert_json5(
            "transport/link/tx/queue/congestion_control/block/wait_before_close",
            &BLOCK_BEFORE_CLOSE_US.to_string(),
        )
        .map_err(err)?;
        c.insert_json5("transport/link/tx/lease", &LEASE_MS.to_string()).map_err(err)?;
        c
    } else {
        zenoh::Config::from_file(&z.config_file)
            .map_err(|e| LinkError::Config(format!("{}: {e}", z.config_file.display())))?
    };
    if let Some(mode) = z.mode {
        c.insert_json5("mode", &format!("\"{}\"", mode.name())).map_err(err)?;
    }
    if let Some(listen) = &z.listen {
        c.insert_json5("listen/endpoints", &json(listen)).map_err(err)?;
    }
    if let Some(connect) = &z.connect {
        c.insert_json5("connect/endpoints", &json(connect)).map_err(err)?;
        // Never wait at start for a peer that is not up yet, never exit because of one: with
        // no deadline (-1) and no exit, Zenoh connects in the background and retries, also
        // after a lost link (a deadline of 0 would try once, never again).
        c.insert_json5("connect/timeout_ms", "-1").map_err(err)?;
        c.insert_json5("connect/exit_on_failure", "false").map_err(err)?;
        c.insert_json5("connect/retry", "{ period_init_ms: 250, period_max_ms: 1000, period_increase_factor: 2 }")
            .map_err(err)?;
    }
    Ok(c)
}

fn serde_json_list(values: &[String]) -> String {
    let quoted: Vec<String> = values.iter().map(|v| format!("{v:?}")).collect();
    format!("[{}]", quoted.join(","))
}

/// Opens the session.
pub fn open(config: zenoh::Config) -> Result<zenoh::Session, LinkError> {
    zenoh::open(config).wait().map_err(|e| LinkError::Open(e.to_string()))
}

/// Other Zenoh nodes this session is connected to now (peers and routers).
pub fn connected(session: &zenoh::Session) -> usize {
    let info = session.info();
    info.peers_zid().wait().count() + info.routers_zid().wait().count()
}

/// How often the inbound threads look up from a silent link (shutdown requests).
pub const POLL: Duration = Duration::from_millis(100);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::BridgeConfig;

    #[test]
    fn the_defaults_and_a_connecting_client_make_valid_zenoh_configurations() {
        let mut c = BridgeConfig::default();
        zenoh_config(&c).expect("defaults");
        c.zenoh.mode = Some(crate::config::Mode::Client);
        c.zenoh.connect = Some(vec!["tcp/127.0.0.1:7447".into()]);
        zenoh_config(&c).expect("client");
    }

    #[test]
    fn keys_name_the_vehicle_and_the_topic() {
        let k = key("v1", kestrel_types::Topic::PoseLive);
        assert_eq!(k, "kestrel/v1/pose/live");
        assert_eq!(vehicle_of(&k), Some("v1"));
        assert_eq!(vehicle_of("kestrel//x"), None);
        assert_eq!(vehicle_of("other/v1/x"), None);
    }
}
