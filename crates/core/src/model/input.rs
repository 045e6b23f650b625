//! One scenario → the model inputs of its two agents, each in its own frame and
//! normalised as the weights expect (docs/weights.md). Every backend (burn, the CPU
//! backend, the GPU kernels) packs these arrays and computes nothing else from the
//! scenario.

use crate::features::{self, VECTOR_FEATURES, vector};
use crate::geometry::{Frame, wrap_angle};
use crate::model::config::ModelConfig;
use crate::scenario::{CURRENT_STEP, FUTURE_STEPS, HISTORY_STEPS, STEP_HZ, Scenario, ScenarioError, Track};

/// Features of a candidate end point (a target, or a trajectory's end) at the target
/// and scoring heads: its position (scaled), its offset from the constant-velocity
/// endpoint (in [`TARGET_RELATIVE_UNIT_M`]), and the lengths of both with their
/// squares. A linear layer can then already peak at a distance ("about this far along
/// a lane"), which a function of the coordinates alone cannot.
pub const END_FEATURES: usize = 8;

/// Features of a target at the target head: its [`END_FEATURES`], then its lane's: the
/// direction (unit x, y in the agent frame), 1 when the agent can reach that lane
/// within the horizon (`lanes::reachable`), with `ModelConfig::route_time` the time of
/// the way there at the lanes' speed limits ([`route_time`]), and with
/// `ModelConfig::right_of_way` the junction's rule between that way and the other
/// agent ([`right_of_way`]; `ModelConfig::target_features` counts them). Which way a
/// target's lane runs and whether it leads away from the agent tell a target ahead
/// from one on the opposite carriageway; the time, how far along the way an agent
/// gets; the rule, which of the pair waits where their ways cross.
///
/// The first lane features of a target, which every config has: its lane's direction
/// (unit x, y) and reachability. With `ModelConfig::score_lanes` the score head reads
/// all of a target's lane features too, of the target each trajectory was drawn to.
pub const LANE_FEATURES: usize = 3;
/// Index of the reachability flag in a target's features.
pub const LANE_REACHABLE: usize = END_FEATURES + 2;
pub const TARGET_RELATIVE_UNIT_M: f32 = 10.0;
/// The unit of a target's route time: the horizon, seconds.
pub const ROUTE_TIME_UNIT_S: f64 = FUTURE_STEPS as f64 / STEP_HZ;
/// The route time is clamped to this many horizons either way: a target far behind on
/// the agent's own lane, or beyond a slow lane, is simply out of time.
pub const ROUTE_TIME_MAX: f64 = 4.0;

/// Seconds the way from the agent to a target takes at the speed limits of the lanes
/// it drives (`lanes::routes`, then the target's lane up to the target), in
/// [`ROUTE_TIME_UNIT_S`] and clamped to ±[`ROUTE_TIME_MAX`]; negative for a target
/// behind on the agent's lane; 0 when the target's lane is not reachable or a lane on
/// the way has no limit (the reachability feature tells the first).
pub fn route_time(scenario: &Scenario, ahead: &features::LanesAhead, target: &features::Target) -> f32 {
    let lane = &scenario.map.lanes[target.lane];
    let time = ahead.time_s.get(&target.lane).zip(crate::lanes::time_at_limit(lane, target.along_m));
    time.map_or(0.0, |(to_lane, on_lane)| ((to_lane + on_lane) / ROUTE_TIME_UNIT_S).clamp(-ROUTE_TIME_MAX, ROUTE_TIME_MAX) as f32)
}

/// With `ModelConfig::right_of_way`, a target's lane features end with two flags of
/// the rule at the junction its way drives through first ([`right_of_way`]).
pub const RIGHT_OF_WAY_FEATURES: usize = 2;

/// The junction's rule between the way to a target and the other agent of the pair
/// (`Lane::yields_to`): `[1 when the target's link gives way to a lane the other agent
/// can reach, 1 when a lane the other agent can reach gives way to the target's link]`.
/// The link is the first junction lane of the target's way (`lanes::Route::junction`);
/// the rule names only lanes of the same junction, so the other agent's lanes at other
/// junctions never count. Who of a pair goes first follows this pairwise rule, not a
/// link's own state (docs/training.md, "Who goes first through a turn"). Both 0 before
/// a junction, where the map does not say (WOMD, scenario format 1) and when the
/// agent's link gives way to none of the other's lanes and none to it.
pub fn right_of_way(
    scenario: &Scenario,
    ahead: &features::LanesAhead,
    other: &features::LanesAhead,
    target: &features::Target,
) -> [f32; RIGHT_OF_WAY_FEATURES] {
    let lanes = &scenario.map.lanes;
    let Some(link) = ahead.junction.get(&target.lane).map(|&i| &lanes[i]) else {
        return [0.0; RIGHT_OF_WAY_FEATURES];
    };
    let theirs = || other.driven.keys().map(|&i| &lanes[i]).filter(|l| l.is_junction);
    let gives_way = theirs().any(|l| link.gives_way_to(l));
    let has_way = theirs().any(|l| l.gives_way_to(link));
    [f32::from(u8::from(gives_way)), f32::from(u8::from(has_way))]
}

/// With `ModelConfig::pair_rule`, ψ reads two flags per candidate pair ([`PairRule`]).
pub const PAIR_RULE_FEATURES: usize = 2;

