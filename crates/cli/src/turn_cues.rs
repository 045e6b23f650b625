//! What decides a turn at the junction ahead, and where a model's candidates miss it
//! (`prospect targets`), on the agents that turn at it or go straight on through it:
//! - which cues of what the model sees tell a turn from straight on, and a left turn
//!   from a right one: each cue's AUC, a logistic regression on all of them scored on
//!   folds it was not fitted on, and, for `--model`, the probability the model's N
//!   candidates put on turning and to the left. A scorer can rank a turn no better
//!   than the cues that tell it, so the regression's AUC is about what the inputs
//!   hold, and the model's beside it what the model makes of them;
//! - the candidates by the truth's branch (left, straight on, right): the probability
//!   on it, the rank of its nearest candidate, and that candidate's error across and
//!   along the truth's path, also split by who of the pair goes first;
//! - how fast the agents go through the junction, against the junction lane's limit;
//! - which cues tell that an agent will turn around (those too that slow down or stop
//!   on the way): the same cues and a few of the turnaround connections ahead, and the
//!   probability the model's candidates put on turning around.

use crate::CliError;
use crate::table::Table;
use prospect_core::Scenario;
use prospect_core::features::targets;
use prospect_core::geometry::wrap_angle;
use prospect_core::lanes::{LaneChanges, horizon_reach_m, matching_lane, reachable_with};
use prospect_core::metrics::eval::PredictionRecord;
use prospect_core::model::config::ModelConfig;
use prospect_core::model::input::{AgentInput, LANE_REACHABLE, Motion, ROUTE_TIME_UNIT_S, STOPPED_SPEED, TURN_RAD, state_speed};
use prospect_core::scenario::{CURRENT_STEP, HISTORY_STEPS, Lane, STEP_HZ};
use std::collections::HashMap;

/// The cues, each computed from the history and the map as of now.
pub const CUES: [&str; 13] = [
    "speed now (m/s)",
    "speed change over the last second (m/s)",
    "heading change over the last second (|rad|)",
    "heading change over the last second (rad, left +)",
    "to the junction along the own lane (m)",
    "time to the junction at the speed now (s)",
    "speed over the own lane's limit",
    "offset from the own lane's centre (m, left +)",
    "lanes between the own lane and the road's edge",
    "lanes to the right minus lanes to the left",
    "lanes of the road",
    "turning targets' share of the own lane's",
    "left-turning targets' share of the own lane's turning ones",
];

/// The turnaround cues, beside [`CUES`].
pub const TURNAROUND_CUES: [&str; 3] = [
    "turning-around targets' share of the own lane's",
    "a turnaround connection on the own lane's way (1, else 0)",
    "to the nearest turnaround connection along the own lane (m)",
];

/// A last second heading further off the heading now than this, radians (143°), is a
/// turnaround (as `tools/turnarounds.py` counts them).
pub const TURNED_AROUND_RAD: f64 = 2.5;
/// A last second shorter than this, metres, has no direction.
pub const LAST_SECOND_MOVES_M: f64 = 1.0;

/// One agent that moves now with a junction ahead on its own lane, and turns at it,
/// goes straight on through it, or slows to a stop on the way (`Motion`).
#[derive(Debug, Clone)]
pub struct TurnSample {
    pub scenario: usize,
    pub slot: usize,
    pub network: String,
    pub motion: Motion,
    /// `motion` is `Motion::Turns`.
    pub turns: bool,
    /// Its last second (moving at least [`LAST_SECOND_MOVES_M`]) heads more than
    /// [`TURNED_AROUND_RAD`] off its heading now.
    pub turns_around: bool,
    /// A turn to the left (its last second heads left of its heading now).
    pub left: bool,
    /// Where it is at its last valid future step, in its frame, metres.
    pub endpoint: [f64; 2],
    /// Its valid future positions, in its frame: the path the endpoint errors are
    /// split against.
    pub path: Vec<[f64; 2]>,
    /// Whether it reaches the place where the two agents' futures meet before the
    /// other agent does.
    pub order: Order,
    /// Its speed now and its mean speed over its future, m/s.
    pub speed_now: f64,
    pub future_speed: f64,
    /// The speed limit of the junction lane its future drives through (of those its own
    /// lane leads to, the one lying nearest its path: within [`ON_PATH_M`] on average),
    /// m/s; NaN where none lies on its path or the map gives no limit.
    pub junction_limit: f64,
    /// The route time of the target nearest its endpoint (`model::input::route_time`):
    /// seconds the way there takes at the lanes' speed limits; NaN where that target's
    /// lane is not reachable or has no time.
    pub endpoint_route_time_s: f64,
    /// [`CUES`]; NaN where the map does not tell (a lane without a speed limit).
    pub cues: [f64; CUES.len()],
    /// [`TURNAROUND_CUES`]; the distance NaN where no turnaround connection lies ahead.
    pub turnaround_cues: [f64; TURNAROUND_CUES.len()],
}

impl TurnSample {
    /// Whether it turns at the junction or goes straight on through it: the agents of
    /// the turn's questions.
    pub fn turns_or_goes_straight(&self) -> bool {
        matches!(self.motion, Motion::Turns | Motion::Straight)
    }

    /// The cues a question reads: [`CUES`], and with `turnaround` [`TURNAROUND_CUES`].
    fn read(&self, turnaround: bool) -> Vec<f64> {
        let more: &[f64] = if turnaround { &self.turnaround_cues } else { &[] };
        self.cues.iter().chain(more).copied().collect()
    }
}

/// The names of [`TurnSample::read`]'s cues.
fn cue_names(turnaround: bool) -> Vec<&'static str> {
    let more: &[&str] = if turnaround { &TURNAROUND_CUES } else { &[] };
    CUES.iter().chain(more).copied().collect()
}

