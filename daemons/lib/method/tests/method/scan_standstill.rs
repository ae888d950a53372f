//! The LiDAR standstill detector (eq. 8–9) on real scans: a Hokuyo-class laser at rest for
//! scans 0–30 and 334–359, moving in between (CCNY scan_tools demo bag).

use crate::data::demo_scans;
use kestrel_method::standstill::{LidarStandstill, LidarStandstillConfig};

#[test]
fn real_scans_are_still_at_both_ends_and_moving_between() {
    let scans = demo_scans();
    assert_eq!(scans.len(), 360);
    let mut d = LidarStandstill::new(LidarStandstillConfig::default());
    let verdicts: Vec<_> = scans.iter().map(|s| d.push(s)).collect();
    let m: Vec<f64> = verdicts.iter().map(|v| v.m.unwrap_or(f64::NAN)).collect();
    let still: Vec<bool> = verdicts.iter().map(|v| v.still).collect();
    let show = |r: std::ops::Range<usize>| r.map(|k| format!("{k}:{:.2}", m[k])).collect::<Vec<_>>().join(" ");
    eprintln!("m at the start: {}", show(0..40));
    eprintln!("m at the end:   {}", show(320..360));
    let i = LidarStandstillConfig::default().revolutions;
    // At rest: still as soon as the window of i revolutions is full, to the last rest scan.
    assert!(still[i..=30].iter().all(|s| *s), "start: {}", show(0..32));
    assert!(still[334 + i..].iter().all(|s| *s), "end: {}", show(330..360));
    // Moving in between. The motion starts slowly after scan 30: allow the detector half a
    // second (5 revolutions) to see it, then no standstill until the end rest.
    let onset = (31..40).find(|&k| !still[k]).expect("motion detected");
    assert!(onset <= 36, "motion seen only at scan {onset}: {}", show(28..40));
    let false_stills: Vec<usize> = (onset..334).filter(|&k| still[k]).collect();
    assert!(false_stills.is_empty(), "standstill reported while moving at scans {false_stills:?}");
    eprintln!(
        "motion seen from scan {onset}; max m while moving {:.2}",
        m[onset..334].iter().cloned().fold(0.0, f64::max)
    );

    // The stop time at the end is the end of the oldest revolution of the full window,
    // not the scan that filled it.
    let first_end_still = (300..360).find(|&k| still[k] && !still[k - 1]).expect("still at the end");
    let stop = verdicts[first_end_still].since_ns;
    let oldest = &scans[first_end_still - i];
    assert_eq!(stop, oldest.stamp_ns + oldest.duration_ns);
    assert!(stop < scans[first_end_still].stamp_ns);
    eprintln!("end standstill decided at scan {first_end_still}, stopped at the end of scan {}", first_end_still - i);
}
