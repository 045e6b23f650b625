//! The kinematic baseline: a non-learned joint predictor. Each agent follows the lanes
//! ahead of it (up to three distinct routes, straightest first) at six speed profiles,
//! and stands where the present says it must: before a signal that shows `stop` now (or
//! `caution`, when it can still stop), at a stop sign, or in its queue when it stands
//! now — for a set of waiting times, since the moment it may go is not known yet. Of the
//! 36 products of the two agents' modes, the K = 6 most likely ones whose agents do not
//! collide are the joint prediction.
//!
//! It reads nothing after the current step (tracks, signal states): the strong
//! non-learned row of Table 1, beside constant velocity.

use super::ceiling::{
    Path, SIGNAL_DECEL_MPS2, SIGNAL_START_MPS2, walk,
};
use super::eval::{AgentCandidates, EvalError, PredictionRecord, ScoredPair, pair_tracks};
use crate::geometry::{distance, wrap_angle};
use crate::lanes::{horizon_reach_m, matching_lane};
use crate::scenario::{CURRENT_STEP, FUTURE_STEPS, Point, STEP_HZ, Scenario, SignalState, Track};
use std::collections::HashMap;

/// Modes per agent, and joint pairs kept.
pub const MODES: usize = 6;
pub const PAIRS: usize = 6;
/// Below this speed an agent counts as standing, m/s.
const STANDING_MPS: f64 = 0.5;
/// Routes per agent, their prior weights and how many of the six modes each gets.
const ROUTE_WEIGHTS: [&[f64]; 3] = [&[1.0], &[0.7, 0.3], &[0.55, 0.3, 0.15]];
const ROUTE_MODES: [&[usize]; 3] = [&[6], &[4, 2], &[3, 2, 1]];
/// Route search: lanes deep, routes found at most.
const MAX_DEPTH: usize = 12;
const MAX_ROUTES_SEARCHED: usize = 24;
/// Two routes whose points this far along lie within `SAME_ROUTE_M` are one route.
const ROUTE_PROBE_M: f64 = 50.0;
const SAME_ROUTE_M: f64 = 3.0;
/// A control belongs to a route when it lies within this distance of its path.
const ON_ROUTE_M: f64 = 3.0;
/// Accelerations of a moving agent (m/s²), most likely first, with weights.
const MOVING: [(f64, f64); MODES] = [
    (0.0, 0.30),
    (-1.5, 0.20),
    (0.75, 0.18),
    (-0.5, 0.12),
    (1.5, 0.12),
    (-3.0, 0.08),
];
/// How long an agent stands (s) before a red signal or in its queue, most likely first,
/// with weights; 8 s holds it for the whole horizon, 0 lets it go now.
const HOLDS_S: [(f64, f64); MODES] = [
    (2.0, 0.25),
    (4.0, 0.20),
    (8.0, 0.20),
    (0.0, 0.15),
    (6.0, 0.10),
    (1.0, 0.10),
];
/// How long an agent stands at a stop sign after arriving there (s).
const STOP_SIGN_HOLDS_S: [(f64, f64); MODES] = [
    (1.5, 0.30),
    (3.0, 0.20),
    (1.0, 0.15),
    (5.0, 0.15),
    (8.0, 0.10),
    (2.0, 0.10),
];

/// A path ahead of the agent and the lanes it runs along.
struct Route {
    path: Path,
    lanes: Vec<i64>,
}

/// Where on a route the agent must stand, and what holds it there.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Hold {
    /// A signal on `stop` now (or `caution` the agent can still stop for).
    Signal { at_m: f64 },
    /// A stop sign (or a flashing red): stand there after arriving at `arrive_s`.
    StopSign { at_m: f64, arrive_s: f64 },
    /// Standing now with nothing ahead that holds it: its queue.
    Queue,
}

/// One mode of one agent.
struct Mode {
    route: usize,
    accel: f64,
    /// Arc length not to pass, and for how many future steps.
    hold: Option<(f64, usize)>,
    weight: f64,
}

fn direction(heading: f64) -> Point {
    [heading.cos(), heading.sin()]
}

