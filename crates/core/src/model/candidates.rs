//! What the greedy, host-side steps of the forward do with the layers' outputs, for
//! every backend alike: duplicate rejection of an agent's M trajectories to its N
//! candidates, the moves of candidates between the agents' frames, and the final K
//! pairs (joint scores, or the marginal product) as a world-frame `PredictionRecord`.

use crate::cpu::ops::softmax;
use crate::geometry::{self, Frame, box_corners, polygon_clearance};
use crate::metrics::group::{miss_threshold_margin, speed_scale_at, within_miss_thresholds};
use crate::metrics::{MetricsConfig, at_2hz};
use crate::metrics::eval::{AgentCandidates, PredictionRecord, ScoredPair};
use crate::model::config::ModelConfig;
use crate::model::input::{PAIR_RULE_FEATURES, PairInput, PairRule, state_speed};
use crate::model::selection::{Confidence, SelectionConfig};
use crate::model::selection::{Demotion, Margins, Selected, select_distinct, select_pairs, top_k, trajectory_distance};
use crate::scenario::Point;

/// One agent's N candidates after duplicate rejection.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidates {
    /// N trajectories of FUTURE_STEPS points, metres, in the agent's frame.
    pub trajectories: Vec<Vec<[f32; 2]>>,
    /// Their probabilities (softmax of the scores over the M, renormalised over the N).
    pub probs: Vec<f32>,
}

/// A rigid move of points from one agent's frame into another's, exact in `f64`
/// through the world frame and rounded to `f32` once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameMove {
    pub from: Frame,
    pub to: Frame,
}

impl FrameMove {
    pub fn apply(&self, p: [f32; 2]) -> [f32; 2] {
        let q = self.to.to_local(self.from.to_world([f64::from(p[0]), f64::from(p[1])]));
        [q[0] as f32, q[1] as f32]
    }

    /// The same move as `[cos, sin, tx, ty]` in `f32`: `q = R p + t` (for GPUs, which
    /// have no `f64`; the error is far below the parity tolerance at agent distances).
    pub fn relative(&self) -> [f32; 4] {
        let dh = self.from.heading - self.to.heading;
        let t = self.to.to_local(self.from.origin);
        [dh.cos() as f32, dh.sin() as f32, t[0] as f32, t[1] as f32]
    }
}

impl Candidates {
    /// The same candidates with their trajectories moved from frame `from` into `to`.
    pub fn in_frame(&self, from: &Frame, to: &Frame) -> Candidates {
        let moved = FrameMove { from: *from, to: *to };
        Candidates {
            trajectories: self
                .trajectories
                .iter()
                .map(|t| t.iter().map(|&p| moved.apply(p)).collect())
                .collect(),
            probs: self.probs.clone(),
        }
    }
}

/// Duplicate rejection of one agent: `trajectories` `[M, FUTURE_STEPS, 2]` ÷ `scale`,
/// `score_logits` `[M]` → the N best separated ones (`config.duplicate`), their
/// probabilities renormalised over the N, and the margins of the decisions.
pub fn select_candidates(trajectories: &[f32], score_logits: &[f32], config: &ModelConfig) -> (Candidates, Margins) {
    let (candidates, _, margins) = select_candidates_kept(trajectories, score_logits, config);
    (candidates, margins)
}

/// [`select_candidates`] with the index among the M of each kept trajectory.
pub fn select_candidates_kept(trajectories: &[f32], score_logits: &[f32], config: &ModelConfig) -> (Candidates, Vec<usize>, Margins) {
    let m = score_logits.len();
    let steps = if m == 0 { 0 } else { trajectories.len() / (2 * m) };
    let scale = config.coordinate_scale;
    let all: Vec<Vec<[f32; 2]>> = trajectories
        .chunks_exact(2 * steps.max(1))
        .take(m)
        .map(|t| t.chunks_exact(2).map(|p| [p[0] * scale, p[1] * scale]).collect())
        .collect();
    let probs = softmax(score_logits);
    let Selected { kept, margins } = select_distinct(score_logits, &config.duplicate_selection(), |p, q| {
        trajectory_distance(&all[p], &all[q])
    });
    let total: f32 = kept.iter().map(|&k| probs[k]).sum::<f32>().max(f32::MIN_POSITIVE);
    let candidates = Candidates {
        probs: kept.iter().map(|&k| probs[k] / total).collect(),
        trajectories: kept.iter().map(|&k| all[k].clone()).collect(),
    };
    (candidates, kept, margins)
}

