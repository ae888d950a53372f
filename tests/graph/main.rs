//! The crate graph runs one way, checked over `cargo metadata`:
//! - the pure libraries (payload types, configuration, the method, the drivers' parsers, the
//!   simulator, the recording format, clouds, the evaluation, the ROS bag reader) never reach the transport
//!   (iceoryx2 in full), signal handling or argument parsing: they run offline, in tests and
//!   in other people's programs without shared memory;
//! - nothing under `daemons/` depends on a crate under `tools/`, in any kind of dependency:
//!   what runs on the vehicle never links the command line's plotting, KD-trees or simulator
//!   front-ends.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use serde_json::Value;

/// Crates that must stay free of the transport and of process plumbing.
const PURE: [&str; 9] = [
    "kestrel-types",
    "kestrel-config",
    "kestrel-method",
    "kestrel-drivers",
    "kestrel-sim",
    "kestrel-recording",
    "kestrel-cloud",
    "kestrel-eval",
    "kestrel-bags",
];

/// What a pure library must not reach: iceoryx2 itself (its `-bb-` trait and derive crates
/// are allowed: the payloads implement `ZeroCopySend` without the transport), signals, clap.
const FORBIDDEN_IN_PURE: [&str; 3] = ["iceoryx2", "signal-hook", "clap"];

struct Graph {
    root: PathBuf,
    /// Package id → (name, manifest directory).
    packages: BTreeMap<String, (String, PathBuf)>,
    /// Package id → ids of its normal (non-dev, non-build) dependencies.
    normal: BTreeMap<String, Vec<String>>,
    /// Package id → ids of all its dependencies, of every kind.
    any: BTreeMap<String, Vec<String>>,
}

/// The host's target triple: the graph is the one built here (other platforms' crates are
/// not downloaded, and kestrel runs on Linux only).
fn host() -> String {
    let out = Command::new("rustc").arg("-vV").output().expect("rustc -vV runs");
    let text = String::from_utf8(out.stdout).expect("rustc prints UTF-8");
    text.lines().find_map(|l| l.strip_prefix("host: ")).expect("rustc -vV names the host").to_string()
}

fn graph() -> &'static Graph {
    static GRAPH: OnceLock<Graph> = OnceLock::new();
    GRAPH.get_or_init(read_graph)
}

fn read_graph() -> Graph {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ has a parent").to_path_buf();
    let out = Command::new(env!("CARGO"))
        .args(["metadata", "--format-version", "1", "--offline", "--filter-platform"])
        .arg(host())
        .arg("--manifest-path")
        .arg(root.join("Cargo.toml"))
        .output()
        .expect("cargo metadata runs");
    assert!(out.status.success(), "cargo metadata: {}", String::from_utf8_lossy(&out.stderr));
    let meta: Value = serde_json::from_slice(&out.stdout).expect("cargo metadata prints JSON");
    let mut packages = BTreeMap::new();
    for p in meta["packages"].as_array().expect("packages") {
        let manifest = PathBuf::from(p["manifest_path"].as_str().expect("manifest_path"));
        let dir = manifest.parent().expect("a manifest has a directory").to_path_buf();
        packages
            .insert(p["id"].as_str().expect("id").to_string(), (p["name"].as_str().expect("name").to_string(), dir));
    }
    let mut normal = BTreeMap::new();
    let mut any = BTreeMap::new();
    for node in meta["resolve"]["nodes"].as_array().expect("resolve.nodes") {
        let id = node["id"].as_str().expect("id").to_string();
        let mut n = Vec::new();
        let mut a = Vec::new();
        for dep in node["deps"].as_array().expect("deps") {
            let dep_id = dep["pkg"].as_str().expect("pkg").to_string();
            let kinds = dep["dep_kinds"].as_array().expect("dep_kinds");
            if kinds.iter().any(|k| k["kind"].is_null()) {
                n.push(dep_id.clone());
            }
            a.push(dep_id);
        }
        normal.insert(id.clone(), n);
        any.insert(id, a);
    }
    Graph { root, packages, normal, any }
}

impl Graph {
    fn id_of(&self, name: &str) -> &str {
        let ids: Vec<&String> = self.packages.iter().filter(|(_, (n, _))| n == name).map(|(id, _)| id).collect();
        assert_eq!(ids.len(), 1, "{name} is one package of the workspace");
        ids[0]
    }

    fn name(&self, id: &str) -> &str {
        &self.packages[id].0
    }

    fn is_member_under(&self, id: &str, dir: &str) -> bool {
        self.packages[id].1.starts_with(self.root.join(dir))
    }

    /// A path of normal dependencies from `from` to a package named `to`, if there is one.
    fn path_to(&self, from: &str, to: &str) -> Option<Vec<String>> {
        let mut seen = BTreeSet::new();
        let mut stack = vec![vec![from.to_string()]];
        while let Some(path) = stack.pop() {
            let last = path.last().expect("never empty").clone();
            if self.name(&last) == to {
                return Some(path.iter().map(|id| self.name(id).to_string()).collect());
            }
            if !seen.insert(last.clone()) {
                continue;
            }
            for dep in &self.normal[&last] {
                let mut next = path.clone();
                next.push(dep.clone());
                stack.push(next);
            }
        }
        None
    }
}

#[test]
fn pure_libraries_never_reach_the_transport() {
    let g = graph();
    let mut reached = Vec::new();
    for lib in PURE {
        for bad in FORBIDDEN_IN_PURE {
            if let Some(path) = g.path_to(g.id_of(lib), bad) {
                reached.push(path.join(" → "));
            }
        }
    }
    assert!(reached.is_empty(), "pure libraries reach what they must not:\n{}", reached.join("\n"));
}

#[test]
fn nothing_under_daemons_depends_on_tools() {
    let g = graph();
    let mut wrong = Vec::new();
    let mut daemons = 0;
    for id in g.packages.keys().filter(|id| g.is_member_under(id, "daemons")) {
        daemons += 1;
        for dep in &g.any[id] {
            if g.is_member_under(dep, "tools") {
                wrong.push(format!("{} → {}", g.name(id), g.name(dep)));
            }
        }
    }
    // The check means nothing if the layout moved and it looks at no crate.
    assert!(daemons >= 10, "only {daemons} crates found under daemons/");
    assert!(wrong.is_empty(), "crates under daemons/ depend on tools/:\n{}", wrong.join("\n"));
}

#[test]
fn every_pure_library_is_a_workspace_crate_under_the_right_folder() {
    let g = graph();
    for lib in PURE {
        let id = g.id_of(lib);
        assert!(
            g.is_member_under(id, "daemons/lib")
                || g.is_member_under(id, "tools/lib")
                || g.is_member_under(id, "shared_types"),
            "{lib} is a library and lives under daemons/lib, tools/lib or shared_types"
        );
    }
}
