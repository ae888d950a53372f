//! What kestrel-mavlink knows of the estimator, pose by pose: the newest pose, its angular
//! rate, how long the dead reckoning has run, and the `reset_counter`. Allocation-free per
//! pose (the rate ring is allocated once).

use kestrel_types::{MotionEvent, MotionEventKind, MotionState, Pose};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use crate::frames::{Frames, VehiclePose, body_rate};
use crate::uncertainty::{Model, Variances};

/// Poses the rate ring holds: 1 s at 1 kHz.
const RING: usize = 1024;

/// Why a pose was not taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Refused {
    /// A position, velocity or quaternion element is NaN or infinite.
    #[error("pose {seq}: a value is not finite")]
    NotFinite {
        /// The pose's `seq`.
        seq: u64,
    },
    /// The quaternion is not of unit length.
    #[error("pose {seq}: the orientation is not a unit quaternion")]
    NotARotation {
        /// The pose's `seq`.
        seq: u64,
    },
    /// `motion_state` has a value this version does not know.
    #[error("pose {seq}: unknown motion state {state}")]
    UnknownState {
        /// The pose's `seq`.
        seq: u64,
        /// The raw value.
        state: u32,
    },
}

/// One pose as the autopilot is to get it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The IMU sample's time, companion `CLOCK_MONOTONIC` ns.
    pub stamp_ns: u64,
    /// The vehicle's pose in MAVLink's frames.
    pub vehicle: VehiclePose,
    /// Its uncertainty.
    pub variances: Variances,
    /// −1 failed (initialising, diverged), 1–100 from the uncertainty.
    pub quality: i8,
    /// Incremented at each jump of the pose (a correction, an estimator restart).
    pub reset_counter: u8,
    /// Whether the pose can be used at all (not initialising, not diverged).
    pub usable: bool,
}

/// The per-pose state.
#[derive(Debug)]
pub struct Tracker {
    frames: Frames,
    model: Model,
    max_speed_m_s: f64,
    window_ns: u64,
    ring: Box<[(u64, UnitQuaternion<f64>)]>,
    head: usize,
    len: usize,
    newest: Option<(Pose, UnitQuaternion<f64>)>,
    moving_since_ns: Option<u64>,
    epoch: Option<u32>,
    reset_counter: u8,
}

fn finite(p: &Pose) -> bool {
    p.world_from_body.iter().chain(&p.position_m).chain(&p.velocity_m_s).all(|v| v.is_finite())
}

impl Tracker {
    /// A tracker converting with `frames`, uncertain by `model`.
    pub fn new(frames: Frames, model: Model, max_speed_m_s: f64, rate_window_ms: f64) -> Self {
        Self {
            frames,
            model,
            max_speed_m_s,
            window_ns: (rate_window_ms * 1e6) as u64,
            ring: vec![(0, UnitQuaternion::identity()); RING].into_boxed_slice(),
            head: 0,
            len: 0,
            newest: None,
            moving_since_ns: None,
            epoch: None,
            reset_counter: 0,
        }
    }

    /// Takes a `pose/live` sample; a refused one changes nothing.
    pub fn push(&mut self, pose: &Pose) -> Result<(), Refused> {
        let seq = pose.seq;
        if !finite(pose) {
            return Err(Refused::NotFinite { seq });
        }
        let Some(state) = pose.state() else {
            return Err(Refused::UnknownState { seq, state: pose.motion_state });
        };
        let [w, x, y, z] = pose.world_from_body;
        let q = Quaternion::new(w, x, y, z);
        if (q.norm() - 1.0).abs() > 1e-3 {
            return Err(Refused::NotARotation { seq });
        }
        let q = UnitQuaternion::from_quaternion(q);
        // A new estimator (restarted: its seq or its stamps start again) jumps too.
        let restarted = self.newest.as_ref().is_some_and(|(p, _)| pose.seq < p.seq || pose.stamp_ns < p.stamp_ns);
        if restarted {
            self.len = 0;
            self.moving_since_ns = None;
        }
        if self.epoch.is_some_and(|e| e != pose.correction_epoch) || restarted {
            self.reset_counter = self.reset_counter.wrapping_add(1);
        }
        self.epoch = Some(pose.correction_epoch);
        match state {
            // Degraded: moving after a gap in the IMU's data (or a restarted estimator's
            // silence), dead-reckoned like any motion.
            MotionState::Moving | MotionState::Degraded => {
                self.moving_since_ns.get_or_insert(pose.stamp_ns);
            }
            MotionState::Standstill | MotionState::Initialising => self.moving_since_ns = None,
        }
        self.head = (self.head + 1) % RING;
        self.ring[self.head] = (pose.stamp_ns, q);
        self.len = (self.len + 1).min(RING);
        self.newest = Some((*pose, q));
        Ok(())
    }