/// One scenario's pair as the selection sees it: both agents' frames, box sizes and
/// candidates.
pub struct PairCandidates<'a> {
    pub scenario_id: &'a str,
    pub track_ids: [i64; 2],
    pub frames: [Frame; 2],
    /// Length and width of each agent's box, metres.
    pub sizes: [[f32; 2]; 2],
    /// Each agent's speed now, m/s (the miss thresholds scale with it).
    pub speeds: [f32; 2],
    pub candidates: [&'a Candidates; 2],
    /// The junction's rule between the agents' links, where the pair's input has it.
    pub rule: Option<&'a PairRule>,
    /// The target each candidate was drawn to, per agent (what the rule is read by).
    pub targets: Option<[&'a [usize]; 2]>,
}

impl<'a> PairCandidates<'a> {
    /// The view of `pair` with its agents' candidates.
    pub fn new(pair: &'a PairInput, candidates: [&'a Candidates; 2]) -> PairCandidates<'a> {
        let [a, b] = &pair.agents;
        PairCandidates {
            scenario_id: &pair.scenario_id,
            track_ids: [a.track_id, b.track_id],
            frames: [a.frame, b.frame],
            sizes: [a.size, b.size],
            speeds: [a, b].map(|x| state_speed(&x.state)),
            candidates,
            rule: pair.rule.as_ref(),
            targets: None,
        }
    }

    /// The view with the target each candidate was drawn to.
    pub fn drawn_to(self, targets: [&'a [usize]; 2]) -> PairCandidates<'a> {
        PairCandidates {
            targets: Some(targets),
            ..self
        }
    }
}

/// A box's heading follows its motion, blended with the agent's current heading by a
/// displacement of this many metres: the heading is then a smooth function of the
/// points (an agent that barely moves keeps its heading instead of pointing wherever
/// its last centimetre went, which no two backends would agree on).
const HEADING_BLEND_M: f64 = 2.0;

/// An agent's box along a trajectory at the 2 Hz steps the metrics evaluate (0.5 s,
/// 1 s, … 8 s). `heading` is its current
/// heading in the trajectory's frame; each box's heading is that of the displacement
/// between the neighbouring 2 Hz points (as the metrics' mean of the adjacent segments),
/// blended by [`HEADING_BLEND_M`].
pub fn boxes_along(trajectory: &[[f32; 2]], heading: f64, size: [f32; 2]) -> Vec<[Point; 4]> {
    let (length, width) = (f64::from(size[0]), f64::from(size[1]));
    poses_along(trajectory, heading)
        .into_iter()
        .map(|(point, heading)| box_corners(point, heading, length, width))
        .collect()
}

/// An agent's positions and headings along a trajectory at the 2 Hz steps, each
/// heading that of the displacement between the neighbouring 2 Hz points blended with
/// the current `heading` by [`HEADING_BLEND_M`].
fn poses_along(trajectory: &[[f32; 2]], heading: f64) -> Vec<(Point, f64)> {
    let wide: Vec<Point> = trajectory.iter().map(|p| [f64::from(p[0]), f64::from(p[1])]).collect();
    let points = at_2hz(&wide);
    (0..points.len())
        .map(|k| {
            let (before, after) = (points[k.saturating_sub(1)], points[(k + 1).min(points.len() - 1)]);
            let (dx, dy) = (after[0] - before[0], after[1] - before[1]);
            let blended = (dy + HEADING_BLEND_M * heading.sin()).atan2(dx + HEADING_BLEND_M * heading.cos());
            (points[k], blended)
        })
        .collect()
}

/// For each pair of `kept` (candidate indices (i, j)): the chance that a future drawn
/// from `belief` — the probabilities of the N_A × N_B candidate pairs, row-major — is a
/// hit for it by the WOMD rule, the mean over the metric's horizons. A drawn pair
/// (u, v) is a hit for (i, j) when, for both agents, candidate i (j) lies within the
/// speed-scaled lateral and longitudinal miss thresholds of u (v), taken along u's (v's)
/// heading as the metric takes them along the truth's. The pair itself is always among
/// its hits, so the chance is at least its own probability. With `first_only` a drawn
/// pair counts for the first of `kept` it is a hit for alone (the chances then sum to
/// at most 1). Also the narrowest margin of the threshold tests of the kept
/// candidates (metres, [`miss_threshold_margin`]), for the parity rules.
pub fn hit_probabilities(
    pair: &PairCandidates,
    b_in_a: &Candidates,
    belief: &[f32],
    kept: &[(usize, usize)],
    first_only: bool,
) -> (Vec<f32>, f32) {
    let metrics = MetricsConfig::default();
    let [fa, fb] = &pair.frames;
    // Both agents in A's frame: the thresholds are rigid-invariant.
    let agents = [(pair.candidates[0], 0.0), (b_in_a, fa.local_heading(fb.heading))];
    let mut margin = f64::INFINITY;
    // near[x][h][i · N_x + u]: agent x's candidate i is within horizon h's thresholds of u.
    let near: Vec<Vec<Vec<bool>>> = agents
        .iter()
        .enumerate()
        .map(|(x, &(c, heading))| {
            let poses: Vec<Vec<(Point, f64)>> = c.trajectories.iter().map(|t| poses_along(t, heading)).collect();
            let scale = speed_scale_at(f64::from(pair.speeds[x]), &metrics);
            let chosen: Vec<bool> = (0..poses.len()).map(|i| kept.iter().any(|k| [k.0, k.1][x] == i)).collect();
            metrics
                .steps
                .iter()
                .map(|step| {
                    let at = |p: &[(Point, f64)]| p.get(step.measurement_step).or(p.last()).copied();
                    let mut near = Vec::with_capacity(poses.len() * poses.len());
                    for (i, pose_i) in poses.iter().enumerate() {
                        for pose_u in &poses {
                            near.push(match (at(pose_i), at(pose_u)) {
                                (Some((pi, _)), Some((pu, hu))) => {
                                    let error = [pi[0] - pu[0], pi[1] - pu[1]];
                                    if chosen[i] {
                                        margin = margin.min(miss_threshold_margin(error, hu, step, scale));
                                    }
                                    within_miss_thresholds(error, hu, step, scale)
                                }
                                _ => false,
                            });
                        }
                    }
                    near
                })
                .collect()
        })
        .collect();
    let (na, nb) = (agents[0].0.probs.len(), agents[1].0.probs.len());
    let horizons = metrics.steps.len().max(1) as f32;
    let mut chance = vec![0.0f32; kept.len()];
    for (near_a, near_b) in near[0].iter().zip(&near[1]) {
        for u in 0..na {
            for v in 0..nb {
                let mut hits = kept
                    .iter()
                    .enumerate()
                    .filter(|&(_, &(i, j))| near_a[i * na + u] && near_b[j * nb + v]);
                let p = belief[u * nb + v];
                if first_only {
                    if let Some((k, _)) = hits.next() {
                        chance[k] += p;
                    }
                } else {
                    hits.for_each(|(k, _)| chance[k] += p);
                }
            }
        }
    }
    (chance.iter().map(|c| c / horizons).collect(), margin as f32)
}

/// The clearance of two agents along two trajectories: the smallest over the steps of
/// their boxes' [`polygon_clearance`], metres (≤ 0: they overlap at some step).
pub fn pair_clearance(a: &[[Point; 4]], b: &[[Point; 4]]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| polygon_clearance(p, q))
        .fold(f64::INFINITY, f64::min)
}

