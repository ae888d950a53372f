//! The one configuration idiom of kestrel: TOML, serde, every key defaulted, unknown keys
//! and out-of-range values rejected with the dotted key and the file named.
//!
//! A configuration is a struct with `#[serde(deny_unknown_fields, default)]` on it and on
//! every section, implementing [`Validate`] for the ranges serde cannot express. Sections
//! validate themselves with keys relative to the section; the struct that holds them
//! prefixes the section's name with [`Invalid::within`]. Pure libraries (the method, the
//! simulator) use this crate as the daemons do, without linking the transport.
//!
//! ## Adding a key
//! 1. A field with a doc comment (the unit in its name, `_ms`, `_m_s2`) and its default in
//!    the section's `Default`.
//! 2. Its range in the section's [`Validate`] (`check_range` for numbers).
//! 3. The same key with its default value in the daemon's file under `config/`: each
//!    daemon has a test that its shipped file equals its defaults.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use serde::de::DeserializeOwned;

/// A configuration that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read configuration file {}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The file is not valid TOML for this program, e.g. an unknown key or a wrong type.
    #[error("configuration file {}: {message}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A value is out of its range.
    #[error("configuration file {}: `{key}` {message}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The dotted key.
        key: String,
        /// What is wrong.
        message: String,
    },
}

/// A value out of range: the dotted key (`estimator.filter.gain`) and what is wrong.
#[derive(Debug, Clone, PartialEq)]
pub struct Invalid {
    /// Dotted path of the key.
    pub key: String,
    /// What is wrong, e.g. "must be in 0..=1, got 3".
    pub message: String,
}

impl Invalid {
    /// An error for `key`.
    pub fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        Self { key: key.into(), message: message.into() }
    }

    /// The same error with `section.` put in front of the key.
    pub fn within(mut self, section: &str) -> Self {
        self.key = format!("{section}.{}", self.key);
        self
    }
}

impl std::fmt::Display for Invalid {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "`{}` {}", self.key, self.message)
    }
}

impl std::error::Error for Invalid {}

/// Range checks serde cannot express.
pub trait Validate {
    /// `Ok` when every value is usable.
    fn validate(&self) -> Result<(), Invalid>;
}

/// `Ok` when `lo <= value <= hi`.
pub fn check_range<T: PartialOrd + std::fmt::Display>(key: &str, value: T, lo: T, hi: T) -> Result<(), Invalid> {
    if value >= lo && value <= hi {
        Ok(())
    } else {
        Err(Invalid::new(key, format!("must be in {lo}..={hi}, got {value}")))
    }
}

/// `Ok` when every value is a finite number above zero; else names the first that is not.
pub fn positive(values: &[(&str, f64)]) -> Result<(), Invalid> {
    match values.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
        None => Ok(()),
        Some((key, v)) => Err(Invalid::new(*key, format!("must be a positive number, got {v}"))),
    }
}

/// Parses `text` (from `path`, for messages) and validates it.
pub fn parse<T: DeserializeOwned + Validate>(text: &str, path: &Path) -> Result<T, ConfigError> {
    let config: T =
        toml::from_str(text).map_err(|e| ConfigError::Parse { path: path.to_path_buf(), message: e.to_string() })?;
    config.validate().map_err(|i| ConfigError::Invalid { path: path.to_path_buf(), key: i.key, message: i.message })?;
    Ok(config)
}

/// Loads `path`, or the defaults when no file is given.
pub fn load<T: DeserializeOwned + Default + Validate>(path: Option<&Path>) -> Result<T, ConfigError> {
    match path {
        None => {
            let config = T::default();
            config.validate().map_err(|i| ConfigError::Invalid {
                path: PathBuf::from("(defaults)"),
                key: i.key,
                message: i.message,
            })?;
            Ok(config)
        }
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|source| ConfigError::Read { path: path.to_path_buf(), source })?;
            parse(&text, path)
        }
    }
}

/// How a receive loop waits for samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WaitMode {
    /// Sleep on the first subscriber's semaphore in shared memory (a futex) until a
    /// publisher posts it: no CPU while idle, a few µs of wake-up latency. The other
    /// subscribers of the loop are polled on every wake-up and at least every few ms.
    #[default]
    Event,
    /// Sleep on a WaitSet (epoll over iceoryx2's unix-datagram events) until any
    /// subscriber's publisher notifies: every subscriber wakes the loop alike, at tens of µs.
    Waitset,
    /// Spin over the subscribers (yielding the CPU on every empty poll): lowest latency, one
    /// core fully busy unless other threads want it. Subscribers opened
    /// for it take no wake-ups, so a dead publisher is not announced.
    BusyPoll,
}

