//! What kestrel's acquisition daemons share, so that `kestrel-imu` and `kestrel-lidar` differ
//! only in their sensors:
//! - [`Source`]: anything that yields samples of one kind (`ImuSample`, `LidarScan`), from a
//!   serial or USB device, the live simulator, or a recording; it never fails, it reports;
//! - [`acquire`]: the loop that publishes what a source yields with per-publisher `seq`
//!   (lossy: a stuck consumer never stalls acquisition), a `Health` about once a second, the
//!   systemd watchdog, until SIGINT/SIGTERM;
//! - [`sim::SimSource`] and [`replay::ReplaySource`]: the two sources that are not devices.
//!
//! Not for: parsing or device links (`kestrel-drivers`), the daemons' configuration.

mod acquire;
pub mod replay;
pub mod sim;
mod source;

pub use acquire::{Acquired, acquire};
pub use source::{Source, SourceStatus};

use kestrel_runtime::config::{Invalid, check_range};

/// Checks the `[sim]` and `[replay]` sections both daemons have; `replay_selected` when
/// `source = "replay"` (which needs a file).
pub fn validate_sources(sim: &sim::LiveSimConfig, replay: &replay::ReplayConfig, replay_selected: bool) -> Result<(), Invalid> {
    if sim.scenario.parse::<kestrel_sim::ScenarioName>().is_err() {
        return Err(Invalid::new("sim.scenario", format!("unknown scenario `{}` (loop, corridor, static-poses)", sim.scenario)));
    }
    check_range("replay.rate", replay.rate, 0.01, 1000.0)?;
    if replay_selected && replay.file.as_os_str().is_empty() {
        return Err(Invalid::new("replay.file", "is needed with source = \"replay\""));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn source_sections_name_their_bad_keys() {
        let sim = sim::LiveSimConfig::default();
        let replay = replay::ReplayConfig::default();
        assert!(validate_sources(&sim, &replay, false).is_ok());
        let bad_sim = sim::LiveSimConfig { scenario: "maze".into(), ..sim.clone() };
        let e = validate_sources(&bad_sim, &replay, false).expect_err("scenario");
        assert!(e.key == "sim.scenario" && e.message.contains("maze"), "{e:?}");
        assert_eq!(validate_sources(&sim, &replay, true).expect_err("file").key, "replay.file");
        let fast = replay::ReplayConfig { rate: 0.0, ..replay };
        assert_eq!(validate_sources(&sim, &fast, false).expect_err("rate").key, "replay.rate");
    }
}
