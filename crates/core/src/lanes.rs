//! Where an agent is on the lane graph and which lanes it can reach: shared by the
//! non-learned predictors (`metrics::ceiling`, `metrics::kinematic`) and the model's
//! route-aware polyline selection (`features`).

use crate::geometry::{distance, point_segment, wrap_angle};
use crate::scenario::{Lane, Point};
use std::collections::HashMap;

/// A position belongs to a lane within this distance and heading difference.
pub const MATCH_M: f64 = 3.0;
pub const MATCH_RAD: f64 = 0.8;

/// The lane nearest `p` whose direction there agrees with `heading`, and the index of
/// the segment.
pub fn matching_lane(lanes: &[Lane], p: Point, heading: f64) -> Option<(usize, usize)> {
    let mut best: Option<(f64, usize, usize)> = None;
    for (li, lane) in lanes.iter().enumerate() {
        for (si, w) in lane.points.windows(2).enumerate() {
            let d = point_segment(p, w[0], w[1]);
            if d > MATCH_M || best.is_some_and(|b| b.0 <= d) {
                continue;
            }
            let direction = (w[1][1] - w[0][1]).atan2(w[1][0] - w[0][0]);
            if wrap_angle(direction - heading).abs() <= MATCH_RAD {
                best = Some((d, li, si));
            }
        }
    }
    best.map(|b| (b.1, b.2))
}

/// Metres an agent at `speed` covers in the 8 s horizon accelerating at 1.5 m/s², and
/// a margin: how far ahead the lanes matter.
pub fn horizon_reach_m(speed: f64) -> f64 {
    let t = crate::scenario::FUTURE_STEPS as f64 / crate::scenario::STEP_HZ;
    speed * t + 0.5 * 1.5 * t * t + 10.0
}

fn length(points: &[Point]) -> f64 {
    points.windows(2).map(|w| distance(w[0], w[1])).sum()
}

/// Lanes reachable from `p` (heading `heading`) along successors and lane changes to a
/// neighbour within `reach_m` of
/// driving: lane index → distance driven to the lane's first point (negative for the
/// lane the agent is on: its start lies behind). Empty when the agent is on no lane.
pub fn reachable(lanes: &[Lane], p: Point, heading: f64, reach_m: f64) -> HashMap<usize, f64> {
    let mut found = HashMap::new();
    let Some((start, segment)) = matching_lane(lanes, p, heading) else {
        return found;
    };
    let points = &lanes[start].points;
    let (a, b) = (points[segment], points[segment + 1]);
    let along = {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len2 = (dx * dx + dy * dy).max(1e-12);
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0) * len2.sqrt()
    };
    let behind = length(&points[..=segment]) + along;
    let index: HashMap<i64, usize> = lanes.iter().enumerate().map(|(i, l)| (l.id, i)).collect();
    // Dijkstra over lanes: the nearest way to each lane's start.
    let mut frontier = vec![(start, -behind)];
    while let Some(at) = frontier
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.1.total_cmp(&y.1.1))
        .map(|(i, _)| i)
    {
        let (lane, driven) = frontier.swap_remove(at);
        if found.get(&lane).is_some_and(|&d| d <= driven) {
            continue;
        }
        found.insert(lane, driven);
        let end = driven + length(&lanes[lane].points);
        if end > reach_m {
            continue;
        }
        let here = &lanes[lane];
        for next in here.successors.iter().filter_map(|id| index.get(id)) {
            if !found.contains_key(next) {
                frontier.push((*next, end));
            }
        }
        // A lane change: the neighbours run beside this lane, from about where it starts.
        for side in here.left_neighbors.iter().chain(&here.right_neighbors).filter_map(|id| index.get(id)) {
            if !found.contains_key(side) {
                frontier.push((*side, driven));
            }
        }
    }
    found
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::LaneType;

    fn lane(id: i64, points: Vec<Point>, successors: Vec<i64>) -> Lane {
        Lane {
            id,
            lane_type: LaneType::SurfaceStreet,
            points,
            predecessors: vec![],
            successors,
            left_neighbors: vec![],
            right_neighbors: vec![],
            is_junction: false,
            speed_limit_mps: None,
        }
    }

    #[test]
    fn reachable_lanes_follow_successors_within_the_reach() {
        let lanes = vec![
            lane(1, vec![[0.0, 0.0], [50.0, 0.0]], vec![2, 3]),
            lane(2, vec![[50.0, 0.0], [100.0, 0.0]], vec![4]),
            lane(3, vec![[50.0, 0.0], [50.0, 50.0]], vec![]),
            lane(4, vec![[100.0, 0.0], [200.0, 0.0]], vec![5]),
            lane(5, vec![[200.0, 0.0], [300.0, 0.0]], vec![]),
            // Oncoming: never reachable.
            lane(6, vec![[100.0, 2.0], [0.0, 2.0]], vec![]),
        ];
        let r = reachable(&lanes, [10.0, 0.5], 0.0, 120.0);
        assert_eq!(r[&0], -10.0);
        assert_eq!(r[&1], 40.0);
        assert_eq!(r[&2], 40.0);
        assert_eq!(r[&3], 90.0);
        assert!(!r.contains_key(&4), "starts 190 m ahead, beyond the reach");
        assert!(!r.contains_key(&5));
        let back = reachable(&lanes, [10.0, 1.5], std::f64::consts::PI, 120.0);
        assert_eq!(back.keys().collect::<Vec<_>>(), [&5], "heading decides the lane");
        assert!(reachable(&lanes, [10.0, 30.0], 0.0, 120.0).is_empty(), "on no lane");
    }
}