/// The distinct routes along the lanes from where the agent is, straightest first (a
/// straight line along its heading when it is on no lane).
fn routes(scenario: &Scenario, position: Point, heading: f64, reach: f64) -> Vec<Route> {
    let lanes = &scenario.map.lanes;
    let straight = || {
        let d = direction(heading);
        Route {
            path: Path::new(vec![position, [position[0] + d[0], position[1] + d[1]]]),
            lanes: Vec::new(),
        }
    };
    let Some((start, segment)) = matching_lane(lanes, position, heading) else {
        return vec![straight()];
    };
    let index: HashMap<i64, usize> = lanes.iter().enumerate().map(|(i, l)| (l.id, i)).collect();
    let mut first = vec![position];
    first.extend_from_slice(&lanes[start].points[segment + 1..]);
    let first_len = Path::new(first.clone()).length();
    let mut found: Vec<Route> = Vec::new();
    let mut stack = vec![(vec![start], first, first_len)];
    while let Some((ids, points, len)) = stack.pop() {
        let last = &lanes[*ids.last().expect("routes start with a lane")];
        let next: Vec<usize> = if len >= reach || ids.len() >= MAX_DEPTH {
            Vec::new()
        } else {
            last.successors
                .iter()
                .filter_map(|id| index.get(id).copied())
                .filter(|i| !ids.contains(i) && !lanes[*i].points.is_empty())
                .collect()
        };
        if next.is_empty() || found.len() + stack.len() >= MAX_ROUTES_SEARCHED {
            found.push(Route {
                path: Path::new(points),
                lanes: ids.iter().map(|&i| lanes[i].id).collect(),
            });
            continue;
        }
        for n in next {
            let lane = &lanes[n].points;
            let added = distance(*points.last().expect("non-empty"), lane[0])
                + lane.windows(2).map(|w| distance(w[0], w[1])).sum::<f64>();
            let mut p = points.clone();
            p.extend_from_slice(lane);
            let mut i = ids.clone();
            i.push(n);
            stack.push((i, p, len + added));
        }
    }
    // Straightest first: the heading change between now and the probe point.
    let probe = ROUTE_PROBE_M.min(reach);
    let turn = |r: &Route| {
        let (a, b) = (r.path.position(probe - 2.0), r.path.position(probe));
        wrap_angle((b[1] - a[1]).atan2(b[0] - a[0]) - heading).abs()
    };
    let mut ranked: Vec<(f64, Route)> = found.into_iter().map(|r| (turn(&r), r)).collect();
    ranked.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut kept: Vec<Route> = Vec::new();
    for (_, route) in ranked {
        let end = route.path.position(probe);
        if kept
            .iter()
            .all(|k| distance(k.path.position(probe), end) > SAME_ROUTE_M)
        {
            kept.push(route);
        }
        if kept.len() == ROUTE_WEIGHTS.len() {
            break;
        }
    }
    if kept.is_empty() {
        kept.push(straight());
    }
    kept
}

/// Arc length of `point` on the route when it lies on the path ahead of the agent.
fn ahead_on(route: &Route, position: Point, heading: f64, point: Point) -> Option<f64> {
    let d = direction(heading);
    let along = (point[0] - position[0]) * d[0] + (point[1] - position[1]) * d[1];
    if along < -0.5 {
        return None;
    }
    let (gap, s) = route.path.project(point);
    (gap <= ON_ROUTE_M).then_some(s)
}

