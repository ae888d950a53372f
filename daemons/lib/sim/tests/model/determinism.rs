//! Same scenario, seed and device: the same bytes.

use std::path::{Path, PathBuf};

use kestrel_sim::output;
use kestrel_sim::{Scenario, ScenarioName, SimConfig, Simulation};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("kestrel-sim-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

fn run(dir: &Path, seed: u64) {
    let sim = Simulation::new(Scenario::new(ScenarioName::Loop), SimConfig { seed, ..SimConfig::default() });
    output::write_recording(&sim, &dir.join("recording.mcap")).expect("recording");
    output::write_truth_trajectory(&sim, &dir.join("truth_trajectory.csv")).expect("trajectory");
    output::write_truth_cloud(&sim, 0.1, &dir.join("truth_cloud.ply")).expect("cloud");
    output::write_truth_calibration(&sim, &dir.join("truth_calibration.toml")).expect("calibration");
}

#[test]
fn the_same_seed_gives_the_same_bytes() {
    let (a, b, c) = (scratch("a"), scratch("b"), scratch("c"));
    run(&a, 7);
    run(&b, 7);
    run(&c, 8);
    for f in ["truth_trajectory.csv", "truth_cloud.ply", "truth_calibration.toml"] {
        assert_eq!(std::fs::read(a.join(f)).expect("a"), std::fs::read(b.join(f)).expect("b"), "{f}");
        assert_eq!(
            std::fs::read(a.join(f)).expect("a"),
            std::fs::read(c.join(f)).expect("c"),
            "{f} does not depend on the seed"
        );
    }
    let (ra, rb) =
        (std::fs::read(a.join("recording.mcap")).expect("a"), std::fs::read(b.join("recording.mcap")).expect("b"));
    let rc = std::fs::read(c.join("recording.mcap")).expect("c");
    // The simulator writes no wall-clock time into its recordings: byte for byte the same.
    assert!(ra == rb, "recordings of the same seed differ");
    assert!(ra.len() > 1_000_000);
    assert_ne!(rc.len(), 0);
    assert!(rc != rb, "another seed, other noise");
    for d in [a, b, c] {
        let _ = std::fs::remove_dir_all(d);
    }
}
