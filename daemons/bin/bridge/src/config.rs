//! kestrel-bridge's configuration (`config/bridge.toml`): the vehicle's name, the topics
//! carried and how, and the Zenoh link.

use std::path::PathBuf;

use kestrel_runtime::config::{BusConfig, Invalid, Validate, check_range};
use kestrel_runtime::daemon::DaemonConfig;
use kestrel_types::Topic;
use serde::Deserialize;

/// The whole file.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BridgeConfig {
    /// `[bus]`: the local prefix, under which incoming topics appear as `remote/V/<topic>`.
    pub bus: BusConfig,
    /// `[bridge]`: the vehicle and the topics.
    pub bridge: BridgeSection,
    /// `[zenoh]`: the link.
    pub zenoh: ZenohSection,
}

/// `[bridge]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BridgeSection {
    /// This machine's name in the key expressions, `kestrel/<vehicle>/<topic>`: unique in
    /// the Zenoh network (letters, digits, `_` and `-`).
    pub vehicle: String,
    /// The topics carried, one `[[bridge.topic]]` each.
    #[serde(rename = "topic")]
    pub topics: Vec<TopicEntry>,
}

/// Which way a topic crosses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    /// This machine's topic is published to the others.
    Out,
    /// The others' topic is republished here as `remote/<vehicle>/<topic>`.
    In,
    /// Both.
    Both,
}

impl Direction {
    /// Whether this machine publishes the topic to the network.
    pub fn sends(self) -> bool {
        matches!(self, Direction::Out | Direction::Both)
    }
    /// Whether this machine takes the topic from the network.
    pub fn receives(self) -> bool {
        matches!(self, Direction::In | Direction::Both)
    }
}

/// What a topic may lose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Policy {
    /// The newest sample wins (optionally at `rate_hz`); a congested or broken link drops,
    /// and nothing queues. For `pose/live` and the health reports.
    Latest,
    /// Every sample while the link is up (Zenoh reliable, congestion control `Block`);
    /// what an outage loses is counted from `seq` on the receiving side.
    Reliable,
}

/// One `[[bridge.topic]]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TopicEntry {
    /// The topic, e.g. `pose/live`.
    pub name: String,
    /// `out`, `in` or `both`.
    pub direction: Direction,
    /// `latest` or `reliable`.
    pub policy: Policy,
    /// `latest` topics sent out: at most this many samples a second (0 or absent: every one).
    #[serde(default)]
    pub rate_hz: Option<f64>,
    /// `in` and `both` topics: the remote vehicle taken from, or `*` for every one (the default).
    #[serde(default)]
    pub from: Option<String>,
}

/// A topic entry parsed: what the daemon runs on.
#[derive(Debug, Clone, PartialEq)]
pub struct Route {
    /// The topic.
    pub topic: Topic,
    /// Which way.
    pub direction: Direction,
    /// What it may lose.
    pub policy: Policy,
    /// Shortest interval between two samples sent out, ns (0: every one).
    pub min_interval_ns: u64,
    /// The vehicle taken from, `None` for every one.
    pub from: Option<String>,
}

impl BridgeConfig {
    /// The routes of `[[bridge.topic]]`; only valid after [`Validate::validate`].
    pub fn routes(&self) -> Vec<Route> {
        self.bridge
            .topics
            .iter()
            .filter_map(|e| {
                let topic = Topic::from_name("", &e.name)?;
                let rate = e.rate_hz.unwrap_or(0.0);
                Some(Route {
                    topic,
                    direction: e.direction,
                    policy: e.policy,
                    min_interval_ns: if rate > 0.0 { (1e9 / rate) as u64 } else { 0 },
                    from: e.from.clone().filter(|f| f != "*"),
                })
            })
            .collect()
    }
}