/// The junction's rule between the two agents' ways, per pair of targets, as ψ reads
/// it (`ModelConfig::pair_rule`): each target's link (the first junction lane of the
/// way to it, `lanes::Route::junction`) as an index into its agent's distinct links,
/// and the rule between every link of A and every link of B. A candidate pair (i, j)
/// reads the flags of its two targets' links ([`pair_rule_flags`]). Who of a pair goes
/// first is this relation between the two ways: a left turn gives way to the oncoming
/// straight on, not to the oncoming left turn.
#[derive(Debug, Clone, PartialEq)]
pub struct PairRule {
    /// Per agent, `[T]`: the index of each target's link among the agent's links, −1
    /// for a target before no junction, a fallback target and padding.
    pub target_links: [Vec<f32>; 2],
    /// How many distinct links each agent's targets lead through.
    pub links: [usize; 2],
    /// `[links[0], links[1], PAIR_RULE_FEATURES]`: for A's link k and B's link l,
    /// `[1 when k gives way to l, 1 when l gives way to k]` (`Lane::yields_to`; both 0
    /// where the map does not say, and for links of different junctions).
    pub flags: Vec<f32>,
}

impl PairRule {
    /// The rule between the links of two agents' targets: `links[x][t]` the scenario
    /// lane of agent x's target t's link, `count` targets per agent (padding −1).
    pub fn new(scenario: &Scenario, links: [&[Option<usize>]; 2], count: usize) -> PairRule {
        let mut distinct: [Vec<usize>; 2] = [Vec::new(), Vec::new()];
        let target_links = [0, 1].map(|x| {
            let mut out = vec![-1.0; count];
            for (slot, link) in out.iter_mut().zip(links[x]) {
                if let Some(lane) = *link {
                    let k = distinct[x].iter().position(|&l| l == lane).unwrap_or_else(|| {
                        distinct[x].push(lane);
                        distinct[x].len() - 1
                    });
                    *slot = k as f32;
                }
            }
            out
        });
        let lanes = &scenario.map.lanes;
        let gives_way = |from: usize, to: usize| lanes[from].gives_way_to(&lanes[to]);
        let mut flags = Vec::with_capacity(distinct[0].len() * distinct[1].len() * PAIR_RULE_FEATURES);
        for &k in &distinct[0] {
            for &l in &distinct[1] {
                flags.extend([gives_way(k, l), gives_way(l, k)].map(|f| f32::from(u8::from(f))));
            }
        }
        PairRule {
            target_links,
            links: [distinct[0].len(), distinct[1].len()],
            flags,
        }
    }

    /// The flags of every pair of two agents' candidates, `targets[x]` the target each
    /// of agent x's candidates was drawn to ([`pair_rule_flags`]).
    pub fn flags_of(&self, targets: [&[usize]; 2]) -> Vec<f32> {
        // An index beyond f32's exact integers (`usize::MAX`: not known) reads as none.
        let [a, b] = targets.map(|t| t.iter().map(|&i| u16::try_from(i).map_or(-1.0, f32::from)).collect::<Vec<f32>>());
        pair_rule_flags([&a, &b], [&self.target_links[0], &self.target_links[1]], &self.flags, self.links)
    }
}

/// The rule's flags of every candidate pair: `targets[x]` `[N]` the target index of
/// each of agent x's candidates (as f32; negative for none), `target_links` and
/// `flags` one pair's [`PairRule`] with its link tables padded to `links` → `[N, N,
/// PAIR_RULE_FEATURES]`, pair (i, j) at i·N + j; 0 for a candidate without a link.
/// The CPU reference of `pair_rule.wgsl`.
pub fn pair_rule_flags(targets: [&[f32]; 2], target_links: [&[f32]; 2], flags: &[f32], links: [usize; 2]) -> Vec<f32> {
    let link = |x: usize, t: f32| -> Option<usize> {
        let slot = *target_links[x].get(usize::try_from(t as i64).ok()?)?;
        (slot >= 0.0).then_some(slot as usize).filter(|&k| k < links[x])
    };
    let mut out = Vec::with_capacity(targets[0].len() * targets[1].len() * PAIR_RULE_FEATURES);
    for &ti in targets[0] {
        for &tj in targets[1] {
            match (link(0, ti), link(1, tj)) {
                (Some(k), Some(l)) => {
                    let at = (k * links[1] + l) * PAIR_RULE_FEATURES;
                    out.extend_from_slice(&flags[at..at + PAIR_RULE_FEATURES]);
                }
                _ => out.extend([0.0; PAIR_RULE_FEATURES]),
            }
        }
    }
    out
}

/// The agent's own state now (see [`agent_state`]).
pub const STATE_FEATURES: usize = 6;
/// The unit of the state's velocities, m/s.
const STATE_SPEED_UNIT: f32 = 10.0;

/// Spacing of the fallback targets laid along the agent's heading (see [`AgentInput`]).
const FALLBACK_TARGET_SPACING_M: f32 = 2.0;

/// One agent's inputs in its own frame, ready for the layers.
///
/// Targets: the lane targets of `features::targets`; when the lanes give fewer than M,
/// the rest are laid along the agent's heading every 2 m from its position, so target
/// selection always has M real candidates (an agent off the map still moves). Real
/// targets and real vectors come first; padding is zero and masked.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentInput {
    pub track_id: i64,
    pub frame: Frame,
    /// `[P, V, VECTOR_FEATURES]`: start ÷ `coordinate_scale`, displacement (end − start)
    /// in metres, flags and time as they are.
    pub vectors: Vec<f32>,
    /// `[P, V]`.
    pub vector_mask: Vec<bool>,
    /// `[T, 2]`, ÷ `coordinate_scale`.
    pub targets: Vec<f32>,
    /// `[T, ModelConfig::target_features]` (see [`LANE_FEATURES`]).
    pub target_features: Vec<f32>,
    /// `[T]`.
    pub target_mask: Vec<bool>,
    /// Where constant velocity would put the agent at the last future step, metres.
    pub constant_velocity_end: [f32; 2],
    /// [`agent_state`].
    pub state: [f32; STATE_FEATURES],
    /// Length and width of the agent's box at the current step, metres.
    pub size: [f32; 2],
    /// Ground truth, when the scenario has a future.
    pub truth: Option<Truth>,
}