/// What holds the agent on `route` now: the nearest signal or stop sign ahead that
/// applies, else its queue when it stands.
fn hold_on(
    scenario: &Scenario,
    route: &Route,
    position: Point,
    heading: f64,
    v0: f64,
) -> Option<Hold> {
    let map = &scenario.map;
    let mut nearest: Option<Hold> = None;
    let mut offer = |hold: Hold, at: f64| {
        let current = match nearest {
            Some(Hold::Signal { at_m }) | Some(Hold::StopSign { at_m, .. }) => at_m,
            _ => f64::INFINITY,
        };
        if at < current {
            nearest = Some(hold);
        }
    };
    let stop_sign = |at_m: f64| {
        let arrive_s = if v0 > STANDING_MPS {
            2.0 * at_m / v0
        } else {
            0.0
        };
        Hold::StopSign { at_m, arrive_s }
    };
    // Signal states now: steps after the current one are never read.
    for signal in map.traffic_lights.get(CURRENT_STEP).into_iter().flatten() {
        if !route.lanes.contains(&signal.lane_id) {
            continue;
        }
        let Some(point) = map.stop_point(signal) else {
            continue;
        };
        let Some(at_m) = ahead_on(route, position, heading, point) else {
            continue;
        };
        let can_stop = v0 * v0 <= 2.0 * SIGNAL_DECEL_MPS2 * at_m.max(0.1);
        match signal.state {
            SignalState::Stop | SignalState::ArrowStop => offer(Hold::Signal { at_m }, at_m),
            SignalState::Caution | SignalState::ArrowCaution if can_stop => {
                offer(Hold::Signal { at_m }, at_m)
            }
            SignalState::FlashingStop => offer(stop_sign(at_m), at_m),
            _ => {}
        }
    }
    for sign in &map.stop_lines {
        if !sign.lane_ids.iter().any(|id| route.lanes.contains(id)) {
            continue;
        }
        let Some(&point) = sign.points.first() else {
            continue;
        };
        if let Some(at_m) = ahead_on(route, position, heading, point) {
            offer(stop_sign(at_m), at_m);
        }
    }
    nearest.or((v0 <= STANDING_MPS).then_some(Hold::Queue))
}

/// The six modes of one agent, with weights summing to one.
fn modes(scenario: &Scenario, track: &Track) -> (Vec<Route>, Vec<Mode>) {
    let position = track.position(CURRENT_STEP);
    let heading = f64::from(track.heading[CURRENT_STEP]);
    let v0 = track.speed(CURRENT_STEP);
    let routes = routes(scenario, position, heading, horizon_reach_m(v0));
    let weights = ROUTE_WEIGHTS[routes.len() - 1];
    let counts = ROUTE_MODES[routes.len() - 1];
    let steps = |seconds: f64| ((seconds * STEP_HZ).round() as usize).min(FUTURE_STEPS);
    let mut modes = Vec::with_capacity(MODES);
    for (r, route) in routes.iter().enumerate() {
        let hold = hold_on(scenario, route, position, heading, v0);
        let table = match hold {
            None => &MOVING,
            Some(Hold::StopSign { .. }) => &STOP_SIGN_HOLDS_S,
            Some(_) => &HOLDS_S,
        };
        let used = &table[..counts[r]];
        let total: f64 = used.iter().map(|e| e.1).sum();
        for &(value, w) in used {
            let weight = weights[r] * w / total;
            let (accel, hold) = match hold {
                None => (value, None),
                Some(Hold::Signal { at_m }) => (SIGNAL_START_MPS2, Some((at_m, steps(value)))),
                Some(Hold::StopSign { at_m, arrive_s }) => {
                    (SIGNAL_START_MPS2, Some((at_m, steps(arrive_s + value))))
                }
                Some(Hold::Queue) => (SIGNAL_START_MPS2, Some((0.0, steps(value)))),
            };
            modes.push(Mode {
                route: r,
                accel,
                hold,
                weight,
            });
        }
    }
    (routes, modes)
}

fn trajectory(routes: &[Route], mode: &Mode, v0: f64) -> Vec<Point> {
    let stops: Option<Vec<Option<f64>>> = mode.hold.map(|(at, steps)| {
        (0..FUTURE_STEPS)
            .map(|k| (k < steps).then_some(at))
            .collect()
    });
    walk(&routes[mode.route].path, v0, mode.accel, stops.as_deref())
}

/// Whether two trajectories bring the agents' centres closer than half their widths
/// (at the 2 Hz steps the metrics evaluate).
fn collide(a: &[Point], b: &[Point], clearance: f64) -> bool {
    a.iter()
        .zip(b)
        .skip(STEP_HZ as usize / 2 - 1)
        .step_by(STEP_HZ as usize / 2)
        .any(|(p, q)| distance(*p, *q) < clearance)
}

