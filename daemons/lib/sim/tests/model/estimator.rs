//! The estimator against the simulator's truth. With an ideal IMU everything the estimator
//! gets wrong is the method's own doing, not the sensor's, so the bounds here are tight: a
//! tilt of a tenth of a degree and an end drift of a few centimetres, where the LiDAR
//! detector's late motion onset alone once cost 4° and metres (standstill.timing and
//! filter.refilter_transitions in kestrel-method).

use std::convert::Infallible;

use kestrel_method::estimator::{Correction, DEFAULT_SCAN_QUEUE, Input};
use kestrel_method::{Calibration, Estimator, EstimatorConfig, EstimatorSink, PushError};
use kestrel_sim::imu::{ImuDevice, ImuParams};
use kestrel_sim::{Motion, Scenario, ScenarioName, ScenarioOptions, SimConfig, SimEvent, Simulation};
use kestrel_types::{MotionEvent, MotionEventKind, Pose};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

#[derive(Default)]
struct Collect {
    events: Vec<MotionEvent>,
    corrected: Vec<Pose>,
}

impl EstimatorSink for Collect {
    type Error = std::convert::Infallible;
    fn motion(&mut self, e: &MotionEvent) -> Result<(), Self::Error> {
        self.events.push(*e);
        Ok(())
    }
    fn corrected(&mut self, p: &[Pose]) -> Result<(), Self::Error> {
        self.corrected.extend_from_slice(p);
        Ok(())
    }
}

fn orientation(p: &Pose) -> UnitQuaternion<f64> {
    let [w, x, y, z] = p.world_from_body;
    UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))
}

/// The angle between the estimated and the true vertical, in body axes.
fn tilt_deg(estimate: &UnitQuaternion<f64>, truth: &UnitQuaternion<f64>) -> f64 {
    (estimate.inverse() * Vector3::z()).angle(&(truth.inverse() * Vector3::z())).to_degrees()
}

struct Outcome {
    /// Largest tilt error of the corrected trajectory, °.
    max_tilt_deg: f64,
    /// Distance of the corrected end from the true end, m.
    end_drift_m: f64,
    /// RMS position error of the corrected trajectory, m.
    ate_m: f64,
    /// Distance of the raw (uncorrected) end from the true end, m.
    raw_end_drift_m: f64,
    /// How far the reported motion onsets lie from the true ones, s (largest).
    onset_error_s: f64,
}

/// Runs the estimator over `sim` as the live daemon would see it and compares with the
/// truth. Both start at the origin; the estimator's yaw is its own (no magnetometer), so
/// positions are compared after turning by the yaw difference of the first pose.
fn run(sim: &Simulation, calibration: &Calibration, config: EstimatorConfig) -> Outcome {
    let base = sim.config().base_stamp_ns;
    let motion: &Motion = &sim.scenario().motion;
    let estimator = Estimator::new(config, calibration).expect("valid configuration");
    // The input stage the estimator daemon drives, fed in the simulator's live order.
    let mut input = Input::new(estimator, DEFAULT_SCAN_QUEUE);
    let mut sink = Collect::default();
    let mut raw_end = Vector3::zeros();
    sim.run(|e| -> Result<(), PushError<Infallible>> {
        match e {
            SimEvent::Imu(s) => {
                input.push_imu(s, &mut sink)?;
                raw_end = Vector3::from(input.estimator().raw_pose().position_m);
            }
            SimEvent::Scan(s) => {
                let Ok(()) = input.push_scan(s, &mut sink);
            }
            SimEvent::Range(r) => input.push_range(r),
        }
        Ok(())
    })
    .expect("the simulator's samples are valid");
    let Ok(()) = input.finish(&mut sink);

    let t = |ns: u64| (ns - base) as f64 * 1e-9;
    let truth = |p: &Pose| motion.state(t(p.stamp_ns));
    let first = &sink.corrected[0];
    let yaw = orientation(first).euler_angles().2 - truth(first).world_from_body.euler_angles().2;
    let truth_from_estimate = UnitQuaternion::from_euler_angles(0.0, 0.0, -yaw);
    let error = |p: &Pose| (truth_from_estimate * Vector3::from(p.position_m) - truth(p).position_m).norm();
    let last = sink.corrected.last().expect("poses");
    let n = sink.corrected.len() as f64;
    let onsets: Vec<f64> = motion.still_intervals().iter().map(|i| i[1]).collect();
    let onset_error_s = sink
        .events
        .iter()
        .filter(|e| e.event_kind() == Some(MotionEventKind::StandstillEnded))
        .map(|e| onsets.iter().map(|o| (t(e.event_time_ns) - o).abs()).fold(f64::INFINITY, f64::min))
        .fold(0.0, f64::max);
    Outcome {
        max_tilt_deg: sink
            .corrected
            .iter()
            .map(|p| tilt_deg(&orientation(p), &truth(p).world_from_body))
            .fold(0.0, f64::max),
        end_drift_m: error(last),
        ate_m: (sink.corrected.iter().map(|p| error(p).powi(2)).sum::<f64>() / n).sqrt(),
        raw_end_drift_m: (truth_from_estimate * raw_end - truth(last).position_m).norm(),
        onset_error_s,
    }
}