impl Default for BridgeSection {
    fn default() -> Self {
        let entry = |name: &str, policy, rate_hz| TopicEntry {
            name: name.to_string(),
            direction: Direction::Out,
            policy,
            rate_hz,
            from: None,
        };
        Self {
            vehicle: "vehicle".to_string(),
            topics: vec![
                entry("pose/live", Policy::Latest, Some(50.0)),
                entry("pose/corrected", Policy::Reliable, None),
                entry("motion", Policy::Reliable, None),
                entry("points", Policy::Reliable, None),
                entry("imu/health", Policy::Latest, None),
                entry("lidar/health", Policy::Latest, None),
                entry("bridge/health", Policy::Latest, None),
            ],
        }
    }
}

/// Zenoh's mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Talks to other peers directly (and through routers).
    Peer,
    /// Talks through one router or peer it connects to.
    Client,
}

impl Mode {
    /// Zenoh's name of the mode.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Peer => "peer",
            Mode::Client => "client",
        }
    }
}

/// `[zenoh]`. `mode`, `listen` and `connect`, when given, override what `config_file`
/// says; without a `config_file` the defaults are a peer listening on loopback only.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ZenohSection {
    /// `peer` or `client`.
    pub mode: Option<Mode>,
    /// Endpoints to listen on, e.g. `tcp/127.0.0.1:7447`.
    pub listen: Option<Vec<String>>,
    /// Endpoints to connect to (retried until they answer).
    pub connect: Option<Vec<String>>,
    /// A whole Zenoh configuration (JSON5, Zenoh's own format: TLS, access control, …);
    /// empty: none.
    pub config_file: PathBuf,
}

/// The endpoint a bridge listens on without configuration: this machine only.
pub const DEFAULT_LISTEN: &str = "tcp/127.0.0.1:7447";

impl Default for ZenohSection {
    fn default() -> Self {
        Self {
            mode: Some(Mode::Peer),
            listen: Some(vec![DEFAULT_LISTEN.to_string()]),
            connect: Some(Vec::new()),
            config_file: PathBuf::new(),
        }
    }
}

fn check_endpoints(key: &str, endpoints: &Option<Vec<String>>) -> Result<(), Invalid> {
    for (i, e) in endpoints.iter().flatten().enumerate() {
        let well_formed = e.split_once('/').is_some_and(|(proto, addr)| !proto.is_empty() && !addr.is_empty());
        if !well_formed {
            return Err(Invalid::new(
                format!("{key}[{i}]"),
                format!("`{e}` is not a Zenoh endpoint like `{DEFAULT_LISTEN}`"),
            ));
        }
    }
    Ok(())
}

impl Validate for TopicEntry {
    fn validate(&self) -> Result<(), Invalid> {
        if Topic::from_name("", &self.name).is_none() {
            let known: Vec<_> = Topic::ALL.iter().map(|t| t.path()).collect();
            return Err(Invalid::new("name", format!("`{}` is not a kestrel topic ({})", self.name, known.join(", "))));
        }
        if let Some(rate) = self.rate_hz {
            if self.policy == Policy::Reliable {
                return Err(Invalid::new(
                    "rate_hz",
                    "applies to `latest` topics only: a reliable topic carries every sample",
                ));
            }
            check_range("rate_hz", rate, 0.0, 100_000.0)?;
        }
        match (&self.from, self.direction) {
            (Some(_), Direction::Out) => {
                Err(Invalid::new("from", "applies to `in` and `both` topics only: an `out` topic is this vehicle's"))
            }
            (Some(f), _) if f != "*" && !kestrel_types::valid_vehicle_name(f) => Err(Invalid::new(
                "from",
                format!("`{f}` is neither `*` nor a vehicle name (letters, digits, `_`, `-`)"),
            )),
            _ => Ok(()),
        }
    }
}

