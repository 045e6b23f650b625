//! How smooth trajectories are: the 95th percentile of |jerk|, the same measure for
//! predictions and for the ground truth.
//!
//! Jerk is the third difference of positions 0.5 s apart (a window every 0.1 s step):
//! SUMO writes positions to the centimetre, and a third difference of 0.1 s steps
//! would turn that rounding into tens of m/s³; at 0.5 s spacing it stays below 1 m/s³,
//! while a trajectory that zig-zags from step to step still shows.

use crate::scenario::{CURRENT_STEP, Point, STEP_HZ, Scenario};

/// Steps between the four positions of one jerk estimate.
const SPACING: usize = (STEP_HZ / 2.0) as usize;

/// |jerk| (m/s³) of every window of four positions `SPACING` steps apart.
pub fn jerks(points: &[Point]) -> impl Iterator<Item = f64> + '_ {
    let dt = SPACING as f64 / STEP_HZ;
    (0..points.len().saturating_sub(3 * SPACING)).map(move |k| {
        let p = |i: usize| points[k + i * SPACING];
        let (a, b, c, d) = (p(0), p(1), p(2), p(3));
        let j = [
            d[0] - 3.0 * c[0] + 3.0 * b[0] - a[0],
            d[1] - 3.0 * c[1] + 3.0 * b[1] - a[1],
        ];
        j[0].hypot(j[1]) / (dt * dt * dt)
    })
}

/// The 95th percentile of `values` (nearest rank); 0 when there are none.
pub fn p95(mut values: Vec<f64>) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(f64::total_cmp);
    values[((values.len() - 1) as f64 * 0.95).round() as usize]
}

/// |jerk| p95 of trajectories (80 future points each), from the current position on.
pub fn trajectories_p95<'a>(trajectories: impl IntoIterator<Item = &'a Vec<Point>>) -> f64 {
    p95(trajectories.into_iter().flat_map(|t| jerks(t).collect::<Vec<_>>()).collect())
}

/// |jerk| p95 of the pairs' true futures (runs of valid steps after the current one).
pub fn truth_p95(scenarios: &[Scenario]) -> f64 {
    let mut all = Vec::new();
    for s in scenarios {
        let Ok(tracks) = s.pair_tracks() else { continue };
        for t in tracks {
            let mut run: Vec<Point> = Vec::new();
            for k in CURRENT_STEP + 1..t.valid.len() {
                if t.valid[k] {
                    run.push(t.position(k));
                } else {
                    all.extend(jerks(&run));
                    run.clear();
                }
            }
            all.extend(jerks(&run));
        }
    }
    p95(all)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_acceleration_has_no_jerk_and_a_zig_zag_has_much() {
        let line: Vec<Point> = (0..80).map(|k| [0.5 * 2.0 * (k as f64 / 10.0).powi(2), 0.0]).collect();
        assert!(jerks(&line).all(|j| j < 1e-9));
        let zig: Vec<Point> = (0..80)
            .map(|k| [k as f64, if k % 2 == 0 { 0.2 } else { -0.2 }])
            .collect();
        assert!(trajectories_p95([&zig]) > 10.0, "{}", trajectories_p95([&zig]));
        // A cubic x = t³: jerk 6 everywhere.
        let cubic: Vec<Point> = (0..80).map(|k| [(k as f64 / 10.0).powi(3), 0.0]).collect();
        assert!(jerks(&cubic).all(|j| (j - 6.0).abs() < 1e-6));
        assert_eq!(jerks(&cubic[..15]).count(), 0, "too short for one window");
        assert_eq!(p95(Vec::new()), 0.0);
    }
}