/// How near, on average, a junction lane's points lie to an agent's future path for
/// the agent to have driven it, metres.
pub const ON_PATH_M: f64 = 1.5;

/// The agents of `scenarios` that turn, go straight on or stop (`Motion`) and whose own
/// lane leads to a junction within the reach of their 8 s.
pub fn samples(scenarios: &[Scenario]) -> Result<Vec<TurnSample>, CliError> {
    // The default config's inputs, the route time appended to the targets' features.
    let config = ModelConfig { route_time: true, ..ModelConfig::default() };
    let width = config.target_features();
    let mut out = Vec::new();
    for (index, s) in scenarios.iter().enumerate() {
        let index_of: HashMap<i64, usize> = s.map.lanes.iter().enumerate().map(|(i, l)| (l.id, i)).collect();
        for (slot, &agent) in s.interactive_pair.iter().enumerate() {
            let input = AgentInput::new(s, agent, &config)?;
            let Some(truth) = &input.truth else { continue };
            let speed = state_speed(&input.state);
            let motion = Motion::of(speed, truth);
            if !matches!(motion, Motion::Turns | Motion::Straight | Motion::Stops) {
                continue;
            }
            let turns = motion == Motion::Turns;
            let left = turns && truth.last_second_heading().is_some_and(|h| h > 0.0);
            let turns_around = truth.last_second().is_some_and(|d| heads_back(d.map(f64::from)));
            let lanes = &s.map.lanes;
            let (origin, heading) = (input.frame.origin, input.frame.heading);
            let speed = f64::from(speed);
            // The reach of the targets' reachable feature (`features::lanes_ahead`).
            let track = s.track(agent).ok_or(prospect_core::ScenarioError::PairTrackMissing { track_id: agent })?;
            let reach_m = horizon_reach_m(track.speed(CURRENT_STEP));
            let own = reachable_with(lanes, origin, heading, reach_m, LaneChanges::AfterFirstJunction);
            let Some(to_junction) = own
                .iter()
                .filter(|&(&lane, _)| lanes[lane].is_junction)
                .map(|(_, &driven)| driven.max(0.0))
                .min_by(f64::total_cmp)
            else {
                continue;
            };
            let Some((lane, segment)) = matching_lane(lanes, origin, heading) else { continue };
            let path: Vec<[f64; 2]> = truth
                .future_points()
                .iter()
                .zip(&truth.valid)
                .filter(|&(_, &v)| v)
                .map(|(p, _)| p.map(f64::from))
                .collect();
            let driven_junction = own
                .keys()
                .filter(|&&l| lanes[l].is_junction && !lanes[l].points.is_empty())
                .map(|&l| {
                    let points = &lanes[l].points;
                    let off = points.iter().map(|&p| PathOffset::of(&path, input.frame.to_local(p)).across_m).sum::<f64>();
                    (off / points.len() as f64, l)
                })
                .filter(|&(off, _)| off <= ON_PATH_M)
                .min_by(|x, y| x.0.total_cmp(&y.0));
            let junction_limit = driven_junction
                .and_then(|(_, l)| lanes[l].speed_limit_mps)
                .filter(|&v| v > 0.0)
                .map_or(f64::NAN, f64::from);
            let label = &input.target_features[truth.label * width..(truth.label + 1) * width];
            let endpoint_route_time_s = if label[LANE_REACHABLE] > 0.5 && label[width - 1] != 0.0 {
                f64::from(label[width - 1]) * ROUTE_TIME_UNIT_S
            } else {
                f64::NAN
            };
            let valid_steps = truth.valid.iter().rposition(|&v| v).map_or(0, |k| k + 1);
            // Driven from where it is now (its frame's origin).
            let (length, _) = path.iter().fold((0.0, [0.0, 0.0]), |(sum, at): (f64, [f64; 2]), &p| {
                (sum + (p[0] - at[0]).hypot(p[1] - at[1]), p)
            });
            let future_speed = if valid_steps > 0 { length * STEP_HZ / valid_steps as f64 } else { f64::NAN };
            let here = &lanes[lane];
            let (a, b) = (here.points[segment], here.points[segment + 1]);
            let offset = {
                let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
                (dx * (origin[1] - a[1]) - dy * (origin[0] - a[0])) / dx.hypot(dy).max(1e-9)
            };
            let lanes_left = beside(lanes, &index_of, lane, |l| &l.left_neighbors);
            let lanes_right = beside(lanes, &index_of, lane, |l| &l.right_neighbors);
            let lane_targets = targets(s, agent, &config.features.targets)?;
            let on_own: Vec<_> = lane_targets.iter().filter(|t| own.contains_key(&t.lane)).collect();
            let direction = |t: &&&prospect_core::features::Target| f64::from(t.direction[1]).atan2(f64::from(t.direction[0]));
            let turning: Vec<_> = on_own.iter().filter(|t| direction(t).abs() > f64::from(TURN_RAD)).collect();
            let turning_left = turning.iter().filter(|t| direction(t) > 0.0).count();
            let turning_around = on_own.iter().filter(|t| direction(t).abs() > TURNED_AROUND_RAD).count();
            // A junction lane on the own lane's way that ends heading back: a
            // turnaround connection (or its last piece, where SUMO splits one).
            let to_turnaround = own
                .iter()
                .filter(|&(&l, _)| lanes[l].is_junction && ends_heading_back(&lanes[l], heading))
                .map(|(_, &driven)| driven.max(0.0))
                .min_by(f64::total_cmp);
            let share = |part: usize, of: usize| if of == 0 { f64::NAN } else { part as f64 / of as f64 };
            out.push(TurnSample {
                scenario: index,
                slot,
                network: s.source.network.clone(),
                motion,
                turns,
                turns_around,
                left,
                endpoint: truth.endpoint.map(f64::from),
                order: Order::of(s, slot)?,
                speed_now: speed,
                future_speed,
                junction_limit,
                endpoint_route_time_s,
                path,
                cues: [
                    speed,
                    10.0 * f64::from(input.state[2]),
                    f64::from(input.state[3]).abs(),
                    f64::from(input.state[3]),
                    to_junction,
                    to_junction / speed.max(1.0),
                    here.speed_limit_mps.filter(|&l| l > 0.0).map_or(f64::NAN, |l| speed / f64::from(l)),
                    offset,
                    lanes_left.min(lanes_right) as f64,
                    lanes_right as f64 - lanes_left as f64,
                    (lanes_left + lanes_right + 1) as f64,
                    share(turning.len(), on_own.len()),
                    share(turning_left, turning.len()),
                ],
                turnaround_cues: [
                    share(turning_around, on_own.len()),
                    f64::from(u8::from(to_turnaround.is_some())),
                    to_turnaround.unwrap_or(f64::NAN),
                ],
            });
        }
    }
    Ok(out)
}

