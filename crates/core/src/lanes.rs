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
    routes_with(lanes, p, heading, reach_m, changes).into_iter().map(|(lane, r)| (lane, r.driven_m)).collect()
}

/// The shortest way to a reachable lane's first point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Route {
    /// Metres driven (negative for the lane the agent is on: its start lies behind).
    pub driven_m: f64,
    /// Seconds the same way takes at its lanes' speed limits (a lane change takes none);
    /// None when a lane on it has no limit.
    pub time_s: Option<f64>,
    /// The first junction lane the way drives through, the lane itself included (the
    /// link the agent takes at its next junction: where it meets the right of way);
    /// None before a junction.
    pub junction: Option<usize>,
}

/// [`reachable`] with the time of each way at the lanes' speed limits.
pub fn routes(lanes: &[Lane], p: Point, heading: f64, reach_m: f64) -> HashMap<usize, Route> {
    routes_with(lanes, p, heading, reach_m, LaneChanges::Anywhere)
}

/// Seconds to drive `metres` of `lane` at its speed limit; None without one.
pub fn time_at_limit(lane: &Lane, metres: f64) -> Option<f64> {
    lane.speed_limit_mps.filter(|&v| v > 0.0).map(|v| metres / f64::from(v))
}

/// [`routes`], with lane changes allowed where `changes` says.
pub fn routes_with(lanes: &[Lane], p: Point, heading: f64, reach_m: f64, changes: LaneChanges) -> HashMap<usize, Route> {
    let mut found: HashMap<usize, Route> = HashMap::new();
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
    let start_route = Route { driven_m: -behind, time_s: time_at_limit(&lanes[start], -behind), junction: None };
    let mut frontier = vec![(start, may_change, start_route)];
    while let Some(at) = frontier
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.2.driven_m.total_cmp(&y.1.2.driven_m))
        .map(|(i, _)| i)
    {
        let (lane, change, route) = frontier.swap_remove(at);
        let driven = route.driven_m;
        if settled.get(&(lane, change)).is_some_and(|&d| d <= driven) {
            continue;
        }
        settled.insert((lane, change), driven);
        let here = &lanes[lane];
        // A lane change lands beside this lane, not after it: `route`, not `through`.
        let through = Route { junction: route.junction.or(here.is_junction.then_some(lane)), ..route };
        found.entry(lane).and_modify(|r| if driven < r.driven_m { *r = through }).or_insert(through);
        let lane_length = length(&here.points);
        let end = Route {
            driven_m: driven + lane_length,
            time_s: route.time_s.zip(time_at_limit(here, lane_length)).map(|(t, dt)| t + dt),
            junction: through.junction,
        };
        if end.driven_m > reach_m {
            continue;
        }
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
                    frontier.push((*side, change, route));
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
            yields_to: None,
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
    fn routes_add_up_their_lanes_times_at_the_limits() {
        let mut lanes = vec![
            lane(1, vec![[0.0, 0.0], [50.0, 0.0]], vec![2, 3]),
            lane(2, vec![[50.0, 0.0], [100.0, 0.0]], vec![4]),
            lane(3, vec![[50.0, 0.0], [50.0, 50.0]], vec![]),
            lane(4, vec![[100.0, 0.0], [200.0, 0.0]], vec![]),
        ];
        for (l, v) in lanes.iter_mut().zip([10.0, 5.0, 2.0, 20.0]) {
            l.speed_limit_mps = Some(v);
        }
        let r = routes(&lanes, [10.0, 0.5], 0.0, 120.0);
        let time = |i: usize| r[&i].time_s.unwrap();
        // 10 m behind at 10 m/s; 40 m at 10 m/s; then 50 m at 5 m/s.
        assert!((time(0) + 1.0).abs() < 1e-12 && (time(1) - 4.0).abs() < 1e-12 && (time(2) - 4.0).abs() < 1e-12);
        assert!((time(3) - 14.0).abs() < 1e-12, "{:?}", r[&3]);
        assert_eq!(r[&3].driven_m, 90.0);
        assert_eq!(reachable(&lanes, [10.0, 0.5], 0.0, 120.0), r.iter().map(|(&l, r)| (l, r.driven_m)).collect());
        // A lane without a limit leaves the ways through it without a time.
        lanes[1].speed_limit_mps = None;
        let r = routes(&lanes, [10.0, 0.5], 0.0, 120.0);
        assert!(r[&1].time_s.is_some() && r[&3].time_s.is_none() && r[&2].time_s.is_some());
        assert_eq!(time_at_limit(&lanes[0], 25.0), Some(2.5));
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
        // Each way's link: the junction lane it drives through first, kept across the
        // lane change after the junction; none before it.
        let junctions: Vec<(usize, Option<usize>)> = {
            let mut r: Vec<_> = routes(&lanes, [5.0, 0.2], 0.0, 200.0).into_iter().map(|(l, r)| (l, r.junction)).collect();
            r.sort_by_key(|x| x.0);
            r
        };
        assert_eq!(junctions, [(0, None), (1, None), (2, Some(2)), (3, Some(3)), (4, Some(2)), (5, Some(2))]);
        // Inside the junction, the agent's own lane is its link.
        assert_eq!(routes(&lanes, [50.0, 3.0], 0.0, 200.0)[&3].junction, Some(3));
    }
}