    /// Takes a `motion` event: the IMU dates the start of a motion before the live pose
    /// says it moves.
    pub fn motion(&mut self, event: &MotionEvent) {
        if event.event_kind() == Some(MotionEventKind::StandstillEnded)
            && self.newest.as_ref().is_none_or(|(p, _)| p.state() != Some(MotionState::Standstill))
        {
            let t = event.event_time_ns;
            self.moving_since_ns = Some(self.moving_since_ns.map_or(t, |m| m.min(t)));
        }
    }

    /// The angular rate of the newest pose, in the IMU frame: the rotation since the oldest
    /// pose within the window.
    fn imu_rate(&self) -> Vector3<f64> {
        if self.len < 2 {
            return Vector3::zeros();
        }
        let (t_new, q_new) = self.ring[self.head];
        let mut from = (self.head + RING - 1) % RING;
        for back in 1..self.len {
            let i = (self.head + RING - back) % RING;
            if t_new.saturating_sub(self.ring[i].0) > self.window_ns {
                break;
            }
            from = i;
        }
        let (t_old, q_old) = self.ring[from];
        body_rate(&q_old, &q_new, t_new.saturating_sub(t_old) as f64 * 1e-9)
    }

    /// The newest pose for the autopilot, once there is one.
    pub fn estimate(&self) -> Option<Estimate> {
        let (pose, q) = self.newest.as_ref()?;
        let vehicle = self.frames.to_vehicle(
            q,
            &Vector3::from(pose.position_m),
            &Vector3::from(pose.velocity_m_s),
            &self.imu_rate(),
        );
        let dead_reckoning_s = self.moving_since_ns.map_or(0.0, |t| pose.stamp_ns.saturating_sub(t) as f64 * 1e-9);
        let variances = self.model.at(dead_reckoning_s);
        let initialising = pose.state() == Some(MotionState::Initialising);
        let too_fast = Vector3::from(pose.velocity_m_s).norm() > self.max_speed_m_s;
        // After a gap the motion in it is unknown, whatever the model says: usable, but the
        // lowest quality, until the next standstill.
        let degraded = pose.state() == Some(MotionState::Degraded);
        let quality = if initialising || too_fast {
            -1
        } else if degraded {
            self.model.quality(&variances).min(1)
        } else {
            self.model.quality(&variances)
        };
        Some(Estimate {
            stamp_ns: pose.stamp_ns,
            vehicle,
            variances,
            quality,
            reset_counter: self.reset_counter,
            usable: quality >= 0,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{NoiseConfig, UncertaintyConfig};
    use crate::frames::WorldFrame;
    use crate::uncertainty::Figures;

    fn tracker() -> Tracker {
        let frames = Frames::new(WorldFrame::Nwu, [0.0, 1.0, 0.0, 0.0], [0.0; 3]).expect("frames");
        let model = Model::new(Figures::new(&NoiseConfig::default(), None), &UncertaintyConfig::default());
        Tracker::new(frames, model, 30.0, 20.0)
    }

    fn pose(seq: u64, t_ms: u64, state: MotionState, epoch: u32) -> Pose {
        Pose {
            stamp_ns: t_ms * 1_000_000,
            seq,
            imu_seq: seq,
            world_from_body: [1.0, 0.0, 0.0, 0.0],
            position_m: [0.0; 3],
            velocity_m_s: [0.0; 3],
            source_stamp_ns: 0,
            motion_state: state as u32,
            correction_epoch: epoch,
        }
    }

    #[test]
    fn bad_poses_are_refused_and_change_nothing() {
        let mut t = tracker();
        let mut p = pose(1, 1, MotionState::Moving, 0);
        p.position_m[1] = f64::NAN;
        assert_eq!(t.push(&p), Err(Refused::NotFinite { seq: 1 }));
        let mut p = pose(2, 2, MotionState::Moving, 0);
        p.world_from_body = [2.0, 0.0, 0.0, 0.0];
        assert_eq!(t.push(&p), Err(Refused::NotARotation { seq: 2 }));
        let mut p = pose(3, 3, MotionState::Moving, 0);
        p.motion_state = 9;
        assert_eq!(t.push(&p), Err(Refused::UnknownState { seq: 3, state: 9 }));
        assert!(t.estimate().is_none());
    }

    #[test]
    fn the_reset_counter_counts_corrections_and_restarts() {
        let mut t = tracker();
        t.push(&pose(1, 1, MotionState::Moving, 0)).expect("pose");
        assert_eq!(t.estimate().map(|e| e.reset_counter), Some(0));
        t.push(&pose(2, 2, MotionState::Standstill, 1)).expect("pose");
        t.push(&pose(3, 3, MotionState::Standstill, 1)).expect("pose");
        assert_eq!(t.estimate().map(|e| e.reset_counter), Some(1));
        // The estimator restarted: seq and epoch from the start.
        t.push(&pose(0, 4, MotionState::Initialising, 0)).expect("pose");
        let e = t.estimate().expect("estimate");
        assert_eq!((e.reset_counter, e.quality, e.usable), (2, -1, false));
    }

    #[test]
    fn a_degraded_pose_is_sent_at_the_lowest_quality_until_the_next_standstill() {
        let mut t = tracker();
        t.push(&pose(1, 0, MotionState::Moving, 1)).expect("pose");
        assert!(t.estimate().expect("estimate").quality > 1);
        t.push(&pose(2, 600, MotionState::Degraded, 1)).expect("pose");
        let e = t.estimate().expect("estimate");
        assert_eq!((e.quality, e.usable), (1, true));
        t.push(&pose(3, 900, MotionState::Standstill, 2)).expect("pose");
        assert_eq!(t.estimate().expect("estimate").quality, 100);
    }

    #[test]
    fn uncertainty_grows_while_moving_and_falls_back_at_a_standstill() {
        let mut t = tracker();
        t.push(&pose(1, 0, MotionState::Standstill, 1)).expect("pose");
        let still = t.estimate().expect("estimate");
        t.push(&pose(2, 1000, MotionState::Moving, 1)).expect("pose");
        t.push(&pose(3, 6000, MotionState::Moving, 1)).expect("pose");
        let moving = t.estimate().expect("estimate");
        assert!(moving.variances.position_m2[0] > 2.0 * still.variances.position_m2[0]);
        assert!(moving.quality < still.quality && moving.usable);
        // The IMU dated the start earlier than the live pose said: more uncertain still.
        let mut ended = MotionEvent {
            stamp_ns: 0,
            seq: 0,
            event_time_ns: 0,
            phase_start_ns: 0,
            velocity_removed_m_s: [0.0; 3],
            kind: MotionEventKind::StandstillEnded as u32,
            source: 0,
            correction_epoch: 1,
            phase_samples: 0,
            reserved: 0,
        };
        ended.event_time_ns = 500_000_000;
        t.motion(&ended);
        assert!(t.estimate().expect("estimate").variances.position_m2[0] > moving.variances.position_m2[0]);
        t.push(&pose(4, 7000, MotionState::Standstill, 2)).expect("pose");
        assert_eq!(t.estimate().expect("estimate").variances, still.variances);
    }

    #[test]
    fn the_rate_is_the_turn_over_the_window() {
        let mut t = tracker();
        // Yawing left at 0.5 rad/s, a pose every 4 ms.
        for i in 0..50u64 {
            let mut p = pose(i, 4 * i, MotionState::Moving, 0);
            let q = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.5 * 0.004 * i as f64);
            p.world_from_body = [q.w, q.i, q.j, q.k];
            t.push(&p).expect("pose");
        }
        let e = t.estimate().expect("estimate");
        // A left turn of an upright IMU is a negative yaw rate in FRD.
        assert!((e.vehicle.rate_vehicle_rad_s - Vector3::new(0.0, 0.0, -0.5)).norm() < 1e-9);
    }

    #[test]
    fn a_pose_faster_than_the_limit_is_failed() {
        let mut t = tracker();
        let mut p = pose(1, 1, MotionState::Moving, 1);
        p.velocity_m_s = [40.0, 0.0, 0.0];
        t.push(&p).expect("pose");
        assert_eq!(t.estimate().map(|e| (e.quality, e.usable)), Some((-1, false)));
    }
}
