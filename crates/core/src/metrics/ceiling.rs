//! The ceiling of the data: how well K = 6 joint pairs can do when parts of the future
//! are known by an oracle (the route, the exact path, the signal switch times) and the
//! only thing left to guess is the speed profile.
//!
//! Every method moves each agent along a path at one of six constant-acceleration
//! profiles. The K = 6 joint pairs join A's profile i with B's profile 5 − i (profiles
//! ordered from hardest braking to strongest acceleration): one agent slows while the
//! other keeps its speed or speeds up, either way round, and both near constant speed in
//! the middle pairs — the shapes an interaction takes.

use super::eval::{EvalError, PredictionRecord, ScoredPair, constant_velocity, pair_tracks};
use crate::geometry::distance;
use crate::lanes::{MATCH_M, matching_lane};
use crate::scenario::{
    CURRENT_STEP, FUTURE_STEPS, Point, STEP_HZ, Scenario, SignalState, Track,
};

/// The six accelerations, m/s², hardest braking first.
pub const PROFILES_MPS2: [f64; 6] = [-3.0, -1.5, -0.5, 0.0, 0.75, 1.5];
/// Speeds stay below this unless the agent is already faster, m/s.
pub const SPEED_CAP_MPS: f64 = 16.7;
/// Braking used to stop before a red signal, m/s².
pub const SIGNAL_DECEL_MPS2: f64 = 3.0;
/// Acceleration after waiting at a signal (when the profile's is lower), m/s².
pub const SIGNAL_START_MPS2: f64 = 1.5;

/// The methods of the ceiling table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CeilingMethod {
    /// (a) Both agents at their current velocity (one pair).
    ConstantVelocity,
    /// (b) The lanes each agent really takes, at its current speed (one pair).
    OracleRouteCurrentSpeed,
    /// (c) Those lanes with the six profiles.
    OracleRouteProfiles,
    /// (d) The exact future path with the six profiles.
    OraclePathProfiles,
    /// (e) (c), stopping before a link while its signal is `stop`, then accelerating;
    /// uses the future switch times.
    OracleRouteSignals,
}

impl CeilingMethod {
    pub const ALL: [CeilingMethod; 5] = [
        CeilingMethod::ConstantVelocity,
        CeilingMethod::OracleRouteCurrentSpeed,
        CeilingMethod::OracleRouteProfiles,
        CeilingMethod::OraclePathProfiles,
        CeilingMethod::OracleRouteSignals,
    ];

    pub fn label(self) -> &'static str {
        match self {
            CeilingMethod::ConstantVelocity => "(a) constant velocity",
            CeilingMethod::OracleRouteCurrentSpeed => "(b) oracle route, current speed",
            CeilingMethod::OracleRouteProfiles => "(c) oracle route, 6 profiles",
            CeilingMethod::OraclePathProfiles => "(d) oracle exact path, 6 profiles",
            CeilingMethod::OracleRouteSignals => "(e) oracle route + oracle signals, 6 profiles",
        }
    }
}

/// A polyline walked by arc length, extended straight past its end.
pub(super) struct Path {
    points: Vec<Point>,
    /// Arc length at each point.
    at: Vec<f64>,
}

impl Path {
    pub(super) fn new(raw: Vec<Point>) -> Path {
        let mut points: Vec<Point> = Vec::with_capacity(raw.len());
        for p in raw {
            if points.last().is_none_or(|&q| distance(p, q) > 1e-3) {
                points.push(p);
            }
        }
        let mut at = vec![0.0];
        for w in points.windows(2) {
            at.push(at.last().unwrap() + distance(w[0], w[1]));
        }
        Path { points, at }
    }

    /// Arc length of the whole polyline.
    pub(super) fn length(&self) -> f64 {
        self.at.last().copied().unwrap_or(0.0)
    }

    /// The point `s` metres along (past the end: straight on along the last segment).
    pub(super) fn position(&self, s: f64) -> Point {
        let n = self.points.len();
        if n == 1 {
            return self.points[0];
        }
        let i = self.at.partition_point(|&a| a <= s).clamp(1, n - 1);
        let (a, b) = (self.points[i - 1], self.points[i]);
        let t = (s - self.at[i - 1]) / (self.at[i] - self.at[i - 1]);
        [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]
    }

    /// Arc length of the point of the path nearest `p`.
    pub(super) fn project(&self, p: Point) -> (f64, f64) {
        let mut best = (f64::INFINITY, 0.0);
        for (i, w) in self.points.windows(2).enumerate() {
            let (dx, dy) = (w[1][0] - w[0][0], w[1][1] - w[0][1]);
            let len2 = dx * dx + dy * dy;
            let t = (((p[0] - w[0][0]) * dx + (p[1] - w[0][1]) * dy) / len2).clamp(0.0, 1.0);
            let d = distance(p, [w[0][0] + t * dx, w[0][1] + t * dy]);
            if d < best.0 {
                best = (d, self.at[i] + t * len2.sqrt());
            }
        }
        best
    }
}