/// Each candidate's boxes along its trajectory ([`boxes_along`]), both agents in A's
/// frame; `b_in_a` is B's candidates moved there.
fn candidate_boxes(pair: &PairCandidates, b_in_a: &Candidates) -> [Vec<Vec<[Point; 4]>>; 2] {
    let [fa, fb] = &pair.frames;
    let along = |c: &Candidates, heading: f64, size: [f32; 2]| -> Vec<Vec<[Point; 4]>> {
        c.trajectories.iter().map(|t| boxes_along(t, heading, size)).collect()
    };
    [
        along(pair.candidates[0], 0.0, pair.sizes[0]),
        along(b_in_a, fa.local_heading(fb.heading), pair.sizes[1]),
    ]
}

/// Which of the N_A × N_B candidate pairs (row-major, i · N_B + j) drive into each
/// other: their boxes overlap at some 2 Hz step ([`pair_clearance`] < 0). The pair
/// target's overlap penalty reads it (`pairs::pair_target`).
pub fn colliding_pairs(pair: &PairCandidates) -> Vec<bool> {
    let [fa, fb] = &pair.frames;
    let b_in_a = pair.candidates[1].in_frame(fb, fa);
    let [boxes_a, boxes_b] = candidate_boxes(pair, &b_in_a);
    boxes_a
        .iter()
        .flat_map(|a| boxes_b.iter().map(move |b| pair_clearance(a, b) < 0.0))
        .collect()
}

/// K pairs from the N × N joint scores: `logits` `[N·N]`, pair (i, j) at i·N + j.
pub fn joint_selection(pair: &PairCandidates, logits: &[f32], config: &ModelConfig) -> (PredictionRecord, Margins) {
    let n = pair.candidates[0].probs.len();
    let pairs: Vec<(usize, usize)> = (0..n).flat_map(|i| (0..n).map(move |j| (i, j))).collect();
    let probs = softmax(logits);
    select_and_record(pair, &pairs, logits, &probs, &probs, &config.selection)
}

/// K pairs from the product of each agent's top K, scored by the product of their
/// probabilities (Table 1's "Marginal").
pub fn marginal_selection(pair: &PairCandidates, config: &ModelConfig) -> (PredictionRecord, Margins) {
    product_selection(pair, config, config.selection.k)
}

/// K pairs from all N × N products of the agents' candidates, scored by the product of
/// their probabilities, by the joint mode's selection rule (`Mode::MarginalPool`).
pub fn marginal_pool_selection(pair: &PairCandidates, config: &ModelConfig) -> (PredictionRecord, Margins) {
    product_selection(pair, config, pair.candidates[0].probs.len().max(pair.candidates[1].probs.len()))
}