impl Validate for BridgeConfig {
    fn validate(&self) -> Result<(), Invalid> {
        self.bus.validate()?;
        let b = &self.bridge;
        if !kestrel_types::valid_vehicle_name(&b.vehicle) {
            return Err(Invalid::new(
                "bridge.vehicle",
                format!("`{}` must be 1 to 48 letters, digits, `_` or `-`", b.vehicle),
            ));
        }
        for (i, entry) in b.topics.iter().enumerate() {
            entry.validate().map_err(|e| e.within(&format!("bridge.topic[{i}]")))?;
            if b.topics[..i].iter().any(|earlier| earlier.name == entry.name) {
                return Err(Invalid::new(
                    format!("bridge.topic[{i}].name"),
                    format!("`{}` is listed twice; one entry per topic (direction `both` for both ways)", entry.name),
                ));
            }
        }
        check_endpoints("zenoh.listen", &self.zenoh.listen)?;
        check_endpoints("zenoh.connect", &self.zenoh.connect)?;
        Ok(())
    }
}

impl DaemonConfig for BridgeConfig {
    fn bus(&self) -> &BusConfig {
        &self.bus
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use kestrel_runtime::config;

    use super::*;

    fn load(text: &str) -> Result<BridgeConfig, config::ConfigError> {
        config::parse(text, Path::new("bridge.toml"))
    }

    #[test]
    fn the_shipped_file_is_the_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../config/bridge.toml");
        let text = std::fs::read_to_string(&path).expect("config/bridge.toml");
        let c: BridgeConfig = config::parse(&text, &path).expect("parses");
        let d = BridgeConfig::default();
        assert_eq!(c.bus, d.bus);
        assert_eq!(c.bridge, d.bridge);
        assert_eq!(c.zenoh, d.zenoh);
    }

    #[test]
    fn an_unknown_topic_is_refused_naming_its_key() {
        let e = load("[[bridge.topic]]\nname = \"pose/lve\"\ndirection = \"out\"\npolicy = \"latest\"\n")
            .expect_err("unknown topic")
            .to_string();
        assert!(e.contains("bridge.topic[0].name") && e.contains("pose/lve"), "{e}");
    }

    #[test]
    fn keys_that_do_not_apply_are_refused() {
        let e = load("[[bridge.topic]]\nname = \"points\"\ndirection = \"out\"\npolicy = \"reliable\"\nrate_hz = 5\n")
            .expect_err("rate on reliable")
            .to_string();
        assert!(e.contains("bridge.topic[0].rate_hz"), "{e}");
        let e =
            load("[[bridge.topic]]\nname = \"points\"\ndirection = \"out\"\npolicy = \"reliable\"\nfrom = \"v2\"\n")
                .expect_err("from on out")
                .to_string();
        assert!(e.contains("bridge.topic[0].from"), "{e}");
        let e = load("[[bridge.topic]]\nname = \"points\"\ndirection = \"sideways\"\npolicy = \"reliable\"\n")
            .expect_err("bad direction")
            .to_string();
        assert!(e.contains("sideways"), "{e}");
        let e = load("[bridge]\nvehicle = \"a/b\"\n").expect_err("bad vehicle").to_string();
        assert!(e.contains("bridge.vehicle"), "{e}");
        let e = load("[zenoh]\nlisten = [\"7447\"]\n").expect_err("bad endpoint").to_string();
        assert!(e.contains("zenoh.listen[0]"), "{e}");
        let twice = "[[bridge.topic]]\nname = \"motion\"\ndirection = \"out\"\npolicy = \"reliable\"\n";
        let e = load(&format!("{twice}{twice}")).expect_err("twice").to_string();
        assert!(e.contains("bridge.topic[1].name"), "{e}");
    }

    #[test]
    fn routes_take_the_rate_and_the_source_vehicle() {
        let c = load(
            "[[bridge.topic]]\nname = \"pose/live\"\ndirection = \"both\"\npolicy = \"latest\"\nrate_hz = 20\nfrom = \"*\"\n\
             [[bridge.topic]]\nname = \"points\"\ndirection = \"in\"\npolicy = \"reliable\"\nfrom = \"v2\"\n",
        )
        .expect("valid");
        let r = c.routes();
        assert_eq!((r[0].topic, r[0].min_interval_ns, r[0].from.as_deref()), (Topic::PoseLive, 50_000_000, None));
        assert_eq!((r[1].topic, r[1].min_interval_ns, r[1].from.as_deref()), (Topic::Points, 0, Some("v2")));
    }
}