/// An agent's future in its frame (training and evaluation).
#[derive(Debug, Clone, PartialEq)]
pub struct Truth {
    /// `[FUTURE_STEPS, 2]`, metres; zero where invalid.
    pub future: Vec<f32>,
    /// `[FUTURE_STEPS]`.
    pub valid: Vec<bool>,
    /// The last valid future position, metres.
    pub endpoint: [f32; 2],
    /// The target nearest to the endpoint (the target-classification label).
    pub label: usize,
}

impl Truth {
    /// `future` as `[FUTURE_STEPS]` points.
    pub fn future_points(&self) -> Vec<[f32; 2]> {
        self.future.chunks_exact(2).map(|p| [p[0], p[1]]).collect()
    }

    /// The heading of the last whole second of the future (both ends valid) off the
    /// heading now, radians, left positive; None without one.
    pub fn last_second_heading(&self) -> Option<f32> {
        self.last_second().map(|d| d[1].atan2(d[0]))
    }

    /// Where the last whole second of the future (both ends valid) goes, metres in the
    /// agent's frame; None without one.
    pub fn last_second(&self) -> Option<[f32; 2]> {
        let second = STEP_HZ as usize;
        let valid = |k: usize| self.valid.get(k).copied().unwrap_or(false);
        let k = (0..self.valid.len().saturating_sub(second)).rev().find(|&k| valid(k) && valid(k + second))?;
        let (a, b) = (&self.future[2 * k..2 * k + 2], &self.future[2 * (k + second)..2 * (k + second) + 2]);
        Some([b[0] - a[0], b[1] - a[1]])
    }
}

/// Both agents of a scenario's interactive pair.
#[derive(Debug, Clone, PartialEq)]
pub struct PairInput {
    pub scenario_id: String,
    pub agents: [AgentInput; 2],
    /// With `ModelConfig::pair_rule`, the junction's rule between the two agents' ways.
    pub rule: Option<PairRule>,
}

/// What can stop a scenario from becoming model inputs.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InputError {
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
}

impl PairInput {
    pub fn new(scenario: &Scenario, config: &ModelConfig) -> Result<PairInput, InputError> {
        let [a, b] = scenario.interactive_pair;
        // One search of each agent's lanes ahead serves both agents' inputs.
        let (ahead_a, ahead_b) = (features::lanes_ahead(scenario, a)?, features::lanes_ahead(scenario, b)?);
        let other = |ahead| config.right_of_way.then_some(ahead);
        let (input_a, links_a) = AgentInput::given(scenario, a, config, &ahead_a, other(&ahead_b))?;
        let (input_b, links_b) = AgentInput::given(scenario, b, config, &ahead_b, other(&ahead_a))?;
        // ψ reads the rule, and so does the selection that respects it.
        let rule = (config.pair_rule || config.selection.respect_right_of_way)
            .then(|| PairRule::new(scenario, [&links_a, &links_b], config.features.targets.count));
        Ok(PairInput {
            scenario_id: scenario.scenario_id.clone(),
            agents: [input_a, input_b],
            rule,
        })
    }

    pub fn has_truth(&self) -> bool {
        self.agents.iter().all(|a| a.truth.is_some())
    }
}

impl AgentInput {
    pub fn new(scenario: &Scenario, agent: i64, config: &ModelConfig) -> Result<AgentInput, InputError> {
        // One search of the lanes ahead serves the route-first polylines and the
        // targets' reachability; the other agent's, the right of way.
        let ahead = features::lanes_ahead(scenario, agent)?;
        let other = if config.right_of_way {
            let partner = scenario.interactive_pair.iter().copied().find(|&id| id != agent).unwrap_or(agent);
            Some(features::lanes_ahead(scenario, partner)?)
        } else {
            None
        };
        Ok(Self::given(scenario, agent, config, &ahead, other.as_ref())?.0)
    }

