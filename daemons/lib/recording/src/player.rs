//! Playing one topic of a recording in real time, as a live sensor would deliver it: the
//! acquisition daemons' `replay` source. Each sample is handed out when its log time has
//! come, relative to the recording's first message, scaled by a rate; the payloads are the
//! recorded ones, bit-exact (stamps included).
//!
//! Two daemons playing the same file (IMU and LiDAR) keep the recorded relative timing of
//! their own topic; the estimator orders scans and IMU samples by their stamps, so a small
//! offset between the daemons' starts does not change what it computes.

use std::path::{Path, PathBuf};

use kestrel_types::{Topic, clock};

use crate::reader::{Messages, ReadError, Recording};
use kestrel_types::Sample;

/// One topic of a recording, played at its recorded pace.
pub struct Player {
    path: PathBuf,
    topic: Topic,
    rate: f64,
    messages: Messages,
    first_log_ns: Option<u64>,
    wall_start_ns: u64,
    pending: Option<(u64, Sample)>,
    played: u64,
    finished: bool,
}

/// What [`Player::poll`] says about the next sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Next {
    /// The next sample is due at this `CLOCK_MONOTONIC` time, ns.
    At(u64),
    /// The recording is over.
    Finished,
}

impl Player {
    /// Plays `topic` of `path` at `rate` × the recorded speed, once (again from the start
    /// it would repeat the recorded stamps, which the estimator refuses as time going back).
    pub fn open(path: &Path, topic: Topic, rate: f64) -> Result<Self, ReadError> {
        let messages = Recording::open(path)?.messages()?;
        Ok(Self {
            path: path.to_path_buf(),
            topic,
            rate,
            messages,
            first_log_ns: None,
            wall_start_ns: clock::monotonic_ns(),
            pending: None,
            played: 0,
            finished: false,
        })
    }

    /// Samples handed out so far.
    pub fn played(&self) -> u64 {
        self.played
    }

    fn due_ns(&self, log_ns: u64) -> u64 {
        let first = self.first_log_ns.unwrap_or(log_ns);
        self.wall_start_ns + ((log_ns.saturating_sub(first)) as f64 / self.rate) as u64
    }

    /// Hands every sample of the topic that is due by now to `out`. A read error (a file
    /// cut short by a crash) ends the playback like the end of the file does.
    pub fn poll(&mut self, out: &mut dyn FnMut(&Sample)) -> Result<Next, ReadError> {
        let now = clock::monotonic_ns();
        loop {
            if self.finished {
                return Ok(Next::Finished);
            }
            if let Some((log_ns, sample)) = &self.pending {
                let due = self.due_ns(*log_ns);
                if due > now {
                    return Ok(Next::At(due));
                }
                out(sample);
                self.played += 1;
                self.pending = None;
            }
            match self.messages.next() {
                Some(Ok(m)) if m.topic == self.topic => {
                    self.first_log_ns.get_or_insert(m.log_time_ns);
                    self.pending = Some((m.log_time_ns, m.sample));
                }
                Some(Ok(m)) => {
                    // Other topics set the common time origin too, so the IMU and LiDAR
                    // daemons start their clocks at the same recorded instant.
                    self.first_log_ns.get_or_insert(m.log_time_ns);
                }
                Some(Err(e)) if self.played == 0 => return Err(e),
                Some(Err(e)) => {
                    tracing::warn!(file = %self.path.display(), error = %e, "recording ends early; stopping there");
                    self.finished = true;
                }
                None => self.finished = true,
            }
        }
    }
}

/// The `[replay]` section of the acquisition daemons.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReplayConfig {
    /// The recording (MCAP with lossless kestrel channels) to play.
    pub file: PathBuf,
    /// Speed relative to the recorded timing.
    pub rate: f64,
}

impl Default for ReplayConfig {
    fn default() -> Self {
        Self { file: PathBuf::new(), rate: 1.0 }
    }
}
