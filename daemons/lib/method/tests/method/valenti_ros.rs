//! The Valenti filter reproduces the ROS `imu_complementary_filter` on real IMU data
//! (x-io Fusion example, 100 Hz, 13 514 samples), with the settings each reference file was
//! made with. Both ROS and the reference files give the sensor's orientation in the world,
//! the conjugate of the filter's internal state, which is what `world_from_body` returns.

use kestrel_method::filter::{FilterConfig, ValentiFilter};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use crate::data;

struct Run {
    worst_deg: f64,
    worst_at: usize,
    samples: usize,
    worst_bias_error: f64,
}

fn run(reference: &str, config: FilterConfig) -> Run {
    let input = data::numeric_rows("fusion/sensor_data_si.csv");
    let refs = data::numeric_rows(&format!("fusion/valenti_ref/{reference}"));
    assert_eq!(input.len(), 13_514);
    assert_eq!(refs.len(), input.len());
    let mut filter = ValentiFilter::new(config);
    let mut out = Run { worst_deg: 0.0, worst_at: 0, samples: 0, worst_bias_error: 0.0 };
    let mut t_prev = None;
    for (k, (row, r)) in input.iter().zip(&refs).enumerate() {
        assert!((row[0] - r[0]).abs() < 1e-6, "time mismatch at {k}");
        let gyro = Vector3::new(row[1], row[2], row[3]);
        let accel = Vector3::new(row[4], row[5], row[6]);
        let dt = t_prev.map_or(0.0, |t| row[0] - t);
        t_prev = Some(row[0]);
        let q = filter.update(&gyro, &accel, None, dt);
        let q_ref = UnitQuaternion::from_quaternion(Quaternion::new(r[1], r[2], r[3], r[4]));
        let angle = q.angle_to(&q_ref).to_degrees();
        if angle > out.worst_deg {
            out.worst_deg = angle;
            out.worst_at = k;
        }
        if r.len() >= 8 {
            let bias_ref = Vector3::new(r[5], r[6], r[7]);
            out.worst_bias_error = out.worst_bias_error.max((filter.gyro_bias_rad_s() - bias_ref).amax());
            assert_eq!(filter.steady_state(), r[8] != 0.0, "steady-state flag differs at sample {k}");
        }
        out.samples += 1;
    }
    out
}

#[test]
fn matches_ros_without_bias_estimation_or_adaptive_gain() {
    let r = run("ros_cf_gain0.01_biasest0_adaptive0.csv", FilterConfig::ros(0.01, false, false));
    assert_eq!(r.samples, 13_514);
    assert!(r.worst_deg < 0.01, "worst {:.3e}° at sample {}", r.worst_deg, r.worst_at);
    eprintln!("ROS biasest0 adaptive0: worst angle {:.3e}° at sample {}", r.worst_deg, r.worst_at);
}

#[test]
fn matches_ros_with_bias_estimation_and_adaptive_gain() {
    let r = run("ros_cf_gain0.01_biasest1_adaptive1.csv", FilterConfig::ros(0.01, true, true));
    assert_eq!(r.samples, 13_514);
    assert!(r.worst_deg < 0.01, "worst {:.3e}° at sample {}", r.worst_deg, r.worst_at);
    assert!(r.worst_bias_error < 1e-9, "bias differs by {:e} rad/s", r.worst_bias_error);
    eprintln!(
        "ROS biasest1 adaptive1: worst angle {:.3e}° at sample {}, bias within {:.1e} rad/s",
        r.worst_deg, r.worst_at, r.worst_bias_error
    );
}

#[test]
fn stays_close_to_the_ahrs_aqua_reference_with_the_papers_slerp_threshold() {
    // ahrs AQUA (threshold 0.9) differs from the ROS core by up to 0.024°; the same holds
    // for this filter, which is the ROS core.
    let config = FilterConfig { slerp_threshold: 0.9, ..FilterConfig::ros(0.01, false, false) };
    let r = run("ahrs_aqua_alpha0.01_thr0.9_rosconv.csv", config);
    eprintln!("ahrs AQUA thr 0.9: worst angle {:.3e}° at sample {}", r.worst_deg, r.worst_at);
    assert!(r.worst_deg < 0.01, "worst {:.3e}° at sample {}", r.worst_deg, r.worst_at);
}

#[test]
fn a_wrong_gain_is_caught_by_the_reference() {
    // The comparison can fail: gain 0.02 instead of 0.01 is visibly off.
    let r = run("ros_cf_gain0.01_biasest0_adaptive0.csv", FilterConfig::ros(0.02, false, false));
    assert!(r.worst_deg > 0.05, "worst {:.3e}°", r.worst_deg);
}