    /// [`AgentInput::new`] with the agent's lanes ahead already found, and the other
    /// agent's where `config.right_of_way` reads them; with the link of each of its
    /// lane targets (the first junction lane of the way to it, if any), which
    /// [`PairRule`] reads.
    fn given(
        scenario: &Scenario,
        agent: i64,
        config: &ModelConfig,
        ahead: &features::LanesAhead,
        other: Option<&features::LanesAhead>,
    ) -> Result<(AgentInput, Vec<Option<usize>>), InputError> {
        let frame = features::agent_frame(scenario, agent)?;
        let track = scenario
            .track(agent)
            .ok_or(ScenarioError::PairTrackMissing { track_id: agent })?;
        let scale = config.coordinate_scale;
        let polylines = features::polylines_given(scenario, agent, &config.features, ahead)?;
        let mut vectors = polylines.features;
        for v in vectors.chunks_exact_mut(VECTOR_FEATURES) {
            let (dx, dy) = (v[vector::END_X] - v[vector::START_X], v[vector::END_Y] - v[vector::START_Y]);
            v[vector::START_X] /= scale;
            v[vector::START_Y] /= scale;
            v[vector::END_X] = dx;
            v[vector::END_Y] = dy;
        }

        let count = config.features.targets.count;
        let lane_targets = features::targets(scenario, agent, &config.features.targets)?;
        // [direction x, direction y, reachable] per target, then the time of the way
        // and the right of way where the config has them; the fallback targets run
        // along the agent's heading, on no lane, all else 0.
        let lane_width = config.lane_features();
        let mut lane_features: Vec<Vec<f32>> = lane_targets
            .iter()
            .map(|t| {
                let reachable = f32::from(u8::from(ahead.driven.contains_key(&t.lane)));
                let mut lane = vec![t.direction[0], t.direction[1], reachable];
                if config.route_time {
                    lane.push(route_time(scenario, ahead, t));
                }
                if let Some(other) = other {
                    lane.extend(right_of_way(scenario, ahead, other, t));
                }
                lane
            })
            .collect();
        let mut points: Vec<[f32; 2]> = lane_targets.iter().map(|t| t.point).collect();
        let mut k = 0;
        while points.len() < config.m.min(count) {
            points.push([k as f32 * FALLBACK_TARGET_SPACING_M, 0.0]);
            let mut lane = vec![0.0; lane_width];
            lane[0] = 1.0;
            lane_features.push(lane);
            k += 1;
        }
        let mut targets = vec![0.0; count * 2];
        for (i, t) in points.iter().enumerate() {
            targets[2 * i] = t[0] / scale;
            targets[2 * i + 1] = t[1] / scale;
        }
        let mut target_mask = vec![false; count];
        target_mask[..points.len()].fill(true);

        let seconds = FUTURE_STEPS as f64 / STEP_HZ;
        let now = track.position(CURRENT_STEP);
        let end = frame.to_local([
            now[0] + f64::from(track.vx[CURRENT_STEP]) * seconds,
            now[1] + f64::from(track.vy[CURRENT_STEP]) * seconds,
        ]);
        let constant_velocity_end = [end[0] as f32, end[1] as f32];
        let ends = point_features(&targets, constant_velocity_end, scale);
        let width = config.target_features();
        let mut target_features = vec![0.0; count * width];
        for (i, lane) in lane_features.iter().enumerate() {
            let f = &mut target_features[i * width..(i + 1) * width];
            f[..END_FEATURES].copy_from_slice(&ends[i * END_FEATURES..(i + 1) * END_FEATURES]);
            f[END_FEATURES..].copy_from_slice(lane);
        }
        let truth = if scenario.has_future { truth(track, &frame, &points) } else { None };
        let links = lane_targets.iter().map(|t| ahead.junction.get(&t.lane).copied()).collect();
        let input = AgentInput {
            track_id: agent,
            state: agent_state(track, &frame),
            size: [track.length[CURRENT_STEP], track.width[CURRENT_STEP]],
            frame,
            vectors,
            vector_mask: polylines.vector_mask,
            targets,
            target_features,
            target_mask,
            constant_velocity_end,
            truth,
        };
        Ok((input, links))
    }

    /// Number of real targets (they come first).
    pub fn target_count(&self) -> usize {
        self.target_mask.iter().take_while(|&&m| m).count()
    }
}

/// What an agent's true future does, from its speed now and its path: classes a
/// ranking gets right or wrong for different reasons (when a waiting agent starts
/// hangs on a signal's next phase or on a gap in the cross traffic, which the inputs
/// show only in part).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
pub enum Motion {
    /// Slower than [`STOPPED_SPEED`] now, and moves less than [`MOVED_M`] in the future.
    StaysStopped,
    /// Slower than [`STOPPED_SPEED`] now, and moves on.
    Starts,
    /// Moving now, and some second of its future covers less than [`STOPPED_SPEED`] · 1 s.
    Stops,
    /// Moving throughout, and its last second heads more than [`TURN_RAD`] off its heading now.
    Turns,
    /// Moving throughout, about along its heading now.
    Straight,
}

impl Motion {
    pub const ALL: [Motion; 5] = [Motion::StaysStopped, Motion::Starts, Motion::Stops, Motion::Turns, Motion::Straight];

    pub fn name(self) -> &'static str {
        match self {
            Motion::StaysStopped => "stays stopped",
            Motion::Starts => "starts",
            Motion::Stops => "stops",
            Motion::Turns => "turns",
            Motion::Straight => "straight on",
        }
    }

    /// The class of a future in the agent's frame (origin where it is now, x along its
    /// heading), `speed` its speed now in m/s.
    pub fn of(speed: f32, truth: &Truth) -> Motion {
        let points = truth.future_points();
        let valid = |k: usize| truth.valid.get(k).copied().unwrap_or(false);
        let norm = |p: [f32; 2]| p[0].hypot(p[1]);
        if speed < STOPPED_SPEED {
            return if norm(truth.endpoint) < MOVED_M { Motion::StaysStopped } else { Motion::Starts };
        }
        let second = STEP_HZ as usize;
        let seconds = || (0..points.len().saturating_sub(second)).filter(move |&k| valid(k) && valid(k + second));
        let covered = |k: usize| norm([points[k + second][0] - points[k][0], points[k + second][1] - points[k][1]]);
        if seconds().any(|k| covered(k) < STOPPED_SPEED) {
            return Motion::Stops;
        }
        match truth.last_second_heading() {
            Some(heading) if heading.abs() > TURN_RAD => Motion::Turns,
            _ => Motion::Straight,
        }
    }
}