/// The route an agent really takes: the lanes its future positions lie on, in order,
/// from where it is now. `None` when it is on no lane now.
fn oracle_route(scenario: &Scenario, track: &Track) -> Option<(Path, Vec<i64>)> {
    let lanes = &scenario.map.lanes;
    let steps = track.valid.len();
    let mut sequence: Vec<(usize, usize)> = Vec::new();
    for k in CURRENT_STEP..steps {
        if !track.valid[k] {
            continue;
        }
        let heading = f64::from(track.heading[k]);
        if let Some((lane, segment)) = matching_lane(lanes, track.position(k), heading) {
            if sequence.last().is_none_or(|last| last.0 != lane) {
                sequence.push((lane, segment));
            }
        } else if k == CURRENT_STEP {
            return None;
        }
    }
    let mut points = vec![track.position(CURRENT_STEP)];
    for (i, &(lane, segment)) in sequence.iter().enumerate() {
        // The first lane from the segment the agent is on; the others whole.
        let from = if i == 0 { segment + 1 } else { 0 };
        points.extend_from_slice(&lanes[lane].points[from.min(lanes[lane].points.len())..]);
    }
    let ids = sequence.iter().map(|&(lane, _)| lanes[lane].id).collect();
    Some((Path::new(points), ids))
}

/// The exact future path (every valid future position).
fn oracle_path(track: &Track) -> Path {
    Path::new(
        (CURRENT_STEP..track.valid.len())
            .filter(|&k| track.valid[k])
            .map(|k| track.position(k))
            .collect(),
    )
}

/// Where on `path` the agent must stop at each future step (arc length), from the
/// signals of the route's lanes: `None` while every link ahead may be entered.
fn stop_limits(scenario: &Scenario, path: &Path, route: &[i64]) -> Vec<Option<f64>> {
    let lights = &scenario.map.traffic_lights;
    (1..=FUTURE_STEPS)
        .map(|k| {
            let step = CURRENT_STEP + k;
            lights
                .get(step)?
                .iter()
                .filter_map(|signal| {
                    let stop = matches!(signal.state, SignalState::Stop | SignalState::ArrowStop);
                    if !stop || !route.contains(&signal.lane_id) {
                        return None;
                    }
                    let point = scenario.map.stop_point(signal)?;
                    let (gap, s) = path.project(point);
                    (gap <= MATCH_M).then_some(s)
                })
                .min_by(f64::total_cmp)
        })
        .collect()
}

/// Positions at the 80 future steps walking `path` from its start at `v0` with
/// acceleration `accel`, speed within [0, cap]; `stops[k]`: an arc length not to pass at
/// step k (a red signal ahead).
pub(super) fn walk(path: &Path, v0: f64, accel: f64, stops: Option<&[Option<f64>]>) -> Vec<Point> {
    let dt = 1.0 / STEP_HZ;
    let cap = SPEED_CAP_MPS.max(v0);
    let (mut s, mut v) = (0.0, v0);
    let mut waited = false;
    (0..FUTURE_STEPS)
        .map(|k| {
            let mut a = accel;
            if waited {
                a = a.max(SIGNAL_START_MPS2);
            }
            let mut next = (v + a * dt).clamp(0.0, cap);
            let mut hold = None;
            if let Some(stop) = stops.and_then(|s| s[k]) {
                let room = stop - s;
                if room >= -0.5 {
                    // Brake so as to stand at the stop point, never past it.
                    let room = room.max(0.0);
                    let limit = (2.0 * SIGNAL_DECEL_MPS2 * room)
                        .sqrt()
                        .min((2.0 * room / dt - v).max(0.0));
                    if next > limit {
                        next = limit;
                        waited = true;
                        hold = Some(stop.max(s));
                    }
                }
            }
            s += 0.5 * (v + next) * dt;
            if let Some(stop) = hold {
                s = s.min(stop);
            }
            v = next;
            path.position(s)
        })
        .collect()
}