/// K pairs from the products of each agent's `per_agent` most likely candidates.
fn product_selection(pair: &PairCandidates, config: &ModelConfig, per_agent: usize) -> (PredictionRecord, Margins) {
    let [a, b] = pair.candidates;
    let log = |c: &Candidates| -> Vec<f32> { c.probs.iter().map(|p| p.ln()).collect() };
    let (la, lb) = (log(a), log(b));
    let (ta, tb) = (top_k(&la, per_agent), top_k(&lb, per_agent));
    let pairs: Vec<(usize, usize)> = ta.kept.iter().flat_map(|&i| tb.kept.iter().map(move |&j| (i, j))).collect();
    let rank: Vec<f32> = pairs.iter().map(|&(i, j)| la[i] + lb[j]).collect();
    let scores: Vec<f32> = pairs.iter().map(|&(i, j)| a.probs[i] * b.probs[j]).collect();
    // The agents' whole product, not only the pairs chosen from: the model's belief.
    let belief: Vec<f32> = a.probs.iter().flat_map(|&p| b.probs.iter().map(move |&q| p * q)).collect();
    let (record, margins) = select_and_record(pair, &pairs, &rank, &scores, &belief, &config.selection);
    (record, margins.min(ta.margins).min(tb.margins))
}

/// The K pairs of `pairs` by `rank` and their record. `scores` are the pairs'
/// probabilities, `belief` those of all N_A × N_B candidate pairs (row-major; the
/// hit rules draw from it).
fn select_and_record(
    pair: &PairCandidates,
    pairs: &[(usize, usize)],
    rank: &[f32],
    scores: &[f32],
    belief: &[f32],
    config: &SelectionConfig,
) -> (PredictionRecord, Margins) {
    let [fa, fb] = &pair.frames;
    let [a, b] = pair.candidates;
    // Both agents in A's frame for the distances (they are rigid-invariant anyway).
    let b_in_a = b.in_frame(fb, fa);
    let trajectories: Vec<[&[[f32; 2]]; 2]> = pairs
        .iter()
        .map(|&(i, j)| [a.trajectories[i].as_slice(), b_in_a.trajectories[j].as_slice()])
        .collect();
    let overlapping = config.avoid_overlap_m.map(|allowed| {
        let [boxes_a, boxes_b] = candidate_boxes(pair, &b_in_a);
        // How far each pair is from the overlap that demotes it.
        let room: Vec<f64> = pairs
            .iter()
            .map(|&(i, j)| pair_clearance(&boxes_a[i], &boxes_b[j]) + f64::from(allowed))
            .collect();
        Demotion {
            demoted: room.iter().map(|&r| r < 0.0).collect(),
            margin: room.iter().map(|&r| r.abs() as f32).collect(),
        }
    });
    let breaking = config.respect_right_of_way.then(|| rule_breaks(pair, &b_in_a, pairs)).flatten();
    // No demotion (the default, empty) demotes nothing: `or` with it changes nothing.
    let demoted = overlapping.unwrap_or_default().or(&breaking.unwrap_or_default());
    let selected = select_pairs(rank, &trajectories, &demoted, config);
    let mut margins = selected.margins;
    let own: Vec<f32> = match config.confidence {
        Confidence::Probability => selected.kept.iter().map(|&k| scores[k]).collect(),
        Confidence::Hit | Confidence::FirstHit => {
            let kept: Vec<(usize, usize)> = selected.kept.iter().map(|&k| pairs[k]).collect();
            let (chances, margin) = hit_probabilities(pair, &b_in_a, belief, &kept, config.confidence == Confidence::FirstHit);
            margins = margins.min(Margins { score: f32::INFINITY, distance: margin });
            chances
        }
    };
    // A demoted pair kept (too few others were separated) is no more confident than
    // the undemoted pairs chosen before it: the metrics' overlap takes the most
    // confident pair.
    let mut clear_floor = f32::INFINITY;
    let confidence: Vec<f32> = selected
        .kept
        .iter()
        .zip(&own)
        .map(|(&k, &c)| {
            if demoted.of(k) {
                c.min(clear_floor)
            } else {
                clear_floor = clear_floor.min(c);
                c
            }
        })
        .collect();
    // The hit rules' scores need not fall in the selection's order: the pairs go out
    // most confident first (stable, so equal scores keep it), and how near two
    // neighbours' scores came to swapping them is a decision's margin.
    let mut order: Vec<usize> = (0..confidence.len()).collect();
    if config.confidence != Confidence::Probability {
        order.sort_by(|&x, &y| confidence[y].total_cmp(&confidence[x]));
        for w in order.windows(2) {
            margins = margins.with_score_gap(confidence[w[0]].ln(), confidence[w[1]].ln());
        }
    }
    let record = PredictionRecord {
        scenario_id: pair.scenario_id.to_string(),
        agent_ids: pair.track_ids,
        pairs: order
            .iter()
            .map(|&o| (selected.kept[o], confidence[o]))
            .map(|(k, score)| {
                let (i, j) = pairs[k];
                ScoredPair {
                    score: f64::from(score),
                    trajectories: [world(fa, &a.trajectories[i]), world(fb, &b.trajectories[j])],
                }
            })
            .collect(),
        candidates: Some([0, 1].map(|x| AgentCandidates {
            probs: pair.candidates[x].probs.iter().map(|&p| f64::from(p)).collect(),
            trajectories: pair.candidates[x]
                .trajectories
                .iter()
                .map(|t| world(&pair.frames[x], t))
                .collect(),
        })),
        decisions: None,
    };
    (record, margins)
}

