//! Model inputs of one agent, in its own frame: VectorNet polylines and target
//! candidates on lane centerlines. Shared by training and every inference backend.
//!
//! The agent frame has its origin at the agent's position at the current step and +x
//! along its heading (Algorithm 1's coordinate alignment). World positions stay `f64`
//! until they are centred; only then are they narrowed to `f32`.
//!
//! Polylines have fixed caps (`max_polylines` × `max_vectors`) with explicit masks, so
//! every backend sees static shapes: the agent's own history comes first (an agent seen
//! only at the current step: one zero-length vector where it stands), then the other
//! objects' histories and the lane pieces, nearest first.

use crate::geometry::{Frame, distance, resample};
use crate::scenario::{CURRENT_STEP, LaneType, ObjectType, Point, Scenario, ScenarioError, SignalState};
use std::collections::{HashMap, HashSet};

/// Features per vector (see [`vector`] for the layout).
pub const VECTOR_FEATURES: usize = 17;

/// Layout of one vector's features, as [`polylines`] writes them (agent frame, metres;
/// the model input replaces the end with the displacement, docs/weights.md).
///
/// | index | meaning |
/// |---|---|
/// | 0–3 | start x, y, end x, y |
/// | 4 | 1 for an object's history, 0 for a lane piece |
/// | 5–8 | object type one-hot (vehicle, pedestrian, cyclist, other) or lane type one-hot (undefined, freeway, surface street, bike lane) |
/// | 9 | time of the vector's end, seconds relative to now (history: −0.9 … 0; lanes: 0) |
/// | 10 | 1 for the agent itself |
/// | 11 | 1 for the other agent of the pair |
/// | 12 | 1 for a lane inside a junction |
/// | 13–15 | the lane's signal at the current step: stop, caution, go (all 0: no signal or unknown) |
/// | 16 | 1 for a lane a stop line (a stop sign) controls |
pub mod vector {
    pub const START_X: usize = 0;
    pub const START_Y: usize = 1;
    pub const END_X: usize = 2;
    pub const END_Y: usize = 3;
    pub const IS_OBJECT: usize = 4;
    /// First of the four type slots.
    pub const TYPE: usize = 5;
    pub const TIME: usize = 9;
    pub const IS_AGENT: usize = 10;
    pub const IS_OTHER_AGENT: usize = 11;
    pub const IN_JUNCTION: usize = 12;
    /// First of the three signal slots (stop, caution, go).
    pub const SIGNAL: usize = 13;
    pub const STOP_SIGN: usize = 16;
}

/// The signal slot (0 stop, 1 caution, 2 go) of a state; `None` for unknown.
pub fn signal_slot(state: SignalState) -> Option<usize> {
    match state {
        SignalState::Stop | SignalState::ArrowStop | SignalState::FlashingStop => Some(0),
        SignalState::Caution | SignalState::ArrowCaution | SignalState::FlashingCaution => Some(1),
        SignalState::Go | SignalState::ArrowGo => Some(2),
        SignalState::Unknown => None,
    }
}

/// Where targets are sampled: a box in the agent frame and a budget.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetConfig {
    /// At most this many targets.
    pub count: usize,
    /// `[x_min, x_max, y_min, y_max]` in the agent frame, metres (x ahead, y left).
    pub range: [f64; 4],
    /// Lanes within this distance of the agent are sampled.
    pub lane_radius_m: f64,
    /// Targets are never closer together than this along a lane.
    pub min_spacing_m: f64,
}