/// The `[bus]` section every configuration file has.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BusConfig {
    /// Service-name prefix: `kestrel` gives `kestrel/imu/raw`. Two pipelines on one host
    /// need two prefixes.
    pub prefix: String,
    /// `event` (default), `waitset` or `busy-poll`.
    pub wait: WaitMode,
    /// Housekeeping interval of the receive loop, ms (watchdog, health, status).
    pub tick_ms: u64,
    /// In the `event` mode, the share of a periodic source's period a receive loop may spend
    /// awake around each expected sample, so that the sample finds it running instead of
    /// asleep (0 to 0.5; 0, the default: always sleep until the sample). 0.05 is at most
    /// 50 µs of every ms at 1 kHz. It lost on the 2-core machine kestrel is measured on
    /// (`kestrel-runtime`'s `anticipate` module has the figures): measure it on yours with
    /// `kestrel bench --modes event --spin-budget 0.05` before turning it on.
    pub spin_budget: f64,
    /// The CPU wake-up latency this process asks the kernel for while it runs, µs (Linux PM
    /// QoS, `/dev/cpu_dma_latency`; unset, the default: none). 0 keeps idle cores polling
    /// instead of sleeping: every wake-up is faster, at the price of power. Needs write
    /// access to the file (root, or a udev rule); without it the process warns and goes on.
    pub cpu_dma_latency_us: Option<u32>,
}

/// The default `[bus] spin_budget`: off.
pub const DEFAULT_SPIN_BUDGET: f64 = 0.0;

impl Default for BusConfig {
    fn default() -> Self {
        Self {
            prefix: kestrel_types::DEFAULT_PREFIX.to_string(),
            wait: WaitMode::Event,
            tick_ms: 100,
            spin_budget: DEFAULT_SPIN_BUDGET,
            cpu_dma_latency_us: None,
        }
    }
}

impl Validate for BusConfig {
    fn validate(&self) -> Result<(), Invalid> {
        let ok = !self.prefix.is_empty()
            && !self.prefix.starts_with('/')
            && !self.prefix.ends_with('/')
            && self.prefix.chars().all(|c| c.is_ascii_alphanumeric() || "_-./".contains(c));
        if !ok {
            return Err(Invalid::new(
                "bus.prefix",
                format!("must be letters, digits, `_-./`, not start or end with `/`, got {:?}", self.prefix),
            ));
        }
        check_range("bus.tick_ms", self.tick_ms, 1, 10_000)?;
        check_range("bus.spin_budget", self.spin_budget, 0.0, 0.5)?;
        match self.cpu_dma_latency_us {
            Some(us) => check_range("bus.cpu_dma_latency_us", us, 0, i32::MAX as u32),
            None => Ok(()),
        }
    }
}

impl BusConfig {
    /// The tick as a duration.
    pub fn tick(&self) -> std::time::Duration {
        std::time::Duration::from_millis(self.tick_ms)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positive_names_the_first_value_that_is_not() {
        assert!(positive(&[("a", 1.0), ("b", 1e-300)]).is_ok());
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = positive(&[("a", 1.0), ("b", bad), ("c", -2.0)]).expect_err("refused");
            assert_eq!(e.key, "b", "{bad}");
            assert!(e.to_string().contains("must be a positive number"), "{e}");
        }
    }

    #[derive(Debug, Default, Deserialize)]
    #[serde(deny_unknown_fields, default)]
    struct Sample {
        bus: BusConfig,
    }

    impl Validate for Sample {
        fn validate(&self) -> Result<(), Invalid> {
            self.bus.validate()
        }
    }

    fn parse_sample(text: &str) -> Result<Sample, ConfigError> {
        parse(text, Path::new("test.toml"))
    }

    #[test]
    fn empty_file_gives_defaults() {
        let c = parse_sample("").expect("defaults");
        assert_eq!(c.bus, BusConfig::default());
    }

    #[test]
    fn unknown_key_is_named_with_the_file() {
        let e = parse_sample("[bus]\nprefx = \"a\"\n").expect_err("unknown key").to_string();
        assert!(e.contains("prefx"), "{e}");
        assert!(e.contains("test.toml"), "{e}");
    }

    #[test]
    fn out_of_range_value_is_named() {
        let e = parse_sample("[bus]\ntick_ms = 0\n").expect_err("range").to_string();
        assert!(e.contains("bus.tick_ms"), "{e}");
        let e = parse_sample("[bus]\nprefix = \"/x\"\n").expect_err("prefix").to_string();
        assert!(e.contains("bus.prefix"), "{e}");
    }

    #[test]
    fn wrong_enum_value_is_named() {
        let e = parse_sample("[bus]\nwait = \"sometimes\"\n").expect_err("enum").to_string();
        assert!(e.contains("sometimes") && e.contains("test.toml"), "{e}");
    }
}