/// Whether a last second that goes `d` (metres in the agent's frame) turns around: it
/// moves at least [`LAST_SECOND_MOVES_M`] and heads more than [`TURNED_AROUND_RAD`] off
/// the heading now.
fn heads_back(d: [f64; 2]) -> bool {
    d[0].hypot(d[1]) >= LAST_SECOND_MOVES_M && d[1].atan2(d[0]).abs() > TURNED_AROUND_RAD
}

/// Whether a lane's last segment heads more than [`TURNED_AROUND_RAD`] off `heading`.
fn ends_heading_back(lane: &Lane, heading: f64) -> bool {
    let n = lane.points.len();
    n >= 2 && {
        let (a, b) = (lane.points[n - 2], lane.points[n - 1]);
        wrap_angle((b[1] - a[1]).atan2(b[0] - a[0]) - heading).abs() > TURNED_AROUND_RAD
    }
}

/// Who of the pair gets first to where their futures meet: the nearest approach of the
/// two paths (positions at any two future steps), if within [`Order::MEET_M`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Order {
    GoesFirst,
    GoesSecond,
    PathsApart,
}

impl Order {
    pub const ALL: [Order; 3] = [Order::GoesFirst, Order::GoesSecond, Order::PathsApart];
    pub const MEET_M: f64 = prospect_core::geometry::PATHS_MEET_M;

    pub fn name(self) -> &'static str {
        match self {
            Order::GoesFirst => "goes first",
            Order::GoesSecond => "goes second",
            Order::PathsApart => "paths apart",
        }
    }

    fn of(scenario: &Scenario, slot: usize) -> Result<Order, CliError> {
        let future = |agent: i64| -> Result<Vec<(usize, [f64; 2])>, CliError> {
            let track = scenario
                .track(agent)
                .ok_or(prospect_core::ScenarioError::PairTrackMissing { track_id: agent })?;
            Ok((HISTORY_STEPS..track.valid.len()).filter(|&k| track.is_valid_at(k)).map(|k| (k, track.position(k))).collect())
        };
        let (own, other) = (future(scenario.interactive_pair[slot])?, future(scenario.interactive_pair[1 - slot])?);
        Ok(match prospect_core::geometry::meeting(&own, &other) {
            Some(m) if m.distance <= Order::MEET_M => if m.a_first() { Order::GoesFirst } else { Order::GoesSecond },
            _ => Order::PathsApart,
        })
    }
}

/// How many lanes lie beside `lane` on one side, following the first neighbour.
fn beside(lanes: &[Lane], index_of: &HashMap<i64, usize>, lane: usize, side: impl Fn(&Lane) -> &Vec<i64>) -> usize {
    let (mut at, mut count) = (lane, 0);
    // A bound, for maps whose neighbour links form a cycle.
    while count < 16 {
        match side(&lanes[at]).first().and_then(|id| index_of.get(id)) {
            Some(&next) if next != lane => {
                at = next;
                count += 1;
            }
            _ => break,
        }
    }
    count
}

/// The area under the ROC curve of `score` for telling `positive` from the rest
/// (Mann–Whitney, ties counted half; NaN scores left out), with its standard error
/// (Hanley and McNeil); None without both classes.
pub fn auc(scores: &[f64], positive: &[bool]) -> Option<(f64, f64)> {
    let mut ranked: Vec<(f64, bool)> = scores.iter().zip(positive).filter(|(s, _)| !s.is_nan()).map(|(&s, &p)| (s, p)).collect();
    ranked.sort_by(|x, y| x.0.total_cmp(&y.0));
    let (n1, n0) = {
        let n1 = ranked.iter().filter(|r| r.1).count();
        (n1 as f64, (ranked.len() - n1) as f64)
    };
    if n1 == 0.0 || n0 == 0.0 {
        return None;
    }
    // Mid-ranks over runs of equal scores.
    let mut rank_sum = 0.0;
    let mut i = 0;
    while i < ranked.len() {
        let j = (i..ranked.len()).find(|&j| ranked[j].0 != ranked[i].0).unwrap_or(ranked.len());
        let mid = (i + j + 1) as f64 / 2.0;
        rank_sum += mid * ranked[i..j].iter().filter(|r| r.1).count() as f64;
        i = j;
    }
    let a = (rank_sum - n1 * (n1 + 1.0) / 2.0) / (n1 * n0);
    let (q1, q2) = (a / (2.0 - a), 2.0 * a * a / (1.0 + a));
    let variance = (a * (1.0 - a) + (n1 - 1.0) * (q1 - a * a) + (n0 - 1.0) * (q2 - a * a)) / (n1 * n0);
    Some((a, variance.max(0.0).sqrt()))
}

