//! Same scenario, seed and device: the same bytes.

use std::path::Path;

use kestrel_sim::output;
use kestrel_sim::{Scenario, ScenarioName, SimConfig, Simulation};

fn scratch() -> tempfile::TempDir {
    tempfile::tempdir().expect("scratch dir")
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
    let (a, b, c) = (scratch(), scratch(), scratch());
    let (a, b, c) = (a.path(), b.path(), c.path());
    run(a, 7);
    run(b, 7);
    run(c, 8);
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
}