/// The pairs that break the junction's rule (`SelectionConfig::respect_right_of_way`):
/// those whose candidate that gives way (its target's link gives way to the other's,
/// [`PairRule`]) is first where the two trajectories meet ([`geometry::meeting`] within
/// [`geometry::PATHS_MEET_M`]), with each call's margin in metres. `None` without the
/// rule or the candidates' targets.
fn rule_breaks(pair: &PairCandidates, b_in_a: &Candidates, pairs: &[(usize, usize)]) -> Option<Demotion> {
    let (rule, targets) = (pair.rule?, pair.targets?);
    let flags = rule.flags_of(targets);
    let timed = |c: &Candidates| -> Vec<Vec<(usize, Point)>> {
        let point = |p: &[f32; 2]| [f64::from(p[0]), f64::from(p[1])];
        c.trajectories.iter().map(|t| t.iter().map(point).enumerate().collect()).collect()
    };
    let (a, b) = (timed(pair.candidates[0]), timed(b_in_a));
    let mut out = Demotion {
        demoted: vec![false; pairs.len()],
        margin: vec![f32::INFINITY; pairs.len()],
    };
    for (p, &(i, j)) in pairs.iter().enumerate() {
        let at = (i * targets[1].len() + j) * PAIR_RULE_FEATURES;
        let Some(&[a_gives_way, b_gives_way]) = flags.get(at..at + PAIR_RULE_FEATURES) else { continue };
        if a_gives_way == 0.0 && b_gives_way == 0.0 {
            continue;
        }
        let Some(m) = geometry::meeting(&a[i], &b[j]) else { continue };
        let meet = m.distance <= geometry::PATHS_MEET_M;
        let first_gives_way = if m.a_first() { a_gives_way } else { b_gives_way };
        out.demoted[p] = meet && first_gives_way != 0.0;
        let order = if meet { m.order_margin } else { f64::INFINITY };
        out.margin[p] = (m.distance - geometry::PATHS_MEET_M).abs().min(order) as f32;
    }
    Some(out)
}

