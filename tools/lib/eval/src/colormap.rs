//! The deviation colour scale of the histogram and the coloured cloud (blue = close, red =
//! far, as in the paper's Fig. 6/7).

/// The colour stops, evenly spaced from 0 to the scale's maximum.
const STOPS: [[u8; 3]; 5] = [[40, 60, 200], [0, 170, 230], [40, 190, 60], [240, 210, 0], [220, 30, 30]];

/// The colour of deviation `d` on a scale from 0 to `max`; beyond `max` is red.
pub fn colour(d: f64, max: f64) -> [u8; 3] {
    let x = if max > 0.0 { (d / max).clamp(0.0, 1.0) } else { 1.0 };
    let pos = x * (STOPS.len() - 1) as f64;
    let i = (pos.floor() as usize).min(STOPS.len() - 2);
    let f = pos - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    [0, 1, 2].map(|k| (f64::from(a[k]) + (f64::from(b[k]) - f64::from(a[k])) * f).round() as u8)
}

/// A round upper end for the scale: the 95th percentile and a quarter, up to whole 5 cm.
pub fn scale_max(p95_m: f64) -> f64 {
    let step = 0.05;
    ((p95_m * 1.25 / step).ceil() * step).max(step)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ends_and_clipping() {
        assert_eq!(colour(0.0, 1.0), STOPS[0]);
        assert_eq!(colour(1.0, 1.0), STOPS[4]);
        assert_eq!(colour(7.0, 1.0), STOPS[4]);
        assert_eq!(colour(0.5, 1.0), STOPS[2]);
        assert!((scale_max(0.2146) - 0.30).abs() < 1e-12);
        assert!((scale_max(0.0) - 0.05).abs() < 1e-12);
    }
}
