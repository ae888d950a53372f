//! What the bus commands (`list`, `echo`, `hz`, `pub`) share: the `[bus]` section of the
//! configuration file and the node.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use kestrel_runtime::config::{ConfigError, Validate};
use kestrel_runtime::{Bus, BusConfig};
use kestrel_types::Topic;

/// The `[bus]` section of `path` (other sections belong to the daemons and are not read
/// here), or the defaults.
pub fn bus_config(path: Option<&Path>) -> Result<BusConfig> {
    let Some(path) = path else {
        return Ok(BusConfig::default());
    };
    let text =
        std::fs::read_to_string(path).map_err(|source| ConfigError::Read { path: path.to_path_buf(), source })?;
    let table: toml::Table =
        toml::from_str(&text).map_err(|e| ConfigError::Parse { path: path.to_path_buf(), message: e.to_string() })?;
    let bus: BusConfig = match table.get("bus") {
        None => BusConfig::default(),
        Some(value) => value.clone().try_into().map_err(|e: toml::de::Error| ConfigError::Parse {
            path: PathBuf::from(path),
            message: format!("in [bus]: {e}"),
        })?,
    };
    bus.validate().map_err(|i| ConfigError::Invalid { path: path.to_path_buf(), key: i.key, message: i.message })?;
    Ok(bus)
}

/// A node named `kestrel-<command>-<pid>` on the configured prefix.
pub fn open(command: &str, config: &BusConfig) -> Result<Bus> {
    let name = format!("kestrel-{command}-{}", std::process::id());
    Bus::new(&name, &config.prefix)
        .map(|b| b.with_wait_mode(config.wait))
        .with_context(|| format!("opening the bus for `kestrel {command}`"))
}

/// The topic a user named, as `imu/raw` or `kestrel/imu/raw`.
pub fn topic(prefix: &str, service: &str) -> Result<Topic> {
    match Topic::from_name(prefix, service) {
        Some(t) => Ok(t),
        None => bail!("`{service}` is not a kestrel service under prefix `{prefix}`; known: {}", known()),
    }
}

/// The topic a user named to read, local or of a remote vehicle (`remote/V/pose/live`, as
/// kestrel-bridge brings it in), and the bus configuration whose prefix it lives under.
pub fn any_topic(config: &BusConfig, service: &str) -> Result<(BusConfig, Topic)> {
    match kestrel_types::resolve_name(&config.prefix, service) {
        Some((prefix, topic)) => Ok((BusConfig { prefix, ..config.clone() }, topic)),
        None => bail!(
            "`{service}` is not a kestrel service under prefix `{}`; known: {}, each also as remote/<vehicle>/<topic>",
            config.prefix,
            known()
        ),
    }
}

fn known() -> String {
    Topic::ALL.iter().map(|t| t.path()).collect::<Vec<_>>().join(", ")
}