/// The kinematic baseline's K joint pairs (and each agent's six modes as its
/// candidates) for one scenario.
pub fn predict(scenario: &Scenario) -> Result<PredictionRecord, EvalError> {
    let tracks = pair_tracks(scenario)?;
    let agents: Vec<AgentCandidates> = tracks
        .iter()
        .map(|t| {
            let (routes, modes) = modes(scenario, t);
            let v0 = t.speed(CURRENT_STEP);
            AgentCandidates {
                probs: modes.iter().map(|m| m.weight).collect(),
                trajectories: modes.iter().map(|m| trajectory(&routes, m, v0)).collect(),
            }
        })
        .collect();
    let (a, b) = (&agents[0], &agents[1]);
    let clearance =
        0.5 * (f64::from(tracks[0].width[CURRENT_STEP]) + f64::from(tracks[1].width[CURRENT_STEP]));
    let mut products: Vec<(f64, usize, usize)> = (0..a.probs.len())
        .flat_map(|i| (0..b.probs.len()).map(move |j| (i, j)))
        .map(|(i, j)| (a.probs[i] * b.probs[j], i, j))
        .collect();
    products.sort_by(|x, y| y.0.total_cmp(&x.0));
    // Most likely first, colliding pairs only when too few others remain.
    let (clear, colliding): (Vec<_>, Vec<_>) = products
        .into_iter()
        .partition(|&(_, i, j)| !collide(&a.trajectories[i], &b.trajectories[j], clearance));
    let chosen: Vec<(f64, usize, usize)> = clear.into_iter().chain(colliding).take(PAIRS).collect();
    let total: f64 = chosen.iter().map(|c| c.0).sum();
    let pairs = chosen
        .iter()
        .map(|&(w, i, j)| ScoredPair {
            score: w / total,
            trajectories: [a.trajectories[i].clone(), b.trajectories[j].clone()],
        })
        .collect();
    Ok(PredictionRecord {
        scenario_id: scenario.scenario_id.clone(),
        agent_ids: scenario.interactive_pair,
        pairs,
        candidates: Some([agents[0].clone(), agents[1].clone()]),
        decisions: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::LaneSignal;
    use crate::synthetic::{SyntheticConfig, junction_scenario};

    fn scene(seed: u64) -> Scenario {
        junction_scenario(seed, &SyntheticConfig::default())
    }

    #[test]
    fn six_modes_per_agent_and_six_joint_pairs_of_full_trajectories() {
        for seed in 0..20 {
            let s = scene(seed);
            let r = predict(&s).unwrap();
            assert_eq!(r.pairs.len(), PAIRS);
            let total: f64 = r.pairs.iter().map(|p| p.score).sum();
            assert!((total - 1.0).abs() < 1e-9, "{total}");
            assert!(r.pairs.windows(2).all(|w| w[0].score >= w[1].score));
            for agent in r.candidates.as_ref().unwrap() {
                assert_eq!(agent.probs.len(), MODES);
                assert!((agent.probs.iter().sum::<f64>() - 1.0).abs() < 1e-9);
            }
            for p in &r.pairs {
                for t in &p.trajectories {
                    assert_eq!(t.len(), FUTURE_STEPS);
                    assert!(t.iter().all(|q| q.iter().all(|v| v.is_finite())));
                }
            }
        }
    }

    #[test]
    fn reads_nothing_after_the_current_step() {
        let mut s = scene(3);
        let lane = s.map.lanes[0].clone();
        let steps = s.tracks[0].valid.len();
        s.map.traffic_lights = (0..steps)
            .map(|_| {
                vec![LaneSignal {
                    lane_id: lane.id,
                    state: SignalState::Go,
                    stop_point: None,
                }]
            })
            .collect();
        let before = predict(&s).unwrap();
        let mut changed = s.clone();
        for t in &mut changed.tracks {
            for k in CURRENT_STEP + 1..steps {
                t.x[k] += 50.0;
                t.vx[k] = -t.vx[k];
            }
        }
        for states in &mut changed.map.traffic_lights[CURRENT_STEP + 1..] {
            states[0].state = SignalState::Stop;
        }
        assert_eq!(predict(&changed).unwrap(), before);
    }

    /// One agent 30 m before a signal, driving at 10 m/s along a straight lane: its
    /// distance from where it is now at 4 s and at 8 s in each mode.
    fn approach(state: SignalState) -> Vec<(f64, f64)> {
        let mut s = scene(1);
        let a = s.interactive_pair[0];
        let track = s.tracks.iter_mut().find(|t| t.id == a).unwrap();
        let (p, heading) = (
            track.position(CURRENT_STEP),
            f64::from(track.heading[CURRENT_STEP]),
        );
        let d = direction(heading);
        track.vx[CURRENT_STEP] = (10.0 * d[0]) as f32;
        track.vy[CURRENT_STEP] = (10.0 * d[1]) as f32;
        let lane = |from: f64, to: f64| -> Vec<Point> {
            (0..=10)
                .map(|i| {
                    let t = from + (to - from) * f64::from(i) / 10.0;
                    [p[0] + t * d[0], p[1] + t * d[1]]
                })
                .collect()
        };
        let (approach_id, via_id) = (9_001, 9_002);
        let lane_of = |id, points, successors, is_junction| crate::scenario::Lane {
            id,
            lane_type: crate::scenario::LaneType::SurfaceStreet,
            points,
            predecessors: vec![],
            successors,
            left_neighbors: vec![],
            right_neighbors: vec![],
            is_junction,
            speed_limit_mps: None,
            yields_to: None,
        };
        s.map.lanes = vec![
            lane_of(approach_id, lane(-20.0, 30.0), vec![via_id], false),
            lane_of(via_id, lane(30.0, 200.0), vec![], true),
        ];
        s.map.stop_lines.clear();
        let stop = [p[0] + 30.0 * d[0], p[1] + 30.0 * d[1]];
        s.map.traffic_lights = (0..s.tracks[0].valid.len())
            .map(|_| {
                vec![LaneSignal {
                    lane_id: via_id,
                    state,
                    stop_point: Some(stop),
                }]
            })
            .collect();
        predict(&s).unwrap().candidates.unwrap()[0]
            .trajectories
            .iter()
            .map(|t| (distance(t[39], p), distance(t[FUTURE_STEPS - 1], p)))
            .collect()
    }

    #[test]
    fn a_red_signal_now_holds_the_agent_before_its_stop_point() {
        let red = approach(SignalState::Stop);
        // Holds of 4, 6 and 8 s: still before the line at 4 s.
        let held = red.iter().filter(|m| m.0 <= 30.0 + 1e-6).count();
        assert!(held >= 3, "{held} of {MODES} modes held: {red:?}");
        // The 8 s hold stands at the line, not short of it.
        assert!(
            red.iter().any(|m| (25.0..=30.0 + 1e-6).contains(&m.1)),
            "{red:?}"
        );
        let green = approach(SignalState::Go);
        let passed = |modes: &[(f64, f64)]| modes.iter().filter(|m| m.0 > 30.0).count();
        assert!(passed(&green) >= 4, "on green most modes pass: {green:?}");
        assert!(passed(&green) > passed(&red));
        // Caution the agent can still stop for (30 m at 10 m/s) holds it as red does.
        assert_eq!(approach(SignalState::Caution), red);
    }

    #[test]
    fn the_chosen_pairs_avoid_collisions_when_they_can() {
        let a: Vec<Point> = (0..FUTURE_STEPS).map(|k| [k as f64, 0.0]).collect();
        let b: Vec<Point> = (0..FUTURE_STEPS).map(|k| [k as f64, 1.0]).collect();
        let far: Vec<Point> = (0..FUTURE_STEPS).map(|k| [k as f64, 9.0]).collect();
        assert!(collide(&a, &b, 2.0));
        assert!(!collide(&a, &far, 2.0));
    }
}