/// Below this speed, m/s, an agent counts as stopped.
pub const STOPPED_SPEED: f32 = 0.5;
/// A stopped agent that moves at least this far, m, has started.
pub const MOVED_M: f32 = 2.0;
/// 30°: a last second heading further off the heading now is a turn.
pub const TURN_RAD: f32 = std::f32::consts::FRAC_PI_6;

/// The agent's future, when it has a valid step (a replay near the end of a scene has
/// none: it is predicted, not trained on).
fn truth(track: &Track, frame: &Frame, targets: &[[f32; 2]]) -> Option<Truth> {
    let mut future = vec![0.0; FUTURE_STEPS * 2];
    let mut valid = vec![false; FUTURE_STEPS];
    let mut endpoint = None;
    for t in 0..FUTURE_STEPS {
        let step = HISTORY_STEPS + t;
        if track.is_valid_at(step) {
            let p = frame.to_local(track.position(step));
            let p = [p[0] as f32, p[1] as f32];
            future[2 * t..2 * t + 2].copy_from_slice(&p);
            valid[t] = true;
            endpoint = Some(p);
        }
    }
    let endpoint = endpoint?;
    Some(Truth {
        future,
        valid,
        endpoint,
        label: nearest(targets, endpoint),
    })
}

/// The agent's state now, in its frame, each feature near unit scale: velocity (x, y)
/// in 10 m/s, the change of speed over the last second in 10 m/s, the change of
/// heading over it in radians, length / 5 m, width / 2 m. The history vectors carry
/// the same information; this gives it to the heads directly.
pub fn agent_state(track: &Track, frame: &Frame) -> [f32; STATE_FEATURES] {
    let now = CURRENT_STEP;
    let o = frame.origin;
    let v = frame.to_local([o[0] + f64::from(track.vx[now]), o[1] + f64::from(track.vy[now])]);
    let earliest = (0..now).find(|&k| track.is_valid_at(k)).unwrap_or(now);
    let speed = |k: usize| track.vx[k].hypot(track.vy[k]);
    let (dv, dh) = if earliest < now {
        (
            speed(now) - speed(earliest),
            wrap_angle(f64::from(track.heading[now] - track.heading[earliest])) as f32,
        )
    } else {
        (0.0, 0.0)
    };
    [
        v[0] as f32 / STATE_SPEED_UNIT,
        v[1] as f32 / STATE_SPEED_UNIT,
        dv / STATE_SPEED_UNIT,
        dh,
        track.length[now] / 5.0,
        track.width[now] / 2.0,
    ]
}

/// The agent's speed now, m/s, from its [`agent_state`].
pub fn state_speed(state: &[f32; STATE_FEATURES]) -> f32 {
    STATE_SPEED_UNIT * state[0].hypot(state[1])
}

fn nearest(targets: &[[f32; 2]], p: [f32; 2]) -> usize {
    let d = |t: &[f32; 2]| (t[0] - p[0]).powi(2) + (t[1] - p[1]).powi(2);
    (0..targets.len())
        .min_by(|&i, &j| d(&targets[i]).total_cmp(&d(&targets[j])))
        .unwrap_or(0)
}

