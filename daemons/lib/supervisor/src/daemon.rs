//! The daemons kestrel knows.

use std::fmt;
use std::str::FromStr;

use kestrel_acquisition::Acquired;
use kestrel_types::{ImuSample, LidarScan, RangeSample, Topic};

/// A kestrel daemon: the binary `kestrel-<name>`, reading `<name>.toml`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Daemon {
    /// `kestrel-viewer`: serves the pipeline to Foxglove and Lichtblick (optional: started
    /// only when the run file names it).
    Viewer,
    /// `kestrel-bridge`: chosen topics to and from other machines over Zenoh (optional:
    /// started only when the run file names it).
    Bridge,
    /// `kestrel-recorder`: records every topic.
    Recorder,
    /// `kestrel-mapper`: the voxel map of the corrected points.
    Mapper,
    /// `kestrel-mavlink`: the live pose to the autopilot (started only when the run file
    /// lists it: it needs an autopilot's address).
    Mavlink,
    /// `kestrel-estimator`: live and corrected poses, motion events, world points.
    Estimator,
    /// `kestrel-lidar`: LiDAR acquisition.
    Lidar,
    /// `kestrel-range`: a downward rangefinder's acquisition (optional: started only when
    /// the run file lists it, for a vehicle that carries one).
    Range,
    /// `kestrel-imu`: IMU acquisition.
    Imu,
}

impl Daemon {
    /// Every daemon, in start order: consumers before producers, so that nothing published
    /// is missed. They stop in the reverse order.
    pub const ALL: [Daemon; 9] = [
        Daemon::Viewer,
        Daemon::Bridge,
        Daemon::Recorder,
        Daemon::Mapper,
        Daemon::Mavlink,
        Daemon::Estimator,
        Daemon::Lidar,
        Daemon::Range,
        Daemon::Imu,
    ];

    /// The daemons a run file without `daemons` starts: all but the optional ones.
    pub const DEFAULT: [Daemon; 5] = [Daemon::Recorder, Daemon::Mapper, Daemon::Estimator, Daemon::Lidar, Daemon::Imu];

    /// Whether the run file's default leaves it out: it runs only when configured
    /// (kestrel-viewer; kestrel-bridge, which needs to know its peers and topics;
    /// kestrel-mavlink, which needs the autopilot's address; kestrel-range, which needs a
    /// rangefinder).
    pub const fn optional(self) -> bool {
        matches!(self, Daemon::Viewer | Daemon::Bridge | Daemon::Mavlink | Daemon::Range)
    }

    /// Its name in the run file, in log lines and in `<name>.toml`.
    pub const fn name(self) -> &'static str {
        match self {
            Daemon::Viewer => "viewer",
            Daemon::Bridge => "bridge",
            Daemon::Recorder => "recorder",
            Daemon::Mapper => "mapper",
            Daemon::Mavlink => "mavlink",
            Daemon::Estimator => "estimator",
            Daemon::Lidar => "lidar",
            Daemon::Range => "range",
            Daemon::Imu => "imu",
        }
    }

    /// Its binary's file name, `kestrel-<name>`.
    pub const fn binary(self) -> &'static str {
        match self {
            Daemon::Viewer => "kestrel-viewer",
            Daemon::Bridge => "kestrel-bridge",
            Daemon::Recorder => "kestrel-recorder",
            Daemon::Mapper => "kestrel-mapper",
            Daemon::Mavlink => "kestrel-mavlink",
            Daemon::Estimator => "kestrel-estimator",
            Daemon::Lidar => "kestrel-lidar",
            Daemon::Range => "kestrel-range",
            Daemon::Imu => "kestrel-imu",
        }
    }

    /// The topics it is the one publisher of: those it claims before it publishes, taken
    /// from the very constant its claim loop reads. The viewer and the recorder only
    /// subscribe.
    ///
    /// The acquisition daemons' topics come from `kestrel-acquisition`, whose loop does
    /// their claiming, rather than from `kestrel-imu` and `kestrel-lidar`, which only name
    /// the sample kind: it is the lowest crate that knows them, and either way this links
    /// the drivers, which every workspace build compiles for the daemons anyway (the
    /// linker keeps only the constants).
    pub fn outputs(self) -> &'static [Topic] {
        match self {
            Daemon::Viewer | Daemon::Recorder => &[],
            Daemon::Mapper => kestrel_mapper::daemon::CLAIMS,
            Daemon::Mavlink => kestrel_mavlink::CLAIMS,
            Daemon::Bridge => kestrel_bridge::CLAIMS,
            Daemon::Estimator => kestrel_estimator::CLAIMS,
            Daemon::Lidar => <LidarScan as Acquired>::CLAIMS,
            Daemon::Range => <RangeSample as Acquired>::CLAIMS,
            Daemon::Imu => <ImuSample as Acquired>::CLAIMS,
        }
    }
}

impl fmt::Display for Daemon {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A name that is not one of [`Daemon::ALL`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{0}` is not a kestrel daemon ({names})", names = Daemon::ALL.map(Daemon::name).join(", "))]
pub struct UnknownDaemon(pub String);

impl FromStr for Daemon {
    type Err = UnknownDaemon;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Daemon::ALL.into_iter().find(|d| d.name() == s).ok_or_else(|| UnknownDaemon(s.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_name_parses_back_to_its_daemon_and_names_its_binary() {
        for d in Daemon::ALL {
            assert_eq!(d.name().parse(), Ok(d));
            assert_eq!(d.binary(), format!("kestrel-{}", d.name()));
        }
        let e = "gps".parse::<Daemon>().expect_err("unknown").to_string();
        assert_eq!(
            e,
            "`gps` is not a kestrel daemon (viewer, bridge, recorder, mapper, mavlink, estimator, lidar, range, imu)"
        );
    }

    #[test]
    fn no_topic_has_two_daemons_claiming_it() {
        for topic in Topic::ALL {
            let claimants: Vec<Daemon> = Daemon::ALL.into_iter().filter(|d| d.outputs().contains(&topic)).collect();
            assert!(claimants.len() <= 1, "{topic} is claimed by {claimants:?}");
        }
    }
}