impl Default for TargetConfig {
    fn default() -> Self {
        TargetConfig {
            count: 1000,
            range: [-60.0, 200.0, -100.0, 100.0],
            lane_radius_m: 200.0,
            min_spacing_m: 1.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeatureConfig {
    pub max_polylines: usize,
    pub max_vectors: usize,
    /// Lane centerlines are resampled to this spacing before being cut into polylines.
    pub lane_spacing_m: f64,
    /// Lanes with a point this close to the agent become polylines.
    pub lane_radius_m: f64,
    /// Objects valid now and this close to the agent become polylines.
    pub object_radius_m: f64,
    pub targets: TargetConfig,
    /// Which polylines the cap keeps (files without the field: `nearest`).
    #[serde(default)]
    pub polyline_selection: PolylineSelection,
}

/// Which polylines `max_polylines` keeps, after the agent's own history.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PolylineSelection {
    /// Objects and lane pieces, nearest first.
    #[default]
    Nearest,
    /// First the partner agent, then the pieces of the lanes the agent can reach within
    /// the horizon (`lanes::reachable`, also beyond `lane_radius_m`), then the other
    /// objects, then the other lane pieces; each class nearest first.
    RouteFirst,
}

impl Default for FeatureConfig {
    fn default() -> Self {
        FeatureConfig {
            max_polylines: 128,
            max_vectors: 10,
            lane_spacing_m: 2.0,
            lane_radius_m: 80.0,
            object_radius_m: 60.0,
            targets: TargetConfig::default(),
            polyline_selection: PolylineSelection::RouteFirst,
        }
    }
}

/// One agent's polylines: `[max_polylines, max_vectors, VECTOR_FEATURES]` values with a
/// `[max_polylines, max_vectors]` vector mask; padding is all zeros and masked out.
#[derive(Debug, Clone, PartialEq)]
pub struct Polylines {
    pub features: Vec<f32>,
    pub vector_mask: Vec<bool>,
    pub max_polylines: usize,
    pub max_vectors: usize,
}

impl Polylines {
    /// Whether polyline `p` holds any vector.
    pub fn is_used(&self, p: usize) -> bool {
        self.vector_mask[p * self.max_vectors..(p + 1) * self.max_vectors]
            .iter()
            .any(|&m| m)
    }

    pub fn used(&self) -> usize {
        (0..self.max_polylines).filter(|&p| self.is_used(p)).count()
    }

    /// Kept polylines that are objects' histories (the rest are lane pieces).
    pub fn object_count(&self) -> usize {
        (0..self.max_polylines)
            .filter(|&p| self.is_used(p) && self.features[p * self.max_vectors * VECTOR_FEATURES + vector::IS_OBJECT] == 1.0)
            .count()
    }

    /// Features of vector `v` of polyline `p`.
    pub fn vector(&self, p: usize, v: usize) -> &[f32] {
        let at = (p * self.max_vectors + v) * VECTOR_FEATURES;
        &self.features[at..at + VECTOR_FEATURES]
    }
}

/// The frame of `agent` at the current step.
pub fn agent_frame(scenario: &Scenario, agent: i64) -> Result<Frame, ScenarioError> {
    let track = scenario
        .track(agent)
        .ok_or(ScenarioError::PairTrackMissing { track_id: agent })?;
    if !track.is_valid_at(CURRENT_STEP) {
        return Err(ScenarioError::PairInvalidAtCurrent { track_id: agent });
    }
    Ok(Frame::of_track(track, CURRENT_STEP))
}

/// A candidate polyline before selection: its vectors and its distance to the agent.
struct Candidate {
    vectors: Vec<[f32; VECTOR_FEATURES]>,
    distance: f64,
    /// Lower ranks are kept first: 0 the agent's own history, then (route-first
    /// selection only) 1 the partner, 2 the reachable lane pieces, 3 the other objects;
    /// 4 everything else.
    rank: u8,
}

fn local(frame: &Frame, p: Point) -> [f32; 2] {
    let q = frame.to_local(p);
    [q[0] as f32, q[1] as f32]
}

fn object_slot(t: ObjectType) -> usize {
    match t {
        ObjectType::Vehicle => 0,
        ObjectType::Pedestrian => 1,
        ObjectType::Cyclist => 2,
        ObjectType::Other => 3,
    }
}

fn lane_slot(t: LaneType) -> usize {
    match t {
        LaneType::Undefined => 0,
        LaneType::Freeway => 1,
        LaneType::SurfaceStreet => 2,
        LaneType::BikeLane => 3,
    }
}

/// VectorNet polylines of `agent` (one of the pair): every nearby object's history and
/// the nearby lanes cut into pieces, nearest kept, the agent's own history first (an
/// agent seen only now: one zero-length vector where it stands).
pub fn polylines(
    scenario: &Scenario,
    agent: i64,
    config: &FeatureConfig,
) -> Result<Polylines, ScenarioError> {
    let ahead = match config.polyline_selection {
        PolylineSelection::RouteFirst => lanes_ahead(scenario, agent)?,
        PolylineSelection::Nearest => LanesAhead::default(),
    };
    polylines_given(scenario, agent, config, &ahead)
}

/// The lanes an agent can reach within its horizon.
#[derive(Debug, Clone, Default)]
pub struct LanesAhead {
    /// Lane index → distance driven to its start (`lanes::reachable`).
    pub driven: HashMap<usize, f64>,
    /// Lane index → seconds the same way takes at its lanes' speed limits
    /// (`lanes::routes`), for the lanes whose way has a limit throughout.
    pub time_s: HashMap<usize, f64>,
    /// Lane index → the first junction lane its way drives through, itself included
    /// (`lanes::Route::junction`), for the lanes whose way reaches a junction.
    pub junction: HashMap<usize, usize>,
    /// How far ahead the lanes matter (`lanes::horizon_reach_m` of the current speed).
    pub reach_m: f64,
}

/// The lanes ahead of `agent` (one of the pair) from where it stands now.
pub fn lanes_ahead(scenario: &Scenario, agent: i64) -> Result<LanesAhead, ScenarioError> {
    let frame = agent_frame(scenario, agent)?;
    let track = scenario
        .track(agent)
        .ok_or(ScenarioError::PairTrackMissing { track_id: agent })?;
    let reach_m = crate::lanes::horizon_reach_m(track.speed(CURRENT_STEP));
    let routes = crate::lanes::routes(&scenario.map.lanes, frame.origin, frame.heading, reach_m);
    Ok(LanesAhead {
        driven: routes.iter().map(|(&lane, r)| (lane, r.driven_m)).collect(),
        time_s: routes.iter().filter_map(|(&lane, r)| Some((lane, r.time_s?))).collect(),
        junction: routes.iter().filter_map(|(&lane, r)| Some((lane, r.junction?))).collect(),
        reach_m,
    })
}

/// [`polylines`] with the lanes ahead already found: route-first selection reads them,
/// nearest-first selection ignores them.
pub fn polylines_given(
    scenario: &Scenario,
    agent: i64,
    config: &FeatureConfig,
    ahead: &LanesAhead,
) -> Result<Polylines, ScenarioError> {
    let frame = agent_frame(scenario, agent)?;
    let partner = scenario
        .interactive_pair
        .iter()
        .copied()
        .find(|&id| id != agent);
    let origin = frame.origin;
    let route_first = config.polyline_selection == PolylineSelection::RouteFirst;
    let mut candidates: Vec<Candidate> = Vec::new();
    for track in &scenario.tracks {
        if !track.is_valid_at(CURRENT_STEP)
            || distance(track.position(CURRENT_STEP), origin) > config.object_radius_m
        {
            continue;
        }
        let object_vector = |a: [f32; 2], b: [f32; 2], k: usize| {
            let mut f = [0f32; VECTOR_FEATURES];
            f[vector::START_X..=vector::END_Y].copy_from_slice(&[a[0], a[1], b[0], b[1]]);
            f[vector::IS_OBJECT] = 1.0;
            f[vector::TYPE + object_slot(track.object_type)] = 1.0;
            f[vector::TIME] = (k as f32 - CURRENT_STEP as f32) / 10.0;
            f[vector::IS_AGENT] = f32::from(u8::from(track.id == agent));
            f[vector::IS_OTHER_AGENT] = f32::from(u8::from(Some(track.id) == partner));
            f
        };
        let mut vectors = Vec::new();
        for k in 1..=CURRENT_STEP {
            if !(track.valid[k - 1] && track.valid[k]) {
                continue;
            }
            let (a, b) = (
                local(&frame, track.position(k - 1)),
                local(&frame, track.position(k)),
            );
            vectors.push(object_vector(a, b, k));
        }
        // An agent seen now but not a step before still heads its polylines: one
        // zero-length vector where it stands, so row 0 is always the agent.
        if track.id == agent && vectors.is_empty() {
            vectors.push(object_vector([0.0, 0.0], [0.0, 0.0], CURRENT_STEP));
        }
        // Vectors beyond the cap: keep the most recent ones.
        let skip = vectors.len().saturating_sub(config.max_vectors);
        if vectors.len() > skip {
            candidates.push(Candidate {
                vectors: vectors.split_off(skip),
                distance: distance(track.position(CURRENT_STEP), origin),
                rank: match () {
                    _ if track.id == agent => 0,
                    _ if route_first && Some(track.id) == partner => 1,
                    _ if route_first => 3,
                    _ => 4,
                },
            });
        }
    }
    // What controls each lane now: its signal's state at the current step (never a
    // later one) and whether a stop line names it.
    let signals: HashMap<i64, usize> = scenario
        .map
        .traffic_lights
        .get(CURRENT_STEP)
        .into_iter()
        .flatten()
        .filter_map(|s| Some((s.lane_id, signal_slot(s.state)?)))
        .collect();
    let stop_signs: HashSet<i64> = scenario.map.stop_lines.iter().flat_map(|s| s.lane_ids.iter().copied()).collect();
    for (li, lane) in scenario.map.lanes.iter().enumerate() {
        let driven = ahead.driven.get(&li).copied().filter(|_| route_first);
        let signal = signals.get(&lane.id).copied();
        let stop_sign = stop_signs.contains(&lane.id);
        if driven.is_none()
            && !lane
                .points
                .iter()
                .any(|&p| distance(p, origin) <= config.lane_radius_m)
        {
            continue;
        }
        let dense = resample(&lane.points, config.lane_spacing_m);
        let mut along = 0.0;
        for piece in dense
            .windows(2)
            .collect::<Vec<_>>()
            .chunks(config.max_vectors.max(1))
        {
            let start = along;
            along += piece.iter().map(|w| distance(w[0], w[1])).sum::<f64>();
            // On the way ahead: the piece ends in front of the agent and starts within
            // the horizon.
            let on_route = driven.is_some_and(|d| d + along >= 0.0 && d + start <= ahead.reach_m);
            let vectors: Vec<[f32; VECTOR_FEATURES]> = piece
                .iter()
                .map(|w| {
                    let (a, b) = (local(&frame, w[0]), local(&frame, w[1]));
                    let mut f = [0f32; VECTOR_FEATURES];
                    f[vector::START_X..=vector::END_Y].copy_from_slice(&[a[0], a[1], b[0], b[1]]);
                    f[vector::TYPE + lane_slot(lane.lane_type)] = 1.0;
                    f[vector::IN_JUNCTION] = f32::from(u8::from(lane.is_junction));
                    if let Some(slot) = signal {
                        f[vector::SIGNAL + slot] = 1.0;
                    }
                    f[vector::STOP_SIGN] = f32::from(u8::from(stop_sign));
                    f
                })
                .collect();
            let near = piece
                .iter()
                .map(|w| distance(w[0], origin).min(distance(w[1], origin)))
                .fold(f64::INFINITY, f64::min);
            if near <= config.lane_radius_m || on_route {
                candidates.push(Candidate {
                    vectors,
                    distance: near,
                    rank: if on_route { 2 } else { 4 },
                });
            }
        }
    }
    // By rank, then nearest first (ties in input order).
    candidates.sort_by(|a, b| a.rank.cmp(&b.rank).then(a.distance.total_cmp(&b.distance)));
    candidates.truncate(config.max_polylines);
    let (p_max, v_max) = (config.max_polylines, config.max_vectors);
    let mut features = vec![0f32; p_max * v_max * VECTOR_FEATURES];
    let mut vector_mask = vec![false; p_max * v_max];
    for (p, c) in candidates.iter().enumerate() {
        for (v, f) in c.vectors.iter().enumerate() {
            let at = (p * v_max + v) * VECTOR_FEATURES;
            features[at..at + VECTOR_FEATURES].copy_from_slice(f);
            vector_mask[p * v_max + v] = true;
        }
    }
    Ok(Polylines {
        features,
        vector_mask,
        max_polylines: p_max,
        max_vectors: v_max,
    })
}

/// A target candidate, in the agent frame: where, the lane's direction there, and
/// which lane (index into the map's lanes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target {
    pub point: [f32; 2],
    /// Unit vector along the lane's driving direction.
    pub direction: [f32; 2],
    pub lane: usize,
    /// Metres along the lane from its first point.
    pub along_m: f64,
}

/// Target candidates of `agent` in its frame: points spread evenly along the lane
/// centerlines within the lane radius and inside the target box, as many as the budget
/// allows (never closer than `min_spacing_m`).
pub fn targets(
    scenario: &Scenario,
    agent: i64,
    config: &TargetConfig,
) -> Result<Vec<Target>, ScenarioError> {
    let frame = agent_frame(scenario, agent)?;
    let [x0, x1, y0, y1] = config.range;
    let inside = |q: Point| q[0] >= x0 && q[0] <= x1 && q[1] >= y0 && q[1] <= y1;
    // Pieces of centerline inside the box, in the agent frame, with their lane and how
    // far along it they start.
    let mut segments: Vec<(Point, Point, usize, f64)> = Vec::new();
    for (li, lane) in scenario.map.lanes.iter().enumerate() {
        if !lane
            .points
            .iter()
            .any(|&p| distance(p, frame.origin) <= config.lane_radius_m)
        {
            continue;
        }
        let mut along = 0.0;
        for w in resample(&lane.points, 1.0).windows(2) {
            let (a, b) = (frame.to_local(w[0]), frame.to_local(w[1]));
            if inside(a) && inside(b) {
                segments.push((a, b, li, along));
            }
            along += distance(w[0], w[1]);
        }
    }
    let total: f64 = segments.iter().map(|(a, b, _, _)| distance(*a, *b)).sum();
    if segments.is_empty() || config.count == 0 {
        return Ok(Vec::new());
    }
    let spacing = (total / config.count as f64).max(config.min_spacing_m);
    let mut out = Vec::with_capacity(config.count);
    // Walk all pieces as one long line, dropping a target every `spacing` metres.
    let mut next = spacing / 2.0;
    let mut walked = 0.0;
    for (a, b, lane, start) in segments {
        let len = distance(a, b);
        let direction = if len > 0.0 {
            [((b[0] - a[0]) / len) as f32, ((b[1] - a[1]) / len) as f32]
        } else {
            [0.0, 0.0]
        };
        while next <= walked + len && out.len() < config.count {
            let t = if len > 0.0 {
                (next - walked) / len
            } else {
                0.0
            };
            out.push(Target {
                point: [
                    (a[0] + (b[0] - a[0]) * t) as f32,
                    (a[1] + (b[1] - a[1]) * t) as f32,
                ],
                direction,
                lane,
                along_m: start + len * t,
            });
            next += spacing;
        }
        walked += len;
    }
    Ok(out)
}

/// Whether the agent's last valid future position lies within `within_m` of a lane
/// vector its polylines keep (`None` without a future): what the map cap leaves of the
/// road ahead.
pub fn endpoint_on_kept_lanes(
    scenario: &Scenario,
    agent: i64,
    polylines: &Polylines,
    within_m: f64,
) -> Option<bool> {
    let track = scenario.track(agent)?;
    if !scenario.has_future {
        return None;
    }
    let last = track.last_valid_step().filter(|&k| k > CURRENT_STEP)?;
    let end = Frame::of_track(track, CURRENT_STEP).to_local(track.position(last));
    let v_max = polylines.max_vectors;
    let covered = (0..polylines.max_polylines * v_max)
        .filter(|&i| polylines.vector_mask[i])
        .map(|i| &polylines.features[i * VECTOR_FEATURES..(i + 1) * VECTOR_FEATURES])
        .filter(|f| f[vector::IS_OBJECT] == 0.0)
        .any(|f| {
            let (a, b) = (
                [f64::from(f[vector::START_X]), f64::from(f[vector::START_Y])],
                [f64::from(f[vector::END_X]), f64::from(f[vector::END_Y])],
            );
            crate::geometry::point_segment(end, a, b) <= within_m
        });
    Some(covered)
}

/// Best-mode displacement: distance from the agent's last valid future position to the
/// nearest target, metres (`None` without a future or without targets).
pub fn best_mode_displacement(
    scenario: &Scenario,
    agent: i64,
    targets: &[[f32; 2]],
) -> Option<f64> {
    let track = scenario.track(agent)?;
    if !scenario.has_future || targets.is_empty() {
        return None;
    }
    let last = track.last_valid_step().filter(|&k| k > CURRENT_STEP)?;
    let frame = Frame::of_track(track, CURRENT_STEP);
    let end = frame.to_local(track.position(last));
    targets
        .iter()
        .map(|t| (f64::from(t[0]) - end[0]).hypot(f64::from(t[1]) - end[1]))
        .reduce(f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{SyntheticConfig, junction_scenario};

    #[test]
    fn polylines_have_fixed_shapes_and_masks() {
        let s = junction_scenario(4, &SyntheticConfig::default());
        let config = FeatureConfig {
            max_polylines: 16,
            max_vectors: 7,
            ..FeatureConfig::default()
        };
        let p = polylines(&s, 1, &config).unwrap();
        assert_eq!(p.features.len(), 16 * 7 * VECTOR_FEATURES);
        assert_eq!(p.vector_mask.len(), 16 * 7);
        assert_eq!(p.used(), 16, "enough lanes around to fill the cap");
        // The agent's own history first: flagged, ending at the origin, at time 0.
        let last = p.vector(0, 6);
        assert_eq!(last[10], 1.0);
        assert!(
            last[2].abs() < 1e-3 && last[3].abs() < 1e-3 && last[9] == 0.0,
            "{last:?}"
        );
        // Padding is zero.
        for pl in 0..16 {
            for v in 0..7 {
                if !p.vector_mask[pl * 7 + v] {
                    assert!(p.vector(pl, v).iter().all(|&x| x == 0.0));
                }
            }
        }
    }

    #[test]
    fn an_endpoint_is_covered_only_by_lane_polylines_that_are_kept() {
        let generous = FeatureConfig {
            max_polylines: 4096,
            lane_radius_m: 1e4,
            ..FeatureConfig::default()
        };
        let only_self = FeatureConfig {
            max_polylines: 1,
            ..FeatureConfig::default()
        };
        let mut covered = 0;
        for seed in 0..10 {
            let s = junction_scenario(seed, &SyntheticConfig::default());
            let agent = s.interactive_pair[0];
            let on = |config: &FeatureConfig| {
                endpoint_on_kept_lanes(&s, agent, &polylines(&s, agent, config).unwrap(), 2.0).unwrap()
            };
            assert!(!on(&only_self), "the agent's own history is no lane");
            covered += usize::from(on(&generous));
        }
        assert!(covered >= 8, "synthetic agents end on their lanes: {covered} of 10");
        let mut no_future = junction_scenario(0, &SyntheticConfig::default());
        no_future.has_future = false;
        let agent = no_future.interactive_pair[0];
        let p = polylines(&no_future, agent, &generous).unwrap();
        assert_eq!(endpoint_on_kept_lanes(&no_future, agent, &p, 2.0), None);
    }

    #[test]
    fn route_first_keeps_the_road_ahead_under_a_tight_cap() {
        let config = |selection| FeatureConfig {
            max_polylines: 12,
            polyline_selection: selection,
            ..FeatureConfig::default()
        };
        let (mut nearest, mut route) = (0, 0);
        for seed in 0..20 {
            let s = junction_scenario(seed, &SyntheticConfig::default());
            for &agent in &s.interactive_pair {
                let on = |selection| {
                    let p = polylines(&s, agent, &config(selection)).unwrap();
                    assert!(p.vector(0, 0)[vector::IS_AGENT] == 1.0, "the agent heads its polylines");
                    usize::from(endpoint_on_kept_lanes(&s, agent, &p, 2.0).unwrap())
                };
                nearest += on(PolylineSelection::Nearest);
                route += on(PolylineSelection::RouteFirst);
            }
        }
        assert!(route > nearest, "route first {route} vs nearest {nearest} of 40");
        // Without a cap that binds, both keep the same set (in another order).
        let s = junction_scenario(1, &SyntheticConfig::default());
        let agent = s.interactive_pair[0];
        let wide = |selection| FeatureConfig {
            max_polylines: 4096,
            polyline_selection: selection,
            ..FeatureConfig::default()
        };
        let n = polylines(&s, agent, &wide(PolylineSelection::Nearest)).unwrap();
        let r = polylines(&s, agent, &wide(PolylineSelection::RouteFirst)).unwrap();
        assert!(r.used() >= n.used());
    }

    #[test]
    fn nearest_polylines_are_kept() {
        let s = junction_scenario(9, &SyntheticConfig::default());
        let small = polylines(
            &s,
            2,
            &FeatureConfig {
                max_polylines: 8,
                ..FeatureConfig::default()
            },
        )
        .unwrap();
        let big = polylines(
            &s,
            2,
            &FeatureConfig {
                max_polylines: 64,
                ..FeatureConfig::default()
            },
        )
        .unwrap();
        // The first 8 polylines of the large cap are exactly the small cap's.
        assert_eq!(&small.features[..], &big.features[..small.features.len()]);
        assert!(big.used() > small.used());
    }

    #[test]
    fn targets_respect_budget_box_and_spacing() {
        let s = junction_scenario(12, &SyntheticConfig::default());
        let config = TargetConfig {
            count: 300,
            range: [-20.0, 80.0, -40.0, 40.0],
            ..TargetConfig::default()
        };
        let t = targets(&s, 1, &config).unwrap();
        assert!(!t.is_empty() && t.len() <= 300, "{}", t.len());
        for target in &t {
            let p = target.point;
            assert!(
                p[0] >= -20.0 && p[0] <= 80.0 && p[1] >= -40.0 && p[1] <= 40.0,
                "{p:?}"
            );
            // The lane's direction, as a unit vector, along the lane it names.
            let [dx, dy] = target.direction;
            assert!(((dx * dx + dy * dy).sqrt() - 1.0).abs() < 1e-4, "{target:?}");
            assert!(target.lane < s.map.lanes.len());
        }
        let few = targets(
            &s,
            1,
            &TargetConfig {
                count: 10,
                ..config.clone()
            },
        )
        .unwrap();
        assert_eq!(few.len(), 10);
        // Targets on the lanes: the GT endpoint of an agent that follows lanes is close.
        let points: Vec<[f32; 2]> = t.iter().map(|t| t.point).collect();
        let bmd = best_mode_displacement(&s, 1, &points).unwrap();
        assert!(bmd < 3.0, "{bmd}");
    }
}