/// The regression's inputs: each cue standardised on the fitting rows (NaN → the mean)
/// and its square, so that a cue whose both ends tell (the offset's sign) counts too.
struct Standardise {
    mean: Vec<f64>,
    sd: Vec<f64>,
}

impl Standardise {
    fn fit(rows: &[Vec<f64>]) -> Standardise {
        let width = rows.first().map_or(0, Vec::len);
        let column = |c: usize| rows.iter().map(move |r| r[c]).filter(|v| !v.is_nan());
        let mean: Vec<f64> = (0..width)
            .map(|c| column(c).sum::<f64>() / column(c).count().max(1) as f64)
            .collect();
        let sd = (0..width)
            .map(|c| {
                let n = column(c).count().max(1) as f64;
                (column(c).map(|v| (v - mean[c]).powi(2)).sum::<f64>() / n).sqrt().max(1e-9)
            })
            .collect();
        Standardise { mean, sd }
    }

    fn apply(&self, cues: &[f64]) -> Vec<f64> {
        let z: Vec<f64> = (0..self.mean.len())
            .map(|c| if cues[c].is_nan() { 0.0 } else { (cues[c] - self.mean[c]) / self.sd[c] })
            .collect();
        z.iter().copied().chain(z.iter().map(|v| v * v)).collect()
    }
}

/// A logistic regression fitted by gradient descent with a small L2 penalty: the
/// weights, the bias last.
fn fit_logistic(x: &[Vec<f64>], y: &[bool]) -> Vec<f64> {
    let features = x.first().map_or(0, Vec::len);
    let mut w = vec![0.0; features + 1];
    let n = x.len().max(1) as f64;
    for _ in 0..500 {
        let mut gradient = vec![0.0; features + 1];
        for (row, &label) in x.iter().zip(y) {
            let error = logistic(&w, row) - f64::from(u8::from(label));
            for (g, v) in gradient.iter_mut().zip(row.iter().chain([1.0].iter())) {
                *g += error * v;
            }
        }
        for (k, (wk, g)) in w.iter_mut().zip(&gradient).enumerate() {
            let penalty = if k < features { 1e-3 * *wk } else { 0.0 };
            *wk -= 0.5 * (g / n + penalty);
        }
    }
    w
}

fn logistic(w: &[f64], row: &[f64]) -> f64 {
    let z: f64 = row.iter().zip(w).map(|(v, wk)| v * wk).sum::<f64>() + w[w.len() - 1];
    1.0 / (1.0 + (-z.clamp(-30.0, 30.0)).exp())
}

/// How the samples are split into folds: by network when they come from several
/// (each network scored by a fit on the others), else five folds by scenario.
pub fn folds(samples: &[TurnSample]) -> (Vec<usize>, &'static str) {
    let mut networks: Vec<&str> = samples.iter().map(|s| s.network.as_str()).collect();
    networks.sort_unstable();
    networks.dedup();
    if networks.len() >= 2 {
        let fold = samples.iter().map(|s| networks.binary_search(&s.network.as_str()).expect("listed")).collect();
        (fold, "one network left out at a time")
    } else {
        (samples.iter().map(|s| s.scenario % 5).collect(), "five folds by scenario")
    }
}

/// Each sample's probability of `label` from a regression on its cues (with
/// `turnaround`, the turnaround's too), fitted on the other folds.
pub fn held_out_probabilities(samples: &[TurnSample], label: fn(&TurnSample) -> bool, turnaround: bool) -> (Vec<f64>, &'static str) {
    let (fold, how) = folds(samples);
    let mut out = vec![f64::NAN; samples.len()];
    for k in 0..=fold.iter().copied().max().unwrap_or(0) {
        let fitting: Vec<&TurnSample> = samples.iter().zip(&fold).filter(|&(_, &f)| f != k).map(|(s, _)| s).collect();
        if fitting.is_empty() {
            continue;
        }
        let rows: Vec<Vec<f64>> = fitting.iter().map(|s| s.read(turnaround)).collect();
        let standardise = Standardise::fit(&rows);
        let x: Vec<Vec<f64>> = rows.iter().map(|r| standardise.apply(r)).collect();
        let y: Vec<bool> = fitting.iter().map(|s| label(s)).collect();
        let w = fit_logistic(&x, &y);
        for (i, _) in fold.iter().enumerate().filter(|&(_, &f)| f == k) {
            out[i] = logistic(&w, &standardise.apply(&samples[i].read(turnaround)));
        }
    }
    (out, how)
}

/// Where a trajectory goes by its last second: more than [`TURN_RAD`] left or right of
/// the heading now, or on about straight (as does one that covers less than
/// [`STOPPED_SPEED`] in it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Branch {
    Left,
    Straight,
    Right,
}

impl Branch {
    pub const ALL: [Branch; 3] = [Branch::Left, Branch::Straight, Branch::Right];

    pub fn name(self) -> &'static str {
        match self {
            Branch::Left => "turns left",
            Branch::Straight => "straight on",
            Branch::Right => "turns right",
        }
    }

    fn of_last_second(from: [f64; 2], to: [f64; 2]) -> Branch {
        let (dx, dy) = (to[0] - from[0], to[1] - from[1]);
        let heading = wrap_angle(dy.atan2(dx));
        if dx.hypot(dy) < f64::from(STOPPED_SPEED) || heading.abs() <= f64::from(TURN_RAD) {
            Branch::Straight
        } else if heading > 0.0 {
            Branch::Left
        } else {
            Branch::Right
        }
    }

    fn of_sample(sample: &TurnSample) -> Branch {
        match (sample.turns, sample.left) {
            (false, _) => Branch::Straight,
            (true, true) => Branch::Left,
            (true, false) => Branch::Right,
        }
    }
}