/// The features of end points (targets, or the ends of trajectories) the target and
/// scoring heads read: `points` `[R, 2]` ÷ `scale`, the constant-velocity endpoint in
/// metres → `[R, END_FEATURES]` (see [`END_FEATURES`]).
pub fn point_features(points: &[f32], constant_velocity_end: [f32; 2], scale: f32) -> Vec<f32> {
    let mut out = Vec::with_capacity(points.len() / 2 * END_FEATURES);
    for p in points.chunks_exact(2) {
        let rx = (p[0] * scale - constant_velocity_end[0]) / TARGET_RELATIVE_UNIT_M;
        let ry = (p[1] * scale - constant_velocity_end[1]) / TARGET_RELATIVE_UNIT_M;
        let r = (rx * rx + ry * ry).sqrt();
        let a = (p[0] * p[0] + p[1] * p[1]).sqrt();
        out.extend_from_slice(&[p[0], p[1], rx, ry, r, r * r, a, a * a]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{SyntheticConfig, junction_scenario};

    /// A future of `steps` points at 10 Hz along `path(t)`, t in seconds.
    fn future(steps: usize, path: impl Fn(f32) -> [f32; 2]) -> Truth {
        let points: Vec<[f32; 2]> = (1..=steps).map(|k| path(k as f32 / 10.0)).collect();
        Truth { future: points.iter().flatten().copied().collect(), valid: vec![true; steps], endpoint: points[steps - 1], label: 0 }
    }

    #[test]
    fn motion_classes_follow_the_speed_now_and_the_path() {
        assert_eq!(Motion::of(0.1, &future(80, |t| [0.1 * t, 0.0])), Motion::StaysStopped);
        assert_eq!(Motion::of(0.1, &future(80, |t| [0.5 * t * t, 0.0])), Motion::Starts);
        // Brakes from 10 m/s to a halt at 5 s and waits.
        let braking = |t: f32| [if t < 5.0 { 10.0 * t - t * t } else { 25.0 }, 0.0];
        assert_eq!(Motion::of(10.0, &future(80, braking)), Motion::Stops);
        assert_eq!(Motion::of(10.0, &future(80, |t| [10.0 * t, 0.0])), Motion::Straight);
        // A quarter circle of radius 20 m at 5 m/s: heading 90° off at the end.
        let turn = |t: f32| {
            let a = (5.0 * t / 20.0).min(std::f32::consts::FRAC_PI_2);
            [20.0 * a.sin(), 20.0 - 20.0 * a.cos()]
        };
        assert_eq!(Motion::of(5.0, &future(60, turn)), Motion::Turns);
        // A future without a whole valid second is not a turn nor a stop.
        assert_eq!(Motion::of(5.0, &future(5, |t| [5.0 * t, 5.0 * t])), Motion::Straight);
    }

    #[test]
    fn inputs_are_normalised_and_padding_is_zero() {
        let s = junction_scenario(3, &SyntheticConfig::default());
        let config = ModelConfig::default();
        let pair = PairInput::new(&s, &config).unwrap();
        let a = &pair.agents[0];
        assert!(pair.has_truth());
        let t = a.target_count();
        assert!(t >= config.m && t <= config.features.targets.count);
        assert!(a.target_mask[..t].iter().all(|&m| m) && a.target_mask[t..].iter().all(|&m| !m));
        assert!(a.targets[2 * t..].iter().all(|&x| x == 0.0));
        assert!(a.target_features[t * config.target_features()..].iter().all(|&x| x == 0.0));
        // The last history vector of the agent ends at the origin: start ≈ −displacement.
        let v = &a.vectors[(config.features.max_vectors - 1) * VECTOR_FEATURES..][..VECTOR_FEATURES];
        assert_eq!(v[vector::IS_AGENT], 1.0);
        let scale = config.coordinate_scale;
        assert!((v[0] * scale + v[2]).abs() < 1e-3 && (v[1] * scale + v[3]).abs() < 1e-3, "{v:?}");
    }

    /// The lane vectors of agent 0 that carry `slot`.
    fn lane_vectors_with(a: &AgentInput, slot: usize) -> usize {
        a.vectors
            .chunks_exact(VECTOR_FEATURES)
            .zip(&a.vector_mask)
            .filter(|(v, m)| **m && v[vector::IS_OBJECT] == 0.0 && v[slot] == 1.0)
            .count()
    }

    #[test]
    fn signals_now_and_stop_signs_reach_the_lanes_and_later_states_do_not() {
        use crate::scenario::{LaneSignal, SignalState, StopLine};
        let mut s = junction_scenario(3, &SyntheticConfig::default());
        let config = ModelConfig::default();
        let steps = s.tracks[0].valid.len();
        let lanes: Vec<i64> = s.map.lanes.iter().map(|l| l.id).collect();
        s.map.traffic_lights = (0..steps)
            .map(|_| lanes.iter().map(|&id| LaneSignal { lane_id: id, state: SignalState::Go, stop_point: None }).collect())
            .collect();
        s.map.stop_lines = vec![StopLine { id: 900, lane_ids: vec![lanes[0]], points: vec![s.map.lanes[0].points[0]] }];
        let before = PairInput::new(&s, &config).unwrap();
        let a = &before.agents[0];
        assert!(lane_vectors_with(a, vector::SIGNAL + 2) > 0, "go reaches the lanes");
        assert_eq!(lane_vectors_with(a, vector::SIGNAL), 0);
        // Every future state red, every future position moved: the inputs stay the same
        // but for the truth.
        let mut changed = s.clone();
        for states in &mut changed.map.traffic_lights[CURRENT_STEP + 1..] {
            for state in states.iter_mut() {
                state.state = SignalState::Stop;
            }
        }
        let after = PairInput::new(&changed, &config).unwrap();
        for (x, y) in before.agents.iter().zip(&after.agents) {
            assert_eq!((&x.vectors, &x.target_features, &x.state), (&y.vectors, &y.target_features, &y.state));
        }
        // Red now: the stop slot, not go.
        for state in changed.map.traffic_lights[CURRENT_STEP].iter_mut() {
            state.state = SignalState::Stop;
        }
        let red = PairInput::new(&changed, &config).unwrap();
        assert!(lane_vectors_with(&red.agents[0], vector::SIGNAL) > 0);
        assert_eq!(lane_vectors_with(&red.agents[0], vector::SIGNAL + 2), 0);
        // The stop line marks the lane it names when that lane is kept.
        let kept_stop = lane_vectors_with(a, vector::STOP_SIGN);
        s.map.stop_lines.clear();
        assert_eq!(lane_vectors_with(&PairInput::new(&s, &config).unwrap().agents[0], vector::STOP_SIGN), 0);
        assert!(kept_stop > 0 || lane_vectors_with(&before.agents[1], vector::STOP_SIGN) > 0);
    }

    #[test]
    fn targets_carry_their_lanes_direction_and_reachability() {
        let s = junction_scenario(3, &SyntheticConfig::default());
        let config = ModelConfig::default();
        let a = &PairInput::new(&s, &config).unwrap().agents[0];
        let rows: Vec<&[f32]> = a.target_features.chunks_exact(config.target_features()).take(a.target_count()).collect();
        for f in &rows {
            let (dx, dy) = (f[END_FEATURES], f[END_FEATURES + 1]);
            assert!(((dx * dx + dy * dy).sqrt() - 1.0).abs() < 1e-4, "{f:?}");
            assert!(f[LANE_REACHABLE] == 0.0 || f[LANE_REACHABLE] == 1.0);
        }
        let reachable = rows.iter().filter(|f| f[LANE_REACHABLE] == 1.0).count();
        assert!(reachable > 0 && reachable < rows.len(), "{reachable} of {}", rows.len());
    }

    #[test]
    fn with_route_time_targets_end_with_the_time_of_their_way() {
        let s = junction_scenario(3, &SyntheticConfig::default());
        let plain = ModelConfig::default();
        let config = ModelConfig { route_time: true, ..plain.clone() };
        assert_eq!((plain.target_features(), config.target_features()), (END_FEATURES + 3, END_FEATURES + 4));
        let timed = |s: &Scenario| PairInput::new(s, &config).unwrap().agents[0].clone();
        let (a, without) = (timed(&s), &PairInput::new(&s, &plain).unwrap().agents[0]);
        let (w, t) = (config.target_features(), a.target_count());
        assert_eq!(a.target_features.len(), a.target_mask.len() * w);
        let rows = |x: &AgentInput| -> Vec<Vec<f32>> { x.target_features.chunks_exact(w).take(t).map(<[f32]>::to_vec).collect() };
        // The same features as without, the time appended.
        for (x, y) in rows(&a).iter().zip(without.target_features.chunks_exact(plain.target_features())) {
            assert_eq!(&x[..w - 1], y);
        }
        // The synthetic lanes' limit is 13.89 m/s: a target on a lane the agent cannot
        // reach has no time, one straight ahead on its own lane (x ahead, y ≈ 0, before
        // the junction) the distance ÷ the limit.
        let scale = config.coordinate_scale;
        let mut ahead = 0;
        for (k, f) in rows(&a).iter().enumerate() {
            let (x, y) = (a.targets[2 * k] * scale, a.targets[2 * k + 1] * scale);
            if f[LANE_REACHABLE] == 0.0 {
                assert_eq!(f[w - 1], 0.0, "{f:?}");
            } else if f[END_FEATURES] > 0.999 && y.abs() < 0.5 && x > 0.0 && x < 20.0 {
                let want = f64::from(x) / 13.89 / ROUTE_TIME_UNIT_S;
                assert!((f64::from(f[w - 1]) - want).abs() < 0.02, "{x} m: {} vs {want}", f[w - 1]);
                ahead += 1;
            }
        }
        assert!(ahead > 0, "no target straight ahead on the own lane");
        // Half the limits, twice the times; no limits, no times; the rest stays.
        for (limit, factor) in [(Some(13.89 / 2.0), 2.0), (None, 0.0)] {
            let mut slowed = s.clone();
            slowed.map.lanes.iter_mut().for_each(|l| l.speed_limit_mps = limit);
            let b = timed(&slowed);
            assert_eq!(b.targets, a.targets);
            for (x, y) in rows(&b).iter().zip(rows(&a)) {
                assert_eq!(&x[..w - 1], &y[..w - 1]);
                let want = (y[w - 1] * factor).clamp(-ROUTE_TIME_MAX as f32, ROUTE_TIME_MAX as f32);
                assert!((x[w - 1] - want).abs() < 1e-4, "{} vs {want}", x[w - 1]);
            }
        }
    }

    #[test]
    fn with_the_right_of_way_targets_end_with_the_rule_between_their_link_and_the_other_agent() {
        // Agent A (track 1) turns left from arm 0 (link 1003); B comes from arm 2 or 3.
        // A's left turn gives way to B's straight on (1020) and to B's crossing (1031);
        // every other link gives way to none.
        let plain = ModelConfig { route_time: true, ..ModelConfig::default() };
        let config = ModelConfig { right_of_way: true, ..plain.clone() };
        assert_eq!(config.target_features(), plain.target_features() + RIGHT_OF_WAY_FEATURES);
        let (mut gave_way, mut had_way) = (0, 0);
        for seed in 0..6 {
            let mut s = junction_scenario(seed, &SyntheticConfig::default());
            for lane in s.map.lanes.iter_mut().filter(|l| l.is_junction) {
                lane.yields_to = Some(if lane.id == 1003 { vec![1020, 1031] } else { vec![] });
            }
            // B's arm: its inbound lane now (ids 100 + arm).
            let b = s.track(2).unwrap();
            let b_lane = crate::lanes::matching_lane(&s.map.lanes, b.position(CURRENT_STEP), f64::from(b.heading[CURRENT_STEP]));
            let b_from = s.map.lanes[b_lane.unwrap().0].id - 100;
            // The link a lane's way drives through: itself at the junction; the
            // connector from the agent's arm for an exit; none for an inbound lane.
            let link = |from: i64, lane: i64| match lane {
                1000.. => Some(lane),
                200..=299 => Some(1000 + 10 * from + (lane - 200)),
                _ => None,
            };
            let input = PairInput::new(&s, &config).unwrap();
            let without = PairInput::new(&s, &plain).unwrap();
            for (slot, (agent, from)) in [(1, 0), (2, b_from)].into_iter().enumerate() {
                let (a, b) = (&input.agents[slot], &without.agents[slot]);
                let (w, wp) = (config.target_features(), plain.target_features());
                let targets = features::targets(&s, agent, &config.features.targets).unwrap();
                for (k, t) in targets.iter().enumerate() {
                    let f = &a.target_features[k * w..(k + 1) * w];
                    assert_eq!(&f[..wp], &b.target_features[k * wp..(k + 1) * wp], "the rest stays");
                    let lane = s.map.lanes[t.lane].id;
                    // Only targets the agent reaches have a way; a link elsewhere is not its.
                    let reached = f[LANE_REACHABLE] == 1.0;
                    let mine = link(from, lane).filter(|_| reached);
                    let want_gives_way = mine == Some(1003) && (b_from == 2 || b_from == 3);
                    let want_has_way = slot == 1 && matches!(mine, Some(1020 | 1031));
                    assert_eq!(&f[wp..], &[f32::from(u8::from(want_gives_way)), f32::from(u8::from(want_has_way))], "agent {agent}, target on lane {lane}");
                    gave_way += usize::from(want_gives_way);
                    had_way += usize::from(want_has_way);
                }
                // The fallback targets lie on no lane.
                for f in a.target_features.chunks_exact(w).take(a.target_count()).skip(targets.len()) {
                    assert_eq!(&f[wp..], &[0.0, 0.0]);
                }
            }
            // Without the rule in the map (WOMD, format 1), the flags are 0.
            s.map.lanes.iter_mut().for_each(|l| l.yields_to = None);
            let unknown = PairInput::new(&s, &config).unwrap();
            for a in &unknown.agents {
                assert!(a.target_features.chunks_exact(config.target_features()).all(|f| f[plain.target_features()..] == [0.0, 0.0]));
            }
        }
        assert!(gave_way > 0 && had_way > 0, "{gave_way} targets give way, {had_way} have it");
    }

    #[test]
    fn the_pair_rule_holds_the_junction_s_rule_between_the_links_of_every_two_targets() {
        // A (track 1) comes from arm 0, B from arm 2 or 3. A's left turn (1003) gives way
        // to B's straight on (1020) and crossing (1031); B's crossing gives way to A's
        // 1002; every other link gives way to none.
        let config = ModelConfig { pair_rule: true, ..ModelConfig::default() };
        let flag = |f: bool| f32::from(u8::from(f));
        let (mut gives, mut has, mut none) = (0, 0, 0);
        for seed in 0..6 {
            let mut s = junction_scenario(seed, &SyntheticConfig::default());
            for lane in s.map.lanes.iter_mut().filter(|l| l.is_junction) {
                lane.yields_to = Some(match lane.id {
                    1003 => vec![1020, 1031],
                    1031 => vec![1002],
                    _ => vec![],
                });
            }
            let input = PairInput::new(&s, &config).unwrap();
            let plain = PairInput::new(&s, &ModelConfig::default()).unwrap();
            assert_eq!(input.agents, plain.agents, "the agents' own inputs stay");
            assert!(plain.rule.is_none());
            let rule = input.rule.as_ref().unwrap();
            // Each target's link (by lane id) from the agent's lanes ahead.
            let links = [0, 1].map(|x| {
                let id = s.interactive_pair[x];
                let ahead = features::lanes_ahead(&s, id).unwrap();
                let targets = features::targets(&s, id, &config.features.targets).unwrap();
                targets.iter().map(|t| ahead.junction.get(&t.lane).map(|&i| s.map.lanes[i].id)).collect::<Vec<Option<i64>>>()
            });
            for x in 0..2 {
                assert_eq!(rule.target_links[x].len(), config.features.targets.count);
                assert!(rule.target_links[x][links[x].len()..].iter().all(|&v| v == -1.0), "fallback targets and padding");
            }
            for (k, la) in links[0].iter().enumerate().step_by(3) {
                for (l, lb) in links[1].iter().enumerate().step_by(3) {
                    let got = pair_rule_flags([&[k as f32], &[l as f32]], [&rule.target_links[0], &rule.target_links[1]], &rule.flags, rule.links);
                    let want = [*la == Some(1003) && matches!(lb, Some(1020 | 1031)), *la == Some(1002) && *lb == Some(1031)];
                    assert_eq!(got, want.map(flag), "A's target on link {la:?}, B's on {lb:?}");
                    gives += usize::from(want[0]);
                    has += usize::from(want[1]);
                    none += usize::from(la.is_none() || lb.is_none());
                }
            }
            // Without the rule in the map (WOMD, format 1) no pair reads one.
            s.map.lanes.iter_mut().for_each(|l| l.yields_to = None);
            let unknown = PairInput::new(&s, &config).unwrap();
            assert!(unknown.rule.unwrap().flags.iter().all(|&f| f == 0.0));
        }
        assert!(gives > 0 && has > 0 && none > 0, "{gives} pairs give way, {has} have it, {none} lack a link");
    }

    #[test]
    fn pair_rule_flags_read_nothing_for_candidates_without_a_linked_target() {
        // Two links of A's, one of B's: A's link 1 gives way to B's link 0.
        let target_links = [vec![0.0, 1.0, -1.0], vec![0.0, -1.0]];
        let flags = [0.0, 0.0, 1.0, 0.0];
        let got = pair_rule_flags([&[1.0, 2.0, -1.0, 7.0], &[0.0, 1.0]], [&target_links[0], &target_links[1]], &flags, [2, 1]);
        let want = [[1.0, 0.0], [0.0, 0.0], [0.0; 2], [0.0; 2], [0.0; 2], [0.0; 2], [0.0; 2], [0.0; 2]];
        assert_eq!(got, want.concat());
    }

    #[test]
    fn point_features_by_hand() {
        // A point 3 m ahead and 4 m left (scale 10) with constant velocity ending at (3, 14).
        let f = point_features(&[0.3, 0.4], [3.0, 14.0], 10.0);
        let want = [0.3, 0.4, 0.0, -1.0, 1.0, 1.0, 0.5, 0.25];
        for (g, w) in f.iter().zip(want) {
            assert!((g - w).abs() < 1e-6, "{f:?}");
        }
    }
}