fn ideal(name: ScenarioName) -> Simulation {
    let config = SimConfig { imu: ImuParams::ideal(250.0), ..SimConfig::default() };
    Simulation::with_device(Scenario::new(name), config, ImuDevice::ideal())
}

fn report(what: &str, o: &Outcome) {
    eprintln!(
        "{what}: max tilt {:.3}°, end drift {:.3} m, ATE {:.3} m, raw end drift {:.2} m, motion onsets within {:.3} s",
        o.max_tilt_deg, o.end_drift_m, o.ate_m, o.raw_end_drift_m, o.onset_error_s
    );
}

#[test]
fn with_an_ideal_imu_the_corridor_walk_is_recovered_to_centimetres() {
    let sim = ideal(ScenarioName::Corridor);
    let o = run(&sim, &Calibration::identity(), EstimatorConfig::default());
    report("ideal corridor, defaults", &o);
    assert!(o.max_tilt_deg < 0.2, "tilt {:.3}°", o.max_tilt_deg);
    assert!(o.end_drift_m < 0.03, "end drift {:.3} m", o.end_drift_m);
    assert!(o.ate_m < 0.03, "ATE {:.3} m", o.ate_m);
    assert!(o.raw_end_drift_m < 3.0, "the uncorrected trajectory, too, keeps its tilt: {:.2} m", o.raw_end_drift_m);
    assert!(o.onset_error_s < 0.1, "motion onsets {:.3} s off", o.onset_error_s);

    // The paper's detector times, and no second filter pass: the accelerometer corrects at
    // full gain while the walk already accelerates. This is what the bounds above catch.
    let mut paper = EstimatorConfig::default();
    paper.standstill.timing.refine = false;
    paper.filter.refilter_transitions = false;
    let p = run(&sim, &Calibration::identity(), paper);
    report("ideal corridor, detector times", &p);
    assert!(p.max_tilt_deg > 1.0 && p.end_drift_m > 1.0, "{:.3}° {:.3} m", p.max_tilt_deg, p.end_drift_m);
}

#[test]
fn with_an_ideal_imu_the_loop_closes_to_centimetres() {
    let o = run(&ideal(ScenarioName::Loop), &Calibration::identity(), EstimatorConfig::default());
    report("ideal loop, defaults", &o);
    assert!(o.max_tilt_deg < 0.2, "tilt {:.3}°", o.max_tilt_deg);
    assert!(o.end_drift_m < 0.03, "end drift {:.3} m", o.end_drift_m);
    assert!(o.ate_m < 0.03, "ATE {:.3} m", o.ate_m);
}

#[test]
fn with_the_noisy_device_and_its_true_calibration_the_corridor_stays_within_centimetres() {
    // The Phidgets 1044 model (noise, bias walk, quantisation) and device 1's errors, undone
    // by its true calibration: what is left is noise and the bias walk.
    let sim = Simulation::new(Scenario::new(ScenarioName::Corridor), SimConfig { seed: 2, ..SimConfig::default() });
    let o = run(&sim, sim.truth_calibration(), EstimatorConfig::default());
    report("noisy corridor, true calibration", &o);
    assert!(o.max_tilt_deg < 0.3, "tilt {:.3}°", o.max_tilt_deg);
    assert!(o.end_drift_m < 0.1, "end drift {:.3} m", o.end_drift_m);
    assert!(o.ate_m < 0.1, "ATE {:.3} m", o.ate_m);
}

/// The noisy device with its true calibration on the corridor walked with `stops` stops,
/// through the scan-matching correction.
fn scan_matching_corridor(stops: usize, seed: u64) -> Outcome {
    let options = ScenarioOptions { corridor_stops: stops, ..ScenarioOptions::default() };
    let sim = Simulation::new(
        Scenario::with_options(ScenarioName::Corridor, &options),
        SimConfig { seed, ..SimConfig::default() },
    );
    let config = EstimatorConfig { correction: Correction::ScanMatching, ..EstimatorConfig::default() };
    let o = run(&sim, sim.truth_calibration(), config);
    report(&format!("noisy corridor, {stops} stops, seed {seed}, scan matching"), &o);
    o
}

#[test]
fn scan_matching_follows_the_corridor_walked_without_stopping() {
    // Issue 15: this walk once ended hundreds of metres off (312 m with seed 0). The
    // standstill's zero-velocity update held the walk's gentle start at zero, the filter
    // learnt the start's acceleration as bias, the Valenti tilt (learnt during the same
    // start) pulled it 2.5° off level, and the gate then refused every match. The walk is
    // 43.8 m long; the goal, 1 % of it, is not reached yet (0.60 m and an ATE of
    // 0.61 m here, in 3D: z is the IMU's alone): the bounds pin what the fix gives.
    let o = scan_matching_corridor(0, 3);
    assert!(o.end_drift_m < 1.5, "end drift {:.3} m", o.end_drift_m);
    assert!(o.ate_m < 1.0, "ATE {:.3} m", o.ate_m);
    assert!(o.max_tilt_deg < 1.5, "tilt {:.3}°", o.max_tilt_deg);
}