/// The K joint pairs of `method` for one scenario (a scenario with a future).
pub fn predict(scenario: &Scenario, method: CeilingMethod) -> Result<PredictionRecord, EvalError> {
    let cv = constant_velocity(scenario)?;
    if method == CeilingMethod::ConstantVelocity {
        return Ok(cv);
    }
    let tracks = pair_tracks(scenario)?;
    // Per agent: a path, and the signal stops on it (for (e)); an agent on no lane keeps
    // the constant-velocity line for the route methods.
    let per_agent: Vec<(Option<Path>, Option<Vec<Option<f64>>>)> = tracks
        .iter()
        .map(|t| match method {
            CeilingMethod::OraclePathProfiles => (Some(oracle_path(t)), None),
            _ => match oracle_route(scenario, t) {
                Some((path, ids)) => {
                    let stops = (method == CeilingMethod::OracleRouteSignals)
                        .then(|| stop_limits(scenario, &path, &ids));
                    (Some(path), stops)
                }
                None => (None, None),
            },
        })
        .collect();
    let cv_lines = cv.pairs[0].trajectories.clone();
    let trajectories = |agent: usize, accel: f64| -> Vec<Point> {
        match &per_agent[agent] {
            (Some(path), stops) => {
                walk(path, tracks[agent].speed(CURRENT_STEP), accel, stops.as_deref())
            }
            (None, _) => cv_lines[agent].clone(),
        }
    };
    let pairs = if method == CeilingMethod::OracleRouteCurrentSpeed {
        vec![ScoredPair {
            score: 1.0,
            trajectories: [trajectories(0, 0.0), trajectories(1, 0.0)],
        }]
    } else {
        let n = PROFILES_MPS2.len();
        (0..n)
            .map(|i| ScoredPair {
                score: 1.0 / n as f64,
                trajectories: [
                    trajectories(0, PROFILES_MPS2[i]),
                    trajectories(1, PROFILES_MPS2[n - 1 - i]),
                ],
            })
            .collect()
    };
    Ok(PredictionRecord { pairs, ..cv })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::LaneSignal;
    use crate::synthetic::{SyntheticConfig, junction_scenario};

    #[test]
    fn walking_a_path_at_constant_speed_and_past_its_end() {
        let path = Path::new(vec![[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]);
        assert_eq!(path.position(5.0), [5.0, 0.0]);
        assert_eq!(path.position(15.0), [10.0, 5.0]);
        assert_eq!(
            path.position(30.0),
            [10.0, 20.0],
            "straight on past the end"
        );
        let track = walk(&path, 2.0, 0.0, None);
        assert_eq!(track.len(), FUTURE_STEPS);
        assert!(
            (track[9][0] - 2.0).abs() < 1e-9,
            "1 s at 2 m/s: {:?}",
            track[9]
        );
        let braking = walk(&path, 2.0, -3.0, None);
        assert!(
            braking.windows(2).skip(10).all(|w| w[0] == w[1]),
            "stands once stopped"
        );
    }

    #[test]
    fn a_red_signal_holds_the_agent_until_it_turns_green() {
        let path = Path::new(vec![[0.0, 0.0], [200.0, 0.0]]);
        // Stop 20 m ahead for the first 4 s.
        let stops: Vec<Option<f64>> = (0..FUTURE_STEPS)
            .map(|k| (k < 40).then_some(20.0))
            .collect();
        let t = walk(&path, 10.0, 0.0, Some(&stops));
        assert!(
            t[..40].iter().all(|p| p[0] <= 20.0 + 1e-9),
            "never passes the red"
        );
        assert!(t[38][0] > 15.0, "waits at the line: {:?}", t[38]);
        assert!(t[79][0] > 30.0, "goes on green: {:?}", t[79]);
    }

    #[test]
    fn every_method_gives_k_pairs_of_full_trajectories() {
        let mut s = junction_scenario(5, &SyntheticConfig::default());
        let lane = s.map.lanes[0].clone();
        s.map.traffic_lights = (0..s.tracks[0].valid.len())
            .map(|_| {
                vec![LaneSignal {
                    lane_id: lane.id,
                    state: SignalState::Stop,
                    stop_point: None,
                }]
            })
            .collect();
        for method in CeilingMethod::ALL {
            let r = predict(&s, method).unwrap();
            let k = match method {
                CeilingMethod::ConstantVelocity | CeilingMethod::OracleRouteCurrentSpeed => 1,
                _ => 6,
            };
            assert_eq!(r.pairs.len(), k, "{method:?}");
            for p in &r.pairs {
                for t in &p.trajectories {
                    assert_eq!(t.len(), FUTURE_STEPS);
                    assert!(t.iter().all(|q| q.iter().all(|v| v.is_finite())));
                }
            }
        }
        // The exact path at the right profile comes close to the truth.
        let truth = s.pair_tracks().unwrap()[0].position(s.tracks[0].valid.len() - 1);
        let r = predict(&s, CeilingMethod::OraclePathProfiles).unwrap();
        let best = r
            .pairs
            .iter()
            .map(|p| distance(*p.trajectories[0].last().unwrap(), truth))
            .fold(f64::INFINITY, f64::min);
        assert!(best < 15.0, "{best}");
    }
}