/// What an agent's N candidates say of where it goes; NaN where they do not tell
/// (no candidates, no turning mass, fewer than two on its branch).
#[derive(Debug, Clone, Copy)]
pub struct CandidateBranches {
    /// The probability on trajectories that turn.
    pub turns: f64,
    /// The share of that on turns to the left.
    pub left_of_turns: f64,
    /// The probability on trajectories that turn around (by [`TURNED_AROUND_RAD`]).
    pub turns_around: f64,
    /// The probability on the truth's branch.
    pub on_truth_branch: f64,
    /// The rank by probability of the truth's branch's candidate nearest the truth's
    /// endpoint among that branch's, 0 for the first, 1 for the last (a guess: ½).
    pub nearest_rank_in_branch: f64,
    /// The endpoint error of that candidate, metres.
    pub nearest_in_branch_m: f64,
    /// The part of it across the truth's path: its endpoint's distance from the path.
    pub nearest_in_branch_across_m: f64,
    /// The part along it: how far along the path its endpoint lies, less the path's
    /// length (negative: short of where the truth ends).
    pub nearest_in_branch_along_m: f64,
    /// The most probable candidate's endpoint error, metres, and its place along the
    /// truth's path when it is on the truth's branch.
    pub first_m: f64,
    pub first_along_m: f64,
}

pub fn candidate_branches(scenario: &Scenario, sample: &TurnSample, record: &PredictionRecord) -> Result<CandidateBranches, CliError> {
    let nan = f64::NAN;
    let none = CandidateBranches {
        turns: nan,
        left_of_turns: nan,
        turns_around: nan,
        on_truth_branch: nan,
        nearest_rank_in_branch: nan,
        nearest_in_branch_m: nan,
        nearest_in_branch_across_m: nan,
        nearest_in_branch_along_m: nan,
        first_m: nan,
        first_along_m: nan,
    };
    let Some(candidates) = &record.candidates else { return Ok(none) };
    let frame = prospect_core::features::agent_frame(scenario, scenario.interactive_pair[sample.slot])?;
    let own = &candidates[sample.slot];
    let second = STEP_HZ as usize;
    let truth_branch = Branch::of_sample(sample);
    // (probability, branch, endpoint error, its place against the truth's path, whether
    // it turns around) of each candidate.
    let read: Vec<(f64, Branch, f64, PathOffset, bool)> = own
        .probs
        .iter()
        .zip(&own.trajectories)
        .filter(|(_, t)| t.len() > second)
        .map(|(&p, t)| {
            let n = t.len();
            let (from, end) = (frame.to_local(t[n - 1 - second]), frame.to_local(t[n - 1]));
            let branch = Branch::of_last_second(from, end);
            let back = heads_back([end[0] - from[0], end[1] - from[1]]);
            (p, branch, (end[0] - sample.endpoint[0]).hypot(end[1] - sample.endpoint[1]), PathOffset::of(&sample.path, end), back)
        })
        .collect();
    let mass = |keep: &dyn Fn(Branch) -> bool| read.iter().filter(|c| keep(c.1)).map(|c| c.0).sum::<f64>();
    let back: f64 = read.iter().filter(|c| c.4).map(|c| c.0).sum();
    let (total, left, right) = (mass(&|_| true), mass(&|b| b == Branch::Left), mass(&|b| b == Branch::Right));
    let share = |part: f64, of: f64| if of > 0.0 { part / of } else { nan };
    let mut branch: Vec<&(f64, Branch, f64, PathOffset, bool)> = read.iter().filter(|c| c.1 == truth_branch).collect();
    branch.sort_by(|x, y| y.0.total_cmp(&x.0));
    let nearest = (0..branch.len()).min_by(|&i, &j| branch[i].2.total_cmp(&branch[j].2));
    let first = read.iter().max_by(|x, y| x.0.total_cmp(&y.0));
    Ok(CandidateBranches {
        turns: share(left + right, total),
        left_of_turns: share(left, left + right),
        turns_around: share(back, total),
        on_truth_branch: share(mass(&|b| b == truth_branch), total),
        nearest_rank_in_branch: match nearest {
            Some(i) if branch.len() >= 2 => i as f64 / (branch.len() - 1) as f64,
            _ => nan,
        },
        nearest_in_branch_m: nearest.map_or(nan, |i| branch[i].2),
        nearest_in_branch_across_m: nearest.map_or(nan, |i| branch[i].3.across_m),
        nearest_in_branch_along_m: nearest.map_or(nan, |i| branch[i].3.along_m),
        first_m: first.map_or(nan, |c| c.2),
        first_along_m: first.filter(|c| c.1 == truth_branch).map_or(nan, |c| c.3.along_m),
    })
}

/// Where a point lies against a path: its distance from it, and how far along it its
/// foot lies less the path's length (the first and last segments extended, so a point
/// short of the start or past the end counts along the path, not across it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathOffset {
    pub across_m: f64,
    pub along_m: f64,
}

