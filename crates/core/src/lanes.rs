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

/// Where a lane change may happen on the way to a lane.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LaneChanges {
    /// Anywhere: every lane of a road the agent drives on counts.
    Anywhere,
    /// Only after the first junction: the lanes the agent's own lane leads to, as if it
    /// kept its lane up to the junction (a lane at a junction approach often allows
    /// only some of the turns).
    AfterFirstJunction,
}

/// Lanes reachable from `p` (heading `heading`) along successors and lane changes to a
/// neighbour within `reach_m` of
/// driving: lane index → distance driven to the lane's first point (negative for the
/// lane the agent is on: its start lies behind). Empty when the agent is on no lane.
pub fn reachable(lanes: &[Lane], p: Point, heading: f64, reach_m: f64) -> HashMap<usize, f64> {
    reachable_with(lanes, p, heading, reach_m, LaneChanges::Anywhere)
}

/// [`reachable`], with lane changes allowed where `changes` says.
pub fn reachable_with(lanes: &[Lane], p: Point, heading: f64, reach_m: f64, changes: LaneChanges) -> HashMap<usize, f64> {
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
    // Dijkstra over (lane, whether a lane change is allowed there): the nearest way to
    // each lane's start.
    let may_change = changes == LaneChanges::Anywhere;
    let mut settled: HashMap<(usize, bool), f64> = HashMap::new();
    let mut frontier = vec![(start, may_change, -behind)];
    while let Some(at) = frontier
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.2.total_cmp(&y.1.2))
        .map(|(i, _)| i)
    {
        let (lane, change, driven) = frontier.swap_remove(at);
        if settled.get(&(lane, change)).is_some_and(|&d| d <= driven) {
            continue;
        }
        settled.insert((lane, change), driven);
        found.entry(lane).and_modify(|d: &mut f64| *d = d.min(driven)).or_insert(driven);
        let end = driven + length(&lanes[lane].points);
        if end > reach_m {
            continue;
        }
        let here = &lanes[lane];
        let change_after = change || here.is_junction;
        for next in here.successors.iter().filter_map(|id| index.get(id)) {
            if !settled.contains_key(&(*next, change_after)) {
                frontier.push((*next, change_after, end));
            }
        }
        // A lane change: the neighbours run beside this lane, from about where it starts.
        if change && !here.is_junction || may_change {
            for side in here.left_neighbors.iter().chain(&here.right_neighbors).filter_map(|id| index.get(id)) {
                if !settled.contains_key(&(*side, change)) {
                    frontier.push((*side, change, driven));
                }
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

    #[test]
    fn the_own_lane_leads_only_to_its_turns_until_the_junction() {
        // Two approach lanes: the right one (0) turns right through the junction, the
        // left one (1) goes straight on; beyond the junction the right exit has a second
        // lane (5) beside it.
        let mut lanes = vec![
            lane(10, vec![[0.0, 0.0], [40.0, 0.0]], vec![12]),
            lane(11, vec![[0.0, 3.0], [40.0, 3.0]], vec![13]),
            lane(12, vec![[40.0, 0.0], [48.0, -8.0]], vec![14]),
            lane(13, vec![[40.0, 3.0], [60.0, 3.0]], vec![]),
            lane(14, vec![[48.0, -8.0], [48.0, -50.0]], vec![]),
            lane(15, vec![[51.0, -8.0], [51.0, -50.0]], vec![]),
        ];
        lanes[0].left_neighbors = vec![11];
        lanes[1].right_neighbors = vec![10];
        lanes[2].is_junction = true;
        lanes[3].is_junction = true;
        lanes[4].left_neighbors = vec![15];
        let at = |changes| {
            let mut r: Vec<(usize, f64)> = reachable_with(&lanes, [5.0, 0.2], 0.0, 200.0, changes).into_iter().collect();
            r.sort_by_key(|x| x.0);
            r
        };
        // Driven to each lane's start: a lane change costs no distance, the right turn
        // through the junction 8√2 m.
        let exit = 35.0 + 8.0 * std::f64::consts::SQRT_2;
        let close = |got: Vec<(usize, f64)>, want: &[(usize, f64)]| {
            assert_eq!(got.iter().map(|x| x.0).collect::<Vec<_>>(), want.iter().map(|x| x.0).collect::<Vec<_>>());
            assert!(got.iter().zip(want).all(|(g, w)| (g.1 - w.1).abs() < 1e-9), "{got:?}");
        };
        close(at(LaneChanges::Anywhere), &[(0, -5.0), (1, -5.0), (2, 35.0), (3, 35.0), (4, exit), (5, exit)]);
        close(at(LaneChanges::AfterFirstJunction), &[(0, -5.0), (2, 35.0), (4, exit), (5, exit)]);
        // Short of the junction's end, the exit lanes are not reached.
        let short: Vec<usize> = reachable_with(&lanes, [5.0, 0.2], 0.0, 40.0, LaneChanges::Anywhere).into_keys().collect();
        assert!(!short.contains(&4) && short.contains(&2), "{short:?}");
    }
}
