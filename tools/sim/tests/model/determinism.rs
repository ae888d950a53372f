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

/// The byte ranges that depend on the wall clock: the value of the recorder's
/// `started_utc` metadata (the time the file was started, which the recorder writes into
/// every file) and the data section's CRC in the DataEnd record, which covers it.
fn wall_clock_bytes(bytes: &[u8]) -> Option<[std::ops::Range<usize>; 2]> {
    let key = b"started_utc";
    let at = bytes.windows(key.len()).position(|w| w == key)? + key.len();
    let len = u32::from_le_bytes(bytes.get(at..at + 4)?.try_into().ok()?) as usize;
    // Footer: opcode 0x02, u64 length 20, summary_start u64, summary_offset_start u64, crc
    // u32; then the 8-byte magic. DataEnd (opcode 0x0F, u64 length 4, crc u32) precedes the
    // summary.
    let footer = bytes.len().checked_sub(8 + 29)?;
    (bytes[footer] == 0x02).then_some(())?;
    let summary_start = u64::from_le_bytes(bytes.get(footer + 9..footer + 17)?.try_into().ok()?) as usize;
    let data_end = summary_start.checked_sub(13)?;
    (bytes.get(data_end) == Some(&0x0F)).then_some(())?;
    Some([at + 4..at + 4 + len, data_end + 9..data_end + 13])
}

#[test]
fn the_same_seed_gives_the_same_bytes() {
    let (a, b, c) = (scratch("a"), scratch("b"), scratch("c"));
    run(&a, 7);
    run(&b, 7);
    run(&c, 8);
    for f in ["truth_trajectory.csv", "truth_cloud.ply", "truth_calibration.toml"] {
        assert_eq!(std::fs::read(a.join(f)).expect("a"), std::fs::read(b.join(f)).expect("b"), "{f}");
        assert_eq!(std::fs::read(a.join(f)).expect("a"), std::fs::read(c.join(f)).expect("c"), "{f} does not depend on the seed");
    }
    let (mut ra, mut rb) = (std::fs::read(a.join("recording.mcap")).expect("a"), std::fs::read(b.join("recording.mcap")).expect("b"));
    let rc = std::fs::read(c.join("recording.mcap")).expect("c");
    // Everything but the wall-clock start time: mask it when both have the same length (the
    // recorder prints nanoseconds with 0, 3, 6 or 9 digits); otherwise compare the messages.
    match (wall_clock_bytes(&ra), wall_clock_bytes(&rb)) {
        (Some(x), Some(y)) if x == y && ra.len() == rb.len() => {
            for range in x {
                ra[range.clone()].fill(0);
                rb[range].fill(0);
            }
            assert!(ra == rb, "recordings differ beyond the wall-clock start time");
        }
        _ => {
            let messages = |p: &Path| -> Vec<(String, u64, Vec<u8>)> {
                let rec = kestrel_recorder::Recording::open(p).expect("open");
                rec.raw_messages()
                    .expect("messages")
                    .map(|m| m.expect("message"))
                    .map(|m| (m.channel.topic.clone(), m.log_time_ns, m.data))
                    .collect()
            };
            assert!(messages(&a.join("recording.mcap")) == messages(&b.join("recording.mcap")));
        }
    }
    assert!(ra.len() > 1_000_000);
    assert_ne!(rc.len(), 0);
    assert!(rc != rb, "another seed, other noise");
    for d in [a, b, c] {
        let _ = std::fs::remove_dir_all(d);
    }
}