impl PathOffset {
    pub fn of(path: &[[f64; 2]], p: [f64; 2]) -> PathOffset {
        let total: f64 = path.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).sum();
        let (mut best, mut driven) = (PathOffset { across_m: f64::INFINITY, along_m: f64::NAN }, 0.0);
        let last = path.len().saturating_sub(2);
        for (i, w) in path.windows(2).enumerate() {
            let (dx, dy) = (w[1][0] - w[0][0], w[1][1] - w[0][1]);
            let len = dx.hypot(dy);
            if len > 1e-9 {
                let t = ((p[0] - w[0][0]) * dx + (p[1] - w[0][1]) * dy) / (len * len);
                let t = t.clamp(if i == 0 { f64::NEG_INFINITY } else { 0.0 }, if i == last { f64::INFINITY } else { 1.0 });
                let across = (p[0] - w[0][0] - t * dx).hypot(p[1] - w[0][1] - t * dy);
                if across < best.across_m {
                    best = PathOffset { across_m: across, along_m: driven + t * len - total };
                }
            }
            driven += len;
        }
        if best.across_m.is_infinite() {
            // A path of one point (or of points all in one place): all of it is across.
            let at = path.first().copied().unwrap_or(p);
            best = PathOffset { across_m: (p[0] - at[0]).hypot(p[1] - at[1]), along_m: 0.0 };
        }
        best
    }
}

/// Per branch of the truth and model: the agents, the mean probability on the truth's
/// branch, and for those with two or more candidates on it the mean rank of the
/// nearest of them (0 first, 1 last; ½ a guess) and the median endpoint error of the
/// nearest, its distance from the truth's path and its place along it ([`PathOffset`]:
/// where the candidate goes, and how far it gets).
pub fn branch_table(samples: &[TurnSample], models: &[(String, Vec<CandidateBranches>)]) -> Table {
    let mut table = Table::new([
        "model",
        "the truth",
        "agents",
        "probability on its branch",
        "nearest of its branch: rank (0 first, ½ a guess)",
        "agents with ≥ 2 there",
        "nearest of its branch: endpoint error, median (m)",
        "its distance from the truth's path, median (m)",
        "along the path, median (m, − short of the truth)",
    ]);
    for (name, read) in models {
        for branch in Branch::ALL {
            let rows: Vec<&CandidateBranches> =
                samples.iter().zip(read).filter(|(s, _)| Branch::of_sample(s) == branch).map(|(_, r)| r).collect();
            let finite = |f: fn(&CandidateBranches) -> f64| -> Vec<f64> { rows.iter().map(|r| f(r)).filter(|v| v.is_finite()).collect() };
            let mean = |v: &[f64]| if v.is_empty() { nan_cell() } else { format!("{:.3}", v.iter().sum::<f64>() / v.len() as f64) };
            let ranks = finite(|r| r.nearest_rank_in_branch);
            let median = median_cell;
            table.row([
                name.clone(),
                branch.name().to_string(),
                rows.len().to_string(),
                mean(&finite(|r| r.on_truth_branch)),
                mean(&ranks),
                ranks.len().to_string(),
                median(finite(|r| r.nearest_in_branch_m)),
                median(finite(|r| r.nearest_in_branch_across_m)),
                median(finite(|r| r.nearest_in_branch_along_m)),
            ]);
        }
    }
    table
}

/// Per model, class of the truth (turns, straight on) and who of the pair gets first
/// to where their futures meet ([`Order`]): the agents, the most probable candidate's
/// endpoint error and its place along the truth's path (on the truth's branch), and the
/// same of the truth's branch's nearest candidate, medians. Where an agent waits for
/// the other, a joint model that reads the other's candidates can know it.
pub fn order_table(samples: &[TurnSample], models: &[(String, Vec<CandidateBranches>)]) -> Table {
    let mut table = Table::new([
        "model",
        "the truth",
        "of the pair",
        "agents",
        "most probable: endpoint error (m)",
        "along the path (m)",
        "nearest of its branch: endpoint error (m)",
        "along the path (m)",
    ]);
    for (name, read) in models {
        for turns in [true, false] {
            for order in Order::ALL {
                let rows: Vec<&CandidateBranches> = samples
                    .iter()
                    .zip(read)
                    .filter(|(s, _)| s.turns == turns && s.order == order)
                    .map(|(_, r)| r)
                    .collect();
                let median = |f: fn(&CandidateBranches) -> f64| median_cell(rows.iter().map(|r| f(r)).collect());
                table.row([
                    name.clone(),
                    if turns { "turns" } else { "straight on" }.to_string(),
                    order.name().to_string(),
                    rows.len().to_string(),
                    median(|r| r.first_m),
                    median(|r| r.first_along_m),
                    median(|r| r.nearest_in_branch_m),
                    median(|r| r.nearest_in_branch_along_m),
                ]);
            }
        }
    }
    table
}

/// How fast the agents go through the junction ahead, against what the map says and
/// what a model predicts: per class of the truth, the median speed now, over the
/// future and the limit of the junction lane driven; the correlation of the future
/// speed with the speed now and with that limit; and per model the correlation of the
/// most probable candidate's place along the truth's path (negative: short of it) with
/// the limit, where its candidate is on the truth's branch. A model that reads the
/// limit falls short no more on a fast junction lane than on a slow one. Beside them,
/// the median route time of the truth's endpoint (seconds at the lanes' limits): where
/// it is alike on two sets, the time tells how far agents get where the distance does
/// not.
pub fn speed_table(samples: &[TurnSample], models: &[(String, Vec<CandidateBranches>)]) -> Table {
    let mut headings = vec![
        "the truth".to_string(),
        "agents".to_string(),
        "with a junction lane on the path".to_string(),
        "speed now (m/s)".to_string(),
        "over the future".to_string(),
        "junction lane's limit".to_string(),
        "future ~ now (r)".to_string(),
        "future ~ limit (r)".to_string(),
        "endpoint at the limits (s)".to_string(),
    ];
    headings.extend(models.iter().map(|(name, _)| format!("{name}: shortfall ~ limit (r)")));
    let mut table = Table::new(headings);
    for turns in [true, false] {
        let rows: Vec<usize> = (0..samples.len()).filter(|&i| samples[i].turns == turns).collect();
        let column = |f: &dyn Fn(usize) -> f64| rows.iter().map(|&i| f(i)).collect::<Vec<f64>>();
        let (now, future, limit) = (
            column(&|i| samples[i].speed_now),
            column(&|i| samples[i].future_speed),
            column(&|i| samples[i].junction_limit),
        );
        let mut cells = vec![
            if turns { "turns" } else { "straight on" }.to_string(),
            rows.len().to_string(),
            limit.iter().filter(|v| v.is_finite()).count().to_string(),
            median_cell(now.clone()),
            median_cell(future.clone()),
            median_cell(limit.clone()),
            correlation_cell(&future, &now),
            correlation_cell(&future, &limit),
            median_cell(column(&|i| samples[i].endpoint_route_time_s)),
        ];
        for (_, read) in models {
            cells.push(correlation_cell(&column(&|i| read[i].first_along_m), &limit));
        }
        table.row(cells);
    }
    table
}