/// A trajectory of an agent's frame in world coordinates (`f64`).
pub fn world(frame: &Frame, t: &[[f32; 2]]) -> Vec<[f64; 2]> {
    t.iter().map(|p| frame.to_world([f64::from(p[0]), f64::from(p[1])])).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::pairs::product_prior;
    use crate::scenario::FUTURE_STEPS;

    /// N = 8 straight candidates; the six most likely all end at the same point.
    fn agent(direction: [f32; 2]) -> Candidates {
        let end = |i: usize| if i < 6 { 10.0 } else { 10.0 + 20.0 * (i - 5) as f32 };
        Candidates {
            trajectories: (0..8)
                .map(|i| {
                    (1..=FUTURE_STEPS)
                        .map(|k| {
                            let t = end(i) * k as f32 / FUTURE_STEPS as f32;
                            [t * direction[0], t * direction[1]]
                        })
                        .collect()
                })
                .collect(),
            probs: (0..8).map(|i| 0.2 - 0.02 * i as f32).collect(),
        }
    }

    fn distinct_ends(record: &PredictionRecord) -> usize {
        let mut ends: Vec<[f64; 2]> = Vec::new();
        for p in &record.pairs {
            let [a, b] = &p.trajectories;
            let end = [a[FUTURE_STEPS - 1][0] + b[FUTURE_STEPS - 1][0], a[FUTURE_STEPS - 1][1] + b[FUTURE_STEPS - 1][1]];
            if ends.iter().all(|e| (e[0] - end[0]).abs() + (e[1] - end[1]).abs() > 1.0) {
                ends.push(end);
            }
        }
        ends.len()
    }

    #[test]
    fn only_the_pair_that_meets_at_the_crossing_collides() {
        // Two candidates each: drive 40 m ahead in 8 s, or stand. A starts at the
        // origin heading east, B 20 m east and 20 m south of it heading north: driving,
        // both reach (20, 0) at 4 s.
        let straight = |metres: f32| -> Vec<[f32; 2]> {
            (1..=FUTURE_STEPS).map(|k| [metres * k as f32 / FUTURE_STEPS as f32, 0.0]).collect()
        };
        let two = Candidates { trajectories: vec![straight(40.0), straight(0.0)], probs: vec![0.5, 0.5] };
        let pair = PairCandidates {
            scenario_id: "s",
            track_ids: [1, 2],
            frames: [Frame::world(), Frame::new([20.0, -20.0], std::f64::consts::FRAC_PI_2)],
            sizes: [[4.5, 1.8]; 2],
            speeds: [5.0; 2],
            candidates: [&two, &two],
            rule: None,
            targets: None,
        };
        assert_eq!(colliding_pairs(&pair), [true, false, false, false]);
        // B two seconds behind: A has cleared the crossing when B gets there.
        let late = PairCandidates { frames: [Frame::world(), Frame::new([20.0, -30.0], std::f64::consts::FRAC_PI_2)], ..pair };
        assert_eq!(colliding_pairs(&late), [false; 4]);
    }

    #[test]
    fn the_pool_reaches_candidates_beyond_each_agents_top_k() {
        let (a, b) = (agent([1.0, 0.0]), agent([0.0, 1.0]));
        let pair = PairCandidates {
            scenario_id: "s",
            track_ids: [1, 2],
            frames: [Frame::world(), Frame::world()],
            sizes: [[4.5, 1.8]; 2],
            speeds: [5.0; 2],
            candidates: [&a, &b],
            rule: None,
            targets: None,
        };
        // Both start at the origin and every pair's boxes overlap there: no demotion.
        let mut config = ModelConfig::default();
        config.selection.avoid_overlap_m = None;
        let (product, _) = marginal_selection(&pair, &config);
        let (pool, _) = marginal_pool_selection(&pair, &config);
        assert_eq!(product.pairs.len(), config.selection.k);
        assert_eq!(pool.pairs.len(), config.selection.k);
        assert_eq!(product.pairs[0], pool.pairs[0], "the most likely pair is the same");
        // The top 6 × 6 are one joint future; the pool finds distinct ones.
        assert_eq!(distinct_ends(&product), 1);
        assert!(distinct_ends(&pool) >= 4, "{}", distinct_ends(&pool));
    }

    /// Straight candidates at constant speeds, along the frame's x axis.
    fn straight(ends: &[f32], probs: &[f32]) -> Candidates {
        Candidates {
            trajectories: ends
                .iter()
                .map(|&end| (1..=FUTURE_STEPS).map(|k| [end * k as f32 / FUTURE_STEPS as f32, 0.0]).collect())
                .collect(),
            probs: probs.to_vec(),
        }
    }

    /// A's candidates: 40 m straight ahead, and alongside it `offset` metres to the left.
    fn alongside(offset: f32) -> Candidates {
        let mut two = straight(&[40.0, 40.0], &[0.5, 0.5]);
        two.trajectories[1].iter_mut().for_each(|p| p[1] += offset);
        two
    }

    fn view<'a>(a: &'a Candidates, b: &'a Candidates, speed: f32, frames: [Frame; 2]) -> PairCandidates<'a> {
        PairCandidates {
            scenario_id: "s",
            track_ids: [1, 2],
            frames,
            sizes: [[4.5, 1.8]; 2],
            speeds: [speed; 2],
            candidates: [a, b],
            rule: None,
            targets: None,
        }
    }

    #[test]
    fn a_hit_counts_the_pairs_within_the_speed_scaled_thresholds() {
        let (a, b) = (alongside(1.2), straight(&[30.0], &[1.0]));
        let frames = [Frame::world(), Frame::new([0.0, -20.0], 0.3)];
        let belief = [0.5, 0.5];
        let hits = |speed: f32, frames: [Frame; 2]| {
            let pair = view(&a, &b, speed, frames);
            hit_probabilities(&pair, &b.in_frame(&frames[1], &frames[0]), &belief, &[(0, 0), (1, 0)], false).0
        };
        // 1.2 m apart sideways: beyond 1.0 m at 3 s, within 1.8 and 3.0 m at 5 and 8 s.
        let fast = hits(15.0, frames);
        assert!(fast.iter().all(|&h| (h - (0.5 + 1.0 + 1.0) / 3.0).abs() < 1e-6), "{fast:?}");
        // Standing, the thresholds halve: within 1.5 m at 8 s only.
        let standing = hits(0.0, frames);
        assert!(standing.iter().all(|&h| (h - (0.5 + 0.5 + 1.0) / 3.0).abs() < 1e-6), "{standing:?}");
        // The same pair in another world frame.
        let moved = [Frame::new([100.0, 7.0], 2.0), Frame::new([100.0, -13.0], 2.3)];
        // The narrowest threshold test: 1.2 m against 1.0 m sideways at 3 s.
        let pair = view(&a, &b, 15.0, frames);
        let (_, margin) = hit_probabilities(&pair, &b.in_frame(&frames[1], &frames[0]), &belief, &[(0, 0), (1, 0)], false);
        assert!((margin - 0.2).abs() < 1e-5, "{margin}");
        let again = hits(15.0, moved);
        assert!(again.iter().zip(&fast).all(|(x, y)| (x - y).abs() < 1e-6), "{again:?}");
        // Far apart, a pair is a hit for itself alone.
        let apart = alongside(20.0);
        let pair = view(&apart, &b, 15.0, frames);
        let alone = hit_probabilities(&pair, &b.in_frame(&frames[1], &frames[0]), &belief, &[(0, 0), (1, 0)], false).0;
        assert_eq!(alone, [0.5, 0.5]);
        // Counted for the first pair it is a hit for alone, a drawn pair is counted once:
        // near (fast, from 5 s on) both go to the first kept pair.
        let pair = view(&a, &b, 15.0, frames);
        let first = hit_probabilities(&pair, &b.in_frame(&frames[1], &frames[0]), &belief, &[(0, 0), (1, 0)], true).0;
        let want = [(0.5 + 1.0 + 1.0) / 3.0, 0.5 / 3.0];
        assert!(first.iter().zip(want).all(|(x, y)| (x - y).abs() < 1e-6), "{first:?}");
    }

    #[test]
    fn the_hit_rule_keeps_the_pairs_and_raises_their_scores() {
        let ends = [40.0, 39.0, 20.0, 10.0, 0.5];
        let probs = [0.3, 0.25, 0.2, 0.15, 0.1];
        let (a, b) = (straight(&ends, &probs), straight(&ends, &probs));
        let pair = view(&a, &b, 8.0, [Frame::world(), Frame::new([30.0, 30.0], 1.0)]);
        let logits: Vec<f32> = (0..25).map(|k| ((k * 7) % 11) as f32 * 0.3).collect();
        let mut config = ModelConfig::default();
        let select = |mode: usize, config: &ModelConfig| match mode {
            0 => joint_selection(&pair, &logits, config),
            1 => marginal_pool_selection(&pair, config),
            _ => marginal_selection(&pair, config),
        };
        for mode in 0..3 {
            config.selection.confidence = Confidence::Probability;
            let (plain, plain_margins) = select(mode, &config);
            config.selection.confidence = Confidence::FirstHit;
            let (first, first_margins) = select(mode, &config);
            config.selection.confidence = Confidence::Hit;
            let (hit, hit_margins) = select(mode, &config);
            // The same pairs, most confident first under the hit rules.
            let score_of = |r: &PredictionRecord, p: &ScoredPair| -> f64 {
                let found: Vec<&ScoredPair> = r.pairs.iter().filter(|q| q.trajectories == p.trajectories).collect();
                assert_eq!(found.len(), 1, "every pair once");
                found[0].score
            };
            assert_eq!(plain.pairs.len(), config.selection.k);
            assert_eq!(hit.pairs.len(), plain.pairs.len());
            assert_eq!(first.pairs.len(), plain.pairs.len());
            for r in [&hit, &first] {
                assert!(r.pairs.windows(2).all(|w| w[0].score >= w[1].score), "most confident first");
            }
            for p in &plain.pairs {
                let (h, f) = (score_of(&hit, p), score_of(&first, p));
                assert!(h >= p.score - 1e-7 && h <= 1.0 + 1e-6, "{h} vs {}", p.score);
                // No pair is a drawn future's first hit more often than it is a hit.
                assert!(f <= h + 1e-7, "{f} vs {h}");
            }
            let total: f64 = first.pairs.iter().map(|p| p.score).sum();
            assert!(total <= 1.0 + 1e-5, "{total}");
            // The selection's first pair is first for all its hits.
            let chosen_first = &plain.pairs[0];
            assert_eq!(score_of(&first, chosen_first), score_of(&hit, chosen_first));
            for m in [hit_margins, first_margins] {
                assert!(m.score <= plain_margins.score && m.distance <= plain_margins.distance);
            }
            // Candidates 1 m apart at the end (39 and 40 m) are hits for each other.
            assert!(plain.pairs.iter().any(|p| score_of(&hit, p) > p.score + 1e-3));
        }
    }

    #[test]
    fn a_pair_whose_candidate_that_gives_way_goes_first_is_chosen_last() {
        // A drives east from the origin and reaches the crossing (20, 0) at step 20
        // (80 m in 8 s), or stands; B drives north from 20 m south of it and gets there at
        // step 10 (160 m) or step 40 (40 m).
        let (a, b) = (straight(&[80.0, 0.0], &[0.9, 0.1]), straight(&[40.0, 160.0], &[0.6, 0.4]));
        let rule = |a_gives_way: f32, b_gives_way: f32| PairRule {
            target_links: [vec![0.0, -1.0], vec![0.0, 0.0]],
            links: [1, 1],
            flags: vec![a_gives_way, b_gives_way],
        };
        let (a_yields, b_yields) = (rule(1.0, 0.0), rule(0.0, 1.0));
        let frames = [Frame::world(), Frame::new([20.0, -20.0], std::f64::consts::FRAC_PI_2)];
        let base = view(&a, &b, 5.0, frames).drawn_to([&[0, 1], &[0, 1]]);
        // Pair (i, j) at i·2 + j: A's crossing with B's slow candidate ranks first.
        let logits = [3.0, 2.0, 1.0, 0.0];
        let mut config = ModelConfig::default();
        config.selection.k = 1;
        config.selection.avoid_overlap_m = None;
        let b_end = |r: &PredictionRecord| r.pairs[0].trajectories[1][FUTURE_STEPS - 1][1];
        let chosen = |rule: Option<&PairRule>, config: &ModelConfig| b_end(&joint_selection(&PairCandidates { rule, ..base }, &logits, config).0);
        // Without the selection that respects it, the rule changes nothing.
        assert!((chosen(Some(&a_yields), &config) - 20.0).abs() < 1e-3);
        config.selection.respect_right_of_way = true;
        // A gives way and is first at the crossing with B's slow candidate: that pair goes
        // after B's fast one, which is there first.
        assert!((chosen(Some(&a_yields), &config) - 140.0).abs() < 1e-3);
        // B gives way: the fast B breaks the rule instead, and the slow one stays first.
        assert!((chosen(Some(&b_yields), &config) - 20.0).abs() < 1e-3);
        // Without the map's rule nothing is demoted.
        assert!((chosen(None, &config) - 20.0).abs() < 1e-3);

        let b_in_a = b.in_frame(&frames[1], &frames[0]);
        let pairs = [(0, 0), (0, 1), (1, 0), (1, 1)];
        let a_yielding = PairCandidates { rule: Some(&a_yields), ..base };
        let breaks = rule_breaks(&a_yielding, &b_in_a, &pairs).expect("rule and targets");
        // A's standing candidate has no link (its target's slot is −1) and never meets B.
        assert_eq!(breaks.demoted, [true, false, false, false]);
        assert!(breaks.margin[0] > 1.0 && breaks.margin[1] > 1.0, "{:?}", breaks.margin);
        assert_eq!(&breaks.margin[2..], [f32::INFINITY; 2]);
        // A candidate whose target is not known reads no link.
        let unknown = PairCandidates { targets: Some([&[usize::MAX, 1], &[0, 1]]), ..a_yielding };
        assert_eq!(rule_breaks(&unknown, &b_in_a, &pairs).unwrap().demoted, [false; 4]);
        assert!(rule_breaks(&PairCandidates { targets: None, ..a_yielding }, &b_in_a, &pairs).is_none());
    }

    #[test]
    fn a_pair_whose_boxes_meet_at_the_crossing_is_chosen_last() {
        // A drives east from the origin, B north from 20 m south of A's path; at their
        // fastest candidates (40 m in 8 s) both reach the crossing (20, 0) at 4 s.
        let ends = [40.0, 20.0, 10.0];
        let (a, b) = (straight(&ends, &[0.5, 0.3, 0.2]), straight(&ends, &[0.5, 0.3, 0.2]));
        let pair = PairCandidates {
            scenario_id: "s",
            track_ids: [1, 2],
            frames: [Frame::world(), Frame::new([20.0, -20.0], std::f64::consts::FRAC_PI_2)],
            sizes: [[4.5, 1.8]; 2],
            speeds: [5.0; 2],
            candidates: [&a, &b],
            rule: None,
            targets: None,
        };
        let boxes = |c: &Candidates, heading: f64| -> Vec<Vec<[Point; 4]>> {
            c.trajectories.iter().map(|t| boxes_along(t, heading, [4.5, 1.8])).collect()
        };
        let b_in_a = b.in_frame(&pair.frames[1], &pair.frames[0]);
        let (boxes_a, boxes_b) = (boxes(&a, 0.0), boxes(&b_in_a, std::f64::consts::FRAC_PI_2));
        assert!(pair_clearance(&boxes_a[0], &boxes_b[0]) < 0.0, "they meet at 4 s");
        assert!(pair_clearance(&boxes_a[0], &boxes_b[1]) > 2.0, "B is 10 m short of the crossing then");

        let logits: Vec<f32> = product_prior(&a.probs, &b.probs);
        let mut config = ModelConfig::default();
        let (avoiding, margins) = joint_selection(&pair, &logits, &config);
        let end_of = |p: &ScoredPair, x: usize| p.trajectories[x][FUTURE_STEPS - 1];
        // The best clear pair: A's fastest with B's second (0.15, before (1, 0) by index).
        let first = &avoiding.pairs[0];
        assert!((end_of(first, 0)[0] - 40.0).abs() < 1e-3 && (end_of(first, 1)[1] - 0.0).abs() < 1e-3, "{first:?}");
        assert!(avoiding.pairs.iter().all(|p| p.score <= first.score + 1e-12));
        assert!(margins.distance.is_finite() && margins.distance > 0.0);
        config.selection.avoid_overlap_m = None;
        let (plain, _) = joint_selection(&pair, &logits, &config);
        let first = &plain.pairs[0];
        assert!((end_of(first, 0)[0] - 40.0).abs() < 1e-3 && (end_of(first, 1)[1] - 20.0).abs() < 1e-3, "{first:?}");
    }
}