/// Pearson's r over the pairs where both are finite, to two decimals.
fn correlation_cell(x: &[f64], y: &[f64]) -> String {
    let pairs: Vec<(f64, f64)> = x.iter().zip(y).filter(|(a, b)| a.is_finite() && b.is_finite()).map(|(&a, &b)| (a, b)).collect();
    let n = pairs.len() as f64;
    if pairs.len() < 3 {
        return nan_cell();
    }
    let (mx, my) = (pairs.iter().map(|p| p.0).sum::<f64>() / n, pairs.iter().map(|p| p.1).sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in &pairs {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx).powi(2);
        syy += (b - my).powi(2);
    }
    if sxx <= 0.0 || syy <= 0.0 { nan_cell() } else { format!("{:+.2}", sxy / (sxx * syy).sqrt()) }
}

/// The median of the finite values, to two decimals.
fn median_cell(mut values: Vec<f64>) -> String {
    values.retain(|v| v.is_finite());
    values.sort_by(f64::total_cmp);
    if values.is_empty() { nan_cell() } else { format!("{:.2}", values[values.len() / 2]) }
}

fn nan_cell() -> String {
    "–".to_string()
}

/// A question the cues answer: its heading, the samples it asks about, their label, the
/// model's answer, what that answer is, and whether it reads the turnaround cues.
struct Question {
    heading: &'static str,
    rows: Vec<usize>,
    label: fn(&TurnSample) -> bool,
    mass: fn(&CandidateBranches) -> f64,
    what: &'static str,
    turnaround: bool,
}

/// The three tables: what tells a turn from straight on (the samples that do either),
/// a turn to the left from one to the right (the turning samples), and a turnaround
/// from the rest (every sample, the turnaround cues added); one row per cue, the
/// regression's, and each model's.
pub fn tables(samples: &[TurnSample], models: &[(String, Vec<CandidateBranches>)]) -> [Table; 3] {
    let turning_or_straight: Vec<usize> = (0..samples.len()).filter(|&i| samples[i].turns_or_goes_straight()).collect();
    let turning: Vec<usize> = (0..samples.len()).filter(|&i| samples[i].turns).collect();
    let questions = [
        Question {
            heading: "AUC (turns high)",
            rows: turning_or_straight,
            label: |s| s.turns,
            mass: |m| m.turns,
            what: "mass on turns",
            turnaround: false,
        },
        Question {
            heading: "AUC (left turns high)",
            rows: turning,
            label: |s| s.left,
            mass: |m| m.left_of_turns,
            what: "share of that mass to the left",
            turnaround: false,
        },
        Question {
            heading: "AUC (turnarounds high)",
            rows: (0..samples.len()).collect(),
            label: |s| s.turns_around,
            mass: |m| m.turns_around,
            what: "mass on turning around",
            turnaround: true,
        },
    ];
    questions.map(|Question { heading, rows, label, mass, what, turnaround }| {
        let chosen: Vec<TurnSample> = rows.iter().map(|&i| samples[i].clone()).collect();
        let positive: Vec<bool> = chosen.iter().map(label).collect();
        let mut table = Table::new(["cue", heading, "± 95 %"]);
        let mut row = |name: &str, scores: &[f64]| {
            let (a, se) = auc(scores, &positive).map_or((f64::NAN, f64::NAN), |(a, se)| (a, 1.96 * se));
            table.row([name.to_string(), format!("{a:.3}"), format!("{se:.3}")]);
        };
        let values: Vec<Vec<f64>> = chosen.iter().map(|s| s.read(turnaround)).collect();
        for (c, name) in cue_names(turnaround).iter().enumerate() {
            row(name, &values.iter().map(|v| v[c]).collect::<Vec<_>>());
        }
        let (fitted, how) = held_out_probabilities(&chosen, label, turnaround);
        row(&format!("logistic regression on all ({how})"), &fitted);
        for (name, masses) in models {
            row(&format!("{name}: its N candidates' {what}"), &rows.iter().map(|&i| mass(&masses[i])).collect::<Vec<_>>());
        }
        table
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auc_counts_pairs_and_ties() {
        // Perfectly separated, reversed, and all tied.
        assert_eq!(auc(&[1.0, 2.0, 3.0, 4.0], &[false, false, true, true]).unwrap().0, 1.0);
        assert_eq!(auc(&[1.0, 2.0, 3.0, 4.0], &[true, true, false, false]).unwrap().0, 0.0);
        assert_eq!(auc(&[5.0; 4], &[true, false, true, false]).unwrap().0, 0.5);
        // Of the four (positive, negative) pairs, 3 ordered right: 2 > 1, 4 > 3, 4 > 1, not 2 > 3.
        assert_eq!(auc(&[1.0, 2.0, 3.0, 4.0], &[false, true, false, true]).unwrap().0, 0.75);
        // NaN scores are left out; one class alone has no AUC.
        assert_eq!(auc(&[f64::NAN, 1.0, 2.0], &[false, false, true]).unwrap().0, 1.0);
        assert!(auc(&[1.0, 2.0], &[true, true]).is_none());
        assert!(auc(&[], &[]).is_none());
    }

    #[test]
    fn a_point_against_a_path_splits_into_across_and_along() {
        // An L: 10 m east, then 10 m north.
        let path = [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]];
        let near = |p: [f64; 2], across: f64, along: f64| {
            let got = PathOffset::of(&path, p);
            assert!((got.across_m - across).abs() < 1e-9 && (got.along_m - along).abs() < 1e-9, "{p:?}: {got:?}");
        };
        near([10.0, 10.0], 0.0, 0.0);
        near([10.0, 6.0], 0.0, -4.0);
        near([5.0, 1.0], 1.0, -15.0);
        // Past the end and short of the start: along the extended ends, not across.
        near([10.0, 13.0], 0.0, 3.0);
        near([-2.0, 0.0], 0.0, -22.0);
        assert_eq!(PathOffset::of(&[[1.0, 1.0]], [4.0, 5.0]), PathOffset { across_m: 5.0, along_m: 0.0 });
    }

    #[test]
    fn a_last_second_that_heads_back_is_a_turnaround() {
        use prospect_core::model::input::Truth;
        use prospect_core::scenario::FUTURE_STEPS;
        // East at 5 m/s for 7 s, then back west at `back` m/s over the last second.
        let truth = |back: f32| {
            let mut future = Vec::new();
            let mut x = 0.0;
            for k in 0..FUTURE_STEPS {
                x += if k < FUTURE_STEPS - 10 { 0.5 } else { -back / 10.0 };
                future.extend([x, 0.0]);
            }
            Truth { endpoint: [x, 0.0], future, valid: vec![true; FUTURE_STEPS], label: 0 }
        };
        let last = |t: &Truth| t.last_second().expect("a whole valid second").map(f64::from);
        let heading = { let d = last(&truth(3.0)); d[1].atan2(d[0]) };
        assert!(heads_back(last(&truth(3.0))) && heading.abs() > TURNED_AROUND_RAD, "{heading}");
        // Under a metre in the last second: no direction, so no turnaround.
        assert!(!heads_back(last(&truth(0.5))));
        // Invalid at the end: the last whole valid second counts, here still eastward.
        let mut cut = truth(3.0);
        cut.valid[FUTURE_STEPS - 5..].iter_mut().for_each(|v| *v = false);
        let d = last(&cut);
        assert!(!heads_back(d) && d[1].atan2(d[0]).abs() < 0.1, "{d:?}");
    }

    #[test]
    fn a_junction_lane_that_ends_heading_back_is_a_turnaround_connection() {
        let lane = |points: Vec<[f64; 2]>| Lane {
            id: 1,
            lane_type: prospect_core::scenario::LaneType::SurfaceStreet,
            points,
            predecessors: vec![],
            successors: vec![],
            left_neighbors: vec![],
            right_neighbors: vec![],
            is_junction: true,
            speed_limit_mps: None,
            yields_to: None,
        };
        let u_turn = lane(vec![[0.0, 0.0], [3.0, 1.0], [3.0, 4.0], [0.0, 5.0]]);
        assert!(ends_heading_back(&u_turn, 0.0));
        // Against an agent heading west it ends along that heading.
        assert!(!ends_heading_back(&u_turn, std::f64::consts::PI));
        // A left turn ends 90° off: a turn, not a turnaround.
        assert!(!ends_heading_back(&lane(vec![[0.0, 0.0], [3.0, 0.0], [4.0, 3.0], [4.0, 6.0]]), 0.0));
        assert!(!ends_heading_back(&lane(vec![[1.0, 1.0]]), 0.0));
    }

    fn sample(scenario: usize, network: &str, turns: bool, cue: f64) -> TurnSample {
        let mut cues = [0.0; CUES.len()];
        cues[0] = cue;
        let motion = if turns { Motion::Turns } else { Motion::Straight };
        TurnSample { scenario, slot: 0, network: network.into(), motion, turns, turns_around: false, left: false, endpoint: [0.0; 2], path: vec![], order: Order::PathsApart, speed_now: 0.0, future_speed: 0.0, junction_limit: f64::NAN, endpoint_route_time_s: f64::NAN, cues, turnaround_cues: [f64::NAN; TURNAROUND_CUES.len()] }
    }

    #[test]
    fn the_regression_learns_a_cue_that_tells_and_is_scored_on_held_out_folds() {
        // Turning agents are slow: the fits on the other networks find it on each.
        let samples: Vec<TurnSample> = (0..60)
            .map(|i| sample(i, ["a", "b", "c"][i % 3], i % 2 == 0, if i % 2 == 0 { 2.0 } else { 9.0 } + (i % 7) as f64 * 0.1))
            .collect();
        let (p, how) = held_out_probabilities(&samples, |s| s.turns, false);
        assert_eq!(how, "one network left out at a time");
        let positive: Vec<bool> = samples.iter().map(|s| s.turns).collect();
        assert!(auc(&p, &positive).unwrap().0 > 0.99, "{p:?}");
        // A cue that tells nothing (the class alternates within each value) scores near chance.
        let noise: Vec<TurnSample> = (0..200).map(|i| sample(i, "a", (i / 2) % 2 == 0, (i % 2) as f64)).collect();
        let (p, how) = held_out_probabilities(&noise, |s| s.turns, false);
        assert_eq!(how, "five folds by scenario");
        let positive: Vec<bool> = noise.iter().map(|s| s.turns).collect();
        assert!((auc(&p, &positive).unwrap().0 - 0.5).abs() < 0.15, "{p:?}");
    }
}
