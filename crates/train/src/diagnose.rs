//! Whether the scorers learned: each scorer's cross-entropy against its soft training
//! target, minus the target's own entropy (the part of the loss no scorer can remove),
//! beside the same excess for a uniform guess; where the best of the N² pairs ranks
//! under the pair scores; and, per agent, where the best of its N final candidates ranks
//! under their probabilities and how far those are from uniform. Each ranking stands
//! beside a non-learned one of the same candidates: nearest to where constant velocity
//! ends first.
//!
//! The targets are soft (softmax of −distance / α), so a raw cross-entropy compared with
//! ln N says nothing: a target spread over many near-equal candidates has a large
//! entropy whatever the scorer does. The excess CE − H(target) is the KL divergence of
//! the scorer from the target: 0 for a perfect scorer, ln N − H for the uniform one.

use burn::tensor::activation::log_softmax;
use prospect_core::cpu::ops::softmax;
use prospect_core::model::candidates::{Candidates, PairCandidates, colliding_pairs};
use prospect_core::model::config::{ModelConfig, Stage};
pub use prospect_core::model::input::{MOVED_M, Motion, STOPPED_SPEED, TURN_RAD};
use prospect_core::model::input::{AgentInput, LANE_REACHABLE, PAIR_RULE_FEATURES, PairInput, Truth, state_speed};
use prospect_core::model::pairs::{l_inf, pair_loss};
use prospect_core::model::selection::rank_order;
use serde::Serialize;

use crate::forward::{self, HeadsOutput, to_vec};
use crate::predict::{INFERENCE_BATCH, Predictor};
use crate::sample::AgentBatch;

/// One scorer's fit to its soft targets, averaged over the samples.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ScorerFit {
    pub samples: usize,
    /// Choices per sample (M trajectories, N² pairs).
    pub choices: usize,
    /// Mean CE(target, scorer) − H(target), nats.
    pub excess: f64,
    /// Mean CE(target, uniform) − H(target) = ln choices − H(target), nats.
    pub uniform_excess: f64,
    /// Mean H(target), nats.
    pub target_entropy: f64,
}

impl ScorerFit {
    /// 1 − excess / uniform excess: 0 for the uniform guess, 1 for the target itself.
    pub fn learned(&self) -> f64 {
        if self.uniform_excess > 0.0 {
            1.0 - self.excess / self.uniform_excess
        } else {
            0.0
        }
    }
}

/// Ranks (1 = first) of the best pair among the N² — the pair nearest the truth by the
/// pair target's distance — under a ranking of all N² pairs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BestPairRank {
    pub pairs: usize,
    pub n2: usize,
    pub median: f64,
    pub p90: f64,
    /// The share ranked within the first K = 6.
    pub within_k: f64,
}

/// Per agent, the rank (1 = first) of the best of its N final candidates — the one
/// nearest the truth by l∞ — under a ranking of the candidates.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CandidateRank {
    pub agents: usize,
    pub n: usize,
    pub median: f64,
    pub mean: f64,
    /// The share of agents whose best candidate is ranked first.
    pub first: f64,
    /// Mean entropy of the N probabilities, nats (ln N for a uniform guess); none for a
    /// ranking without probabilities.
    pub entropy: Option<f64>,
}

/// How the N² candidate pairs that drive into each other (their boxes overlap at a
/// 2 Hz step: `candidates::colliding_pairs`) weigh in the targets and the scores; the
/// tops are the score-only ones, before the selection's overlap rule.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairCollisions {
    pub pairs: usize,
    /// Mean share of the N² pairs that collide.
    pub colliding: f64,
    /// Mean mass on them of the paper's target D (no overlap penalty).
    pub target_mass: f64,
    /// Of softmax(pair logits).
    pub joint_mass: f64,
    /// Of the marginal product p_A · p_B of the same candidates.
    pub product_mass: f64,
    /// The share of samples whose best pair (the first under the paper's D) collides.
    pub best_pair: f64,
    /// Whose first pair under the pair scores collides.
    pub top_joint: f64,
    /// Whose first pair under the product collides.
    pub top_product: f64,
}

/// How often the junction's rule between two candidates' links is set among the final
/// candidate pairs, and what weight it carries (joint models with `pair_rule`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairRuleReach {
    pub pairs: usize,
    /// The share of samples with at least one of the N² pairs flagged (either flag).
    pub any: f64,
    /// Mean share of the N² pairs flagged.
    pub flagged: f64,
    /// Mean mass on them of the pair target D.
    pub target_mass: f64,
    /// Of softmax(pair logits).
    pub joint_mass: f64,
    /// The share of samples whose best pair (the first under D) is flagged.
    pub best_pair: f64,
}

#[derive(Default)]
struct RuleSum {
    pairs: usize,
    any: usize,
    flagged: f64,
    masses: [f64; 2],
    best: usize,
}

impl RuleSum {
    /// One sample: which of its N² pairs are flagged, its target D and pair scores.
    fn add(&mut self, flagged: &[bool], target: &[f32], scores: &[f32]) {
        let on = |p: &[f32]| flagged.iter().zip(p).filter(|(f, _)| **f).map(|(_, &x)| f64::from(x)).sum::<f64>();
        self.pairs += 1;
        self.any += usize::from(flagged.contains(&true));
        self.flagged += flagged.iter().filter(|&&f| f).count() as f64 / flagged.len().max(1) as f64;
        self.masses[0] += on(target);
        self.masses[1] += on(scores);
        self.best += usize::from(flagged.get(rank_order(target)[0]).copied().unwrap_or(false));
    }

    fn summary(&self) -> PairRuleReach {
        let n = self.pairs.max(1) as f64;
        PairRuleReach {
            pairs: self.pairs,
            any: self.any as f64 / n,
            flagged: self.flagged / n,
            target_mass: self.masses[0] / n,
            joint_mass: self.masses[1] / n,
            best_pair: self.best as f64 / n,
        }
    }
}

#[derive(Default)]
struct CollisionSum {
    pairs: usize,
    colliding: f64,
    masses: [f64; 3],
    firsts: [usize; 3],
}

impl CollisionSum {
    /// One sample: its collision flags, and the target, pair-score and product
    /// distributions over the same pairs; `best` is the target's first pair.
    fn add(&mut self, colliding: &[bool], [target, joint, product]: [&[f32]; 3]) {
        let mass = |p: &[f32]| p.iter().zip(colliding).filter(|(_, c)| **c).map(|(&x, _)| f64::from(x)).sum::<f64>();
        let first_collides = |p: &[f32]| usize::from(rank_order(p).first().is_some_and(|&k| colliding[k]));
        self.pairs += 1;
        self.colliding += colliding.iter().filter(|&&c| c).count() as f64 / colliding.len().max(1) as f64;
        for (sum, p) in self.masses.iter_mut().zip([target, joint, product]) {
            *sum += mass(p);
        }
        for (sum, p) in self.firsts.iter_mut().zip([target, joint, product]) {
            *sum += first_collides(p);
        }
    }

    fn summary(&self) -> PairCollisions {
        let n = self.pairs.max(1) as f64;
        PairCollisions {
            pairs: self.pairs,
            colliding: self.colliding / n,
            target_mass: self.masses[0] / n,
            joint_mass: self.masses[1] / n,
            product_mass: self.masses[2] / n,
            best_pair: self.firsts[0] as f64 / n,
            top_joint: self.firsts[1] as f64 / n,
            top_product: self.firsts[2] as f64 / n,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Diagnosis {
    /// The trajectory scorer over the M trajectories, both agents of every pair, where
    /// it ranks the final candidates: on the encoder's agent encoding for marginal
    /// models, on the encoding after the last joint layer for joint ones.
    pub trajectory_scorer: ScorerFit,
    /// Joint models: the same heads on the encoder's encoding, before the joint block
    /// (the first candidates, which only feed the other agent's keys and values).
    pub trajectory_scorer_first_pass: Option<ScorerFit>,
    /// The pair scorer over the N² pairs of the final candidates (joint models).
    pub pair_scorer: Option<ScorerFit>,
    /// The best pair's rank under the pair scores (joint models).
    pub best_pair_rank_joint: Option<BestPairRank>,
    /// Its rank under the marginal product p_A · p_B of the same N × N candidates.
    pub best_pair_rank_product: Option<BestPairRank>,
    /// Its rank when the pairs are ordered by the sum of the agents' squared distances
    /// from their candidate's endpoint to constant velocity's (joint models).
    pub best_pair_rank_constant_velocity: Option<BestPairRank>,
    /// The candidate pairs that collide (joint models).
    pub collisions: Option<PairCollisions>,
    /// The candidate pairs the junction's rule flags (joint models with `pair_rule`).
    pub pair_rule: Option<PairRuleReach>,
    /// Each agent's final candidates: the joint block's for joint models, duplicate
    /// rejection's of the marginal heads for marginal ones.
    pub best_candidate_rank: CandidateRank,
    /// The same candidates ordered by how near their endpoint comes to constant
    /// velocity's: what a ranking that learned nothing but the agent's motion would do.
    pub best_candidate_rank_constant_velocity: CandidateRank,
    /// Both rankings per class of what the agent's future does.
    pub by_motion: Vec<MotionRank>,
}

fn entropy(p: &[f32]) -> f64 {
    -p.iter()
        .filter(|&&x| x > 0.0)
        .map(|&x| f64::from(x) * f64::from(x).ln())
        .sum::<f64>()
}

#[derive(Default)]
struct FitSum {
    samples: usize,
    choices: usize,
    excess: f64,
    uniform: f64,
    entropy: f64,
}

impl FitSum {
    fn add(&mut self, logits: &[f32], target: &[f32]) {
        let h = entropy(target);
        self.samples += 1;
        self.choices = logits.len();
        self.excess += f64::from(pair_loss(logits, target)) - h;
        self.uniform += (logits.len() as f64).ln() - h;
        self.entropy += h;
    }

    /// Agent `x` of every pair of `chunk`: the scores of the M trajectories of `heads`
    /// against the training target softmax(−D / α), D their l∞ to the truth.
    fn add_trajectories(&mut self, heads: &HeadsOutput, chunk: &[&PairInput], x: usize, config: &ModelConfig) {
        let scale = config.coordinate_scale;
        let [b, m, t, _] = heads.trajectories.dims();
        let points = to_vec(heads.trajectories.clone());
        let logits = to_vec(log_softmax(heads.score_logits.clone(), 1));
        for (i, sample) in chunk.iter().enumerate().take(b) {
            let truth = sample.agents[x].truth.as_ref().expect("pairs with a future");
            let future = truth.future_points();
            let distances: Vec<f32> = points[i * m * t * 2..(i + 1) * m * t * 2]
                .chunks_exact(t * 2)
                .map(|traj| {
                    let traj: Vec<[f32; 2]> = traj.chunks_exact(2).map(|p| [p[0] * scale, p[1] * scale]).collect();
                    l_inf(&traj, &future, &truth.valid)
                })
                .collect();
            let target = softmax(&distances.iter().map(|d| -d / config.score_alpha).collect::<Vec<_>>());
            self.add(&logits[i * m..(i + 1) * m], &target);
        }
    }

    fn fit(&self) -> ScorerFit {
        let n = self.samples.max(1) as f64;
        ScorerFit {
            samples: self.samples,
            choices: self.choices,
            excess: self.excess / n,
            uniform_excess: self.uniform / n,
            target_entropy: self.entropy / n,
        }
    }
}

/// 1-based rank of `best` under `scores` (ties by index, as every selection breaks them).
fn rank_of(scores: &[f32], best: usize) -> usize {
    rank_order(scores).iter().position(|&k| k == best).expect("best is an index") + 1
}

/// The `q` quantile of sorted ranks (the nearest rank; NaN when there are none).
fn quantile(sorted: &[usize], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize] as f64
}

fn ranks(mut r: Vec<usize>, n2: usize) -> BestPairRank {
    r.sort_unstable();
    BestPairRank {
        pairs: r.len(),
        n2,
        median: quantile(&r, 0.5),
        p90: quantile(&r, 0.9),
        within_k: r.iter().filter(|&&x| x <= 6).count() as f64 / r.len().max(1) as f64,
    }
}

/// Scores of candidates by how near their endpoint comes to `end` (constant velocity's):
/// minus the squared distance, so the nearest scores highest.
fn nearness_to(candidates: &Candidates, end: [f32; 2]) -> Vec<f32> {
    candidates
        .trajectories
        .iter()
        .map(|t| t.last().map_or(f32::NEG_INFINITY, |e| -((e[0] - end[0]).powi(2) + (e[1] - end[1]).powi(2))))
        .collect()
}

/// The agents of one [`Motion`] class: their best candidate's rank, as
/// [`CandidateRank`], and how far the best candidate and constant velocity end from the
/// truth.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MotionRank {
    pub motion: Motion,
    /// The class's share of all agents.
    pub share: f64,
    pub by_probability: CandidateRank,
    pub by_constant_velocity: CandidateRank,
    /// Median distance, m, from the best candidate's endpoint to the true one.
    pub best_candidate_fde: f64,
    /// The same for constant velocity's endpoint.
    pub constant_velocity_fde: f64,
    /// Median distance, m, from the true endpoint to the nearest of the agent's
    /// targets (all T sampled on the lanes, before the target head picks M): what the
    /// candidates could reach at best.
    pub nearest_target: f64,
    /// Median distance, m, from the true endpoint to the nearest end of the M
    /// trajectories (before duplicate rejection keeps N).
    pub nearest_trajectory: f64,
    /// The median rank (1 = first) of that nearest trajectory among the M under the
    /// trajectory scores: duplicate rejection keeps N of the M in score order.
    pub nearest_trajectory_rank: f64,
    /// The share of the agents whose nearest trajectory ranks within the first N.
    pub nearest_trajectory_within_n: f64,
    /// To the nearest predicted endpoint (target + offset) of the head's top M targets.
    pub nearest_top_m_target: f64,
    /// The same for the spread selections of M targets, one per [`SPREAD_RADII_M`].
    pub nearest_spread_target: [f64; SPREAD_RADII_M.len()],
    /// The share of the agents whose nearest target lies on a lane they can reach
    /// (`lanes::reachable`, a feature of every target).
    pub nearest_target_reachable: f64,
}

/// One agent's candidates, as the rankings see them.
struct AgentRanks {
    motion: Motion,
    by_probability: usize,
    by_constant_velocity: usize,
    entropy: f64,
    best_fde: f32,
    constant_velocity_fde: f32,
    reach: Option<Reach>,
}

#[derive(Default)]
struct CandidateSum {
    agents: Vec<AgentRanks>,
    n: usize,
}

fn distance(a: [f32; 2], b: [f32; 2]) -> f32 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

fn median(mut x: Vec<f32>) -> f64 {
    if x.is_empty() {
        return f64::NAN;
    }
    x.sort_unstable_by(f32::total_cmp);
    let n = x.len();
    (f64::from(x[(n - 1) / 2]) + f64::from(x[n / 2])) / 2.0
}

impl CandidateSum {
    /// One agent's final candidates; `reach` how near its targets and heads came.
    fn add(&mut self, candidates: &Candidates, agent: &AgentInput, reach: Reach) {
        let truth = agent.truth.as_ref().expect("pairs with a future");
        let motion = Motion::of(state_speed(&agent.state), truth);
        self.add_ranks(candidates, truth, agent.constant_velocity_end, motion, Some(reach));
    }

    fn add_ranks(
        &mut self,
        candidates: &Candidates,
        truth: &Truth,
        constant_velocity_end: [f32; 2],
        motion: Motion,
        reach: Option<Reach>,
    ) {
        let future = truth.future_points();
        let distances: Vec<f32> = candidates.trajectories.iter().map(|t| -l_inf(t, &future, &truth.valid)).collect();
        let Some(&best) = rank_order(&distances).first() else { return };
        let best_end = candidates.trajectories[best].last().copied().unwrap_or([f32::NAN; 2]);
        self.agents.push(AgentRanks {
            motion,
            by_probability: rank_of(&candidates.probs, best),
            by_constant_velocity: rank_of(&nearness_to(candidates, constant_velocity_end), best),
            entropy: entropy(&candidates.probs),
            best_fde: distance(best_end, truth.endpoint),
            constant_velocity_fde: distance(constant_velocity_end, truth.endpoint),
            reach,
        });
        self.n = candidates.probs.len();
    }

    /// The ranks of `agents` under the probabilities, and under nearness to constant
    /// velocity.
    fn summarise(&self, agents: &[&AgentRanks]) -> [CandidateRank; 2] {
        let summary = |mut ranks: Vec<usize>, entropy: Option<f64>| {
            ranks.sort_unstable();
            let count = ranks.len().max(1) as f64;
            CandidateRank {
                agents: ranks.len(),
                n: self.n,
                median: quantile(&ranks, 0.5),
                mean: ranks.iter().sum::<usize>() as f64 / count,
                first: ranks.iter().filter(|&&r| r == 1).count() as f64 / count,
                entropy: entropy.map(|h| h / count),
            }
        };
        [
            summary(agents.iter().map(|a| a.by_probability).collect(), Some(agents.iter().map(|a| a.entropy).sum())),
            summary(agents.iter().map(|a| a.by_constant_velocity).collect(), None),
        ]
    }

    /// Every agent's ranks: under the probabilities, and under nearness to constant velocity.
    fn rank(&self) -> [CandidateRank; 2] {
        self.summarise(&self.agents.iter().collect::<Vec<_>>())
    }

    /// The same per [`Motion`] class (the classes no agent has left out).
    fn by_motion(&self) -> Vec<MotionRank> {
        Motion::ALL
            .into_iter()
            .filter_map(|motion| {
                let agents: Vec<&AgentRanks> = self.agents.iter().filter(|a| a.motion == motion).collect();
                if agents.is_empty() {
                    return None;
                }
                let [by_probability, by_constant_velocity] = self.summarise(&agents);
                let covered: Vec<&Reach> = agents.iter().filter_map(|a| a.reach.as_ref()).collect();
                let reach_median = |f: &dyn Fn(&Reach) -> f32| median(covered.iter().map(|c| f(c)).collect());
                Some(MotionRank {
                    motion,
                    share: agents.len() as f64 / self.agents.len() as f64,
                    by_probability,
                    by_constant_velocity,
                    best_candidate_fde: median(agents.iter().map(|a| a.best_fde).collect()),
                    constant_velocity_fde: median(agents.iter().map(|a| a.constant_velocity_fde).collect()),
                    nearest_target: reach_median(&|c| c.nearest_target),
                    nearest_target_reachable: covered.iter().filter(|c| c.reachable).count() as f64
                        / covered.len().max(1) as f64,
                    nearest_trajectory: reach_median(&|c| c.trajectories),
                    nearest_trajectory_rank: reach_median(&|c| c.trajectory_rank as f32),
                    nearest_trajectory_within_n: covered.iter().filter(|c| c.trajectory_rank <= self.n).count() as f64
                        / covered.len().max(1) as f64,
                    nearest_top_m_target: reach_median(&|c| c.top_m),
                    nearest_spread_target: std::array::from_fn(|k| reach_median(&|c| c.spread[k])),
                })
            })
            .collect()
    }
}

/// Radii, m, of the spread selections of M targets [`spread_top`] measures.
pub const SPREAD_RADII_M: [f32; 2] = [2.0, 4.0];

/// The M targets a selection keeps: the best by `scores` whose `points` lie at least
/// `radius` apart, then, if fewer than `m` do, the best of the rest. The head keeps
/// the plain top M (radius 0); a spread selection keeps the branches of a junction
/// that a top M crowded onto one lane would drop.
pub fn spread_top(scores: &[f32], points: &[[f32; 2]], m: usize, radius: f32) -> Vec<usize> {
    let order = rank_order(scores);
    let mut kept: Vec<usize> = Vec::with_capacity(m);
    for &k in &order {
        if kept.len() == m {
            return kept;
        }
        if kept.iter().all(|&j| distance(points[j], points[k]) >= radius) {
            kept.push(k);
        }
    }
    for &k in &order {
        if kept.len() == m {
            break;
        }
        if !kept.contains(&k) {
            kept.push(k);
        }
    }
    kept
}

/// How near the truth an agent's targets and each step of the heads come, m: the
/// nearest of its T targets, the nearest end of the M trajectories, and the nearest
/// predicted endpoint (target + offset) among the M targets kept by the head's top M
/// and by spread selections.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Reach {
    nearest_target: f32,
    /// Whether the nearest target lies on a lane the agent can reach (the last of its
    /// features).
    reachable: bool,
    trajectories: f32,
    /// The rank (1 = first) of that nearest trajectory among the M under their scores.
    trajectory_rank: usize,
    top_m: f32,
    spread: [f32; SPREAD_RADII_M.len()],
}

/// [`Reach`] per sample of `chunk`, agent `x`, of `heads` (computed on those agents' targets).
fn reach_of(heads: &HeadsOutput, chunk: &[&PairInput], x: usize, config: &ModelConfig) -> Vec<Reach> {
    let scale = config.coordinate_scale;
    let [b, m, t, _] = heads.trajectories.dims();
    let [_, targets] = heads.target_logits.dims();
    let points = to_vec(heads.trajectories.clone());
    let scores = to_vec(heads.score_logits.clone());
    let logits = to_vec(heads.target_logits.clone());
    let offsets = to_vec(heads.offsets.clone());
    (0..b.min(chunk.len()))
        .map(|i| {
            let agent = &chunk[i].agents[x];
            let end = agent.truth.as_ref().expect("pairs with a future").endpoint;
            let nearest = |ends: &mut dyn Iterator<Item = [f32; 2]>| ends.map(|e| distance(e, end)).fold(f32::INFINITY, f32::min);
            let at = |k: usize| ((i * m + k) * t + t - 1) * 2;
            let ends: Vec<f32> = (0..m).map(|k| distance([points[at(k)] * scale, points[at(k) + 1] * scale], end)).collect();
            let trajectories = ends.iter().copied().fold(f32::INFINITY, f32::min);
            let trajectory_rank = ends
                .iter()
                .position(|&d| d == trajectories)
                .map_or(0, |k| rank_of(&scores[i * m..(i + 1) * m], k));
            // Only the real targets compete (the padding's logits are masked).
            let real: Vec<usize> = (0..targets.min(agent.target_mask.len())).filter(|&k| agent.target_mask[k]).collect();
            let predicted: Vec<[f32; 2]> = real
                .iter()
                .map(|&k| {
                    let (p, o) = (&agent.targets[2 * k..2 * k + 2], &offsets[(i * targets + k) * 2..(i * targets + k) * 2 + 2]);
                    [(p[0] + o[0]) * scale, (p[1] + o[1]) * scale]
                })
                .collect();
            let (nearest_target, reachable) = real
                .iter()
                .map(|&k| {
                    let p = &agent.targets[2 * k..2 * k + 2];
                    (distance([p[0] * scale, p[1] * scale], end), agent.target_features[k * config.target_features() + LANE_REACHABLE] > 0.5)
                })
                .fold((f32::INFINITY, false), |best, next| if next.0 < best.0 { next } else { best });
            let target_scores: Vec<f32> = real.iter().map(|&k| logits[i * targets + k]).collect();
            let kept =
                |radius: f32| nearest(&mut spread_top(&target_scores, &predicted, m, radius).into_iter().map(|k| predicted[k]));
            Reach { nearest_target, reachable, trajectories, trajectory_rank, top_m: kept(0.0), spread: SPREAD_RADII_M.map(kept) }
        })
        .collect()
}

/// The diagnosis of `predictor` on pairs with a future.
pub fn diagnose(predictor: &Predictor, samples: &[PairInput]) -> Diagnosis {
    let (model, config, device) = (&predictor.model, &predictor.config, &predictor.device);
    let (mut trajectory, mut first_pass) = (FitSum::default(), FitSum::default());
    let mut pair = FitSum::default();
    let (mut joint_ranks, mut product_ranks, mut constant_velocity_ranks) = (Vec::new(), Vec::new(), Vec::new());
    let mut candidates = CandidateSum::default();
    let mut collisions = CollisionSum::default();
    let mut rule = RuleSum::default();
    // The paper's D, whatever penalty the model was trained with.
    let paper = ModelConfig { pair_overlap_penalty: 0.0, ..config.clone() };
    let usable: Vec<&PairInput> = samples.iter().filter(|p| p.has_truth()).collect();
    for chunk in usable.chunks(INFERENCE_BATCH) {
        let batches = [0, 1].map(|x| {
            let agents: Vec<_> = chunk.iter().map(|p| &p.agents[x]).collect();
            AgentBatch::new(&agents, config, device)
        });
        for (x, batch) in batches.iter().enumerate() {
            let encoded = model.encoder.forward(batch);
            let heads = forward::heads(model, encoded.agent, batch, config);
            if config.stage == Stage::Joint {
                first_pass.add_trajectories(&heads, chunk, x, config);
            } else {
                trajectory.add_trajectories(&heads, chunk, x, config);
                let reach = reach_of(&heads, chunk, x, config);
                for ((sample, c), reach) in chunk.iter().zip(forward::candidates(&heads, config).candidates).zip(reach) {
                    candidates.add(&c, &sample.agents[x], reach);
                }
            }
        }
        if config.stage != Stage::Joint {
            continue;
        }
        let output = forward::joint(model, chunk, &batches, config, false, device);
        let n = config.n;
        let pair_logits = to_vec(output.pair_logits.clone());
        for (x, heads) in output.last_heads.iter().enumerate() {
            trajectory.add_trajectories(heads, chunk, x, config);
        }
        let reach = [0, 1].map(|x| reach_of(&output.last_heads[x], chunk, x, config));
        for (i, sample) in chunk.iter().enumerate() {
            let target = forward::pair_target_of(&output, i, sample, config);
            let logits = &pair_logits[i * n * n..(i + 1) * n * n];
            pair.add(logits, &target);
            let best = rank_order(&target)[0];
            joint_ranks.push(rank_of(logits, best));
            let [pa, pb] = [0, 1].map(|x| &output.candidates[x][i].probs);
            let product: Vec<f32> = pa.iter().flat_map(|&a| pb.iter().map(move |&b| a.ln() + b.ln())).collect();
            product_ranks.push(rank_of(&product, best));
            let [na, nb] = [0, 1].map(|x| nearness_to(&output.candidates[x][i], sample.agents[x].constant_velocity_end));
            let nearness: Vec<f32> = na.iter().flat_map(|&a| nb.iter().map(move |&b| a + b)).collect();
            constant_velocity_ranks.push(rank_of(&nearness, best));
            let colliding = colliding_pairs(&PairCandidates::new(sample, [&output.candidates[0][i], &output.candidates[1][i]]));
            let paper_target = forward::pair_target_of(&output, i, sample, &paper);
            collisions.add(&colliding, [&paper_target, &softmax(logits), &softmax(&product)]);
            if let Some(r) = &sample.rule {
                let flags = r.flags_of([&output.targets[0][i], &output.targets[1][i]]);
                let flagged: Vec<bool> = flags.chunks_exact(PAIR_RULE_FEATURES).map(|f| f.contains(&1.0)).collect();
                rule.add(&flagged, &target, &softmax(logits));
            }
            for x in 0..2 {
                candidates.add(&output.candidates[x][i], &sample.agents[x], reach[x][i]);
            }
        }
    }
    let joint = config.stage == Stage::Joint;
    let n2 = config.n * config.n;
    let [by_probability, by_constant_velocity] = candidates.rank();
    let by_motion = candidates.by_motion();
    Diagnosis {
        trajectory_scorer: trajectory.fit(),
        trajectory_scorer_first_pass: joint.then(|| first_pass.fit()),
        pair_scorer: joint.then(|| pair.fit()),
        best_pair_rank_joint: joint.then(|| ranks(joint_ranks, n2)),
        best_pair_rank_product: joint.then(|| ranks(product_ranks, n2)),
        best_pair_rank_constant_velocity: joint.then(|| ranks(constant_velocity_ranks, n2)),
        collisions: joint.then(|| collisions.summary()),
        pair_rule: (joint && config.pair_rule).then(|| rule.summary()),
        best_candidate_rank: by_probability,
        best_candidate_rank_constant_velocity: by_constant_velocity,
        by_motion,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rule_reach_by_hand() {
        let mut sum = RuleSum::default();
        // Two of four pairs flagged, the best under D (0.4) among them.
        sum.add(&[true, false, true, false], &[0.4, 0.3, 0.2, 0.1], &[0.25; 4]);
        // None flagged.
        sum.add(&[false; 4], &[0.1, 0.2, 0.3, 0.4], &[0.25; 4]);
        let r = sum.summary();
        assert_eq!((r.pairs, r.any, r.best_pair), (2, 0.5, 0.5));
        assert!((r.flagged - 0.25).abs() < 1e-9 && (r.target_mass - 0.3).abs() < 1e-6 && (r.joint_mass - 0.25).abs() < 1e-6, "{r:?}");
    }

    #[test]
    fn the_excess_is_zero_for_the_target_and_ln_n_minus_h_for_uniform() {
        let target = [0.7f32, 0.2, 0.1];
        let perfect: Vec<f32> = target.iter().map(|p| p.ln()).collect();
        let mut fit = FitSum::default();
        fit.add(&perfect, &target);
        let f = fit.fit();
        assert!(f.excess.abs() < 1e-5, "{f:?}");
        assert!((f.learned() - 1.0).abs() < 1e-4);
        let mut uniform = FitSum::default();
        uniform.add(&[0.0; 3], &target);
        let u = uniform.fit();
        assert!((u.excess - u.uniform_excess).abs() < 1e-5, "{u:?}");
        assert!(u.learned().abs() < 1e-4);
        assert!((u.uniform_excess - (3f64.ln() - entropy(&target))).abs() < 1e-6);
    }

    #[test]
    fn the_best_candidate_is_the_nearest_to_the_truth_ranked_by_probability_and_by_constant_velocity() {
        let line = |y: f32| -> Vec<[f32; 2]> { (0..4).map(|t| [t as f32, y]).collect() };
        let truth = Truth {
            future: line(0.2).iter().flatten().copied().collect(),
            valid: vec![true; 4],
            endpoint: [3.0, 0.2],
            label: 0,
        };
        let candidates = Candidates {
            trajectories: vec![line(5.0), line(0.0), line(-3.0)],
            probs: vec![0.5, 0.3, 0.2],
        };
        let mut sum = CandidateSum::default();
        // Constant velocity ends on the third candidate: the best (y = 0) comes second.
        sum.add_ranks(&candidates, &truth, [3.0, -3.0], Motion::Straight, None);
        let uniform = Candidates {
            probs: vec![1.0 / 3.0; 3],
            ..candidates.clone()
        };
        // Here it ends beside the best.
        sum.add_ranks(&uniform, &truth, [3.0, 0.1], Motion::Starts, None);
        let [r, cv] = sum.rank();
        assert_eq!((r.agents, r.n), (2, 3));
        // The nearest (y = 0) has the second probability; with equal ones, its index.
        assert_eq!((r.median, r.mean, r.first), (2.0, 2.0, 0.0));
        let h = (entropy(&[0.5, 0.3, 0.2]) + 3f64.ln()) / 2.0;
        assert!((r.entropy.unwrap() - h).abs() < 1e-6, "{r:?}");
        assert_eq!((cv.agents, cv.n, cv.mean, cv.first, cv.entropy), (2, 3, 1.5, 0.5, None));
        assert!(nearness_to(&candidates, [3.0, 5.0])[0] == 0.0);
        let by_motion = sum.by_motion();
        assert_eq!(by_motion.iter().map(|m| m.motion).collect::<Vec<_>>(), [Motion::Starts, Motion::Straight]);
        let straight = &by_motion[1];
        assert_eq!((straight.share, straight.by_probability.median, straight.by_constant_velocity.median), (0.5, 2.0, 2.0));
        assert!((straight.best_candidate_fde - 0.2).abs() < 1e-6 && (straight.constant_velocity_fde - 3.2).abs() < 1e-6);
    }

    #[test]
    fn the_median_of_an_even_count_is_the_mean_of_the_middle_two() {
        assert_eq!(median(vec![3.0, 1.0, 2.0, 10.0]), 2.5);
        assert!(median(Vec::new()).is_nan());
    }

    #[test]
    fn a_spread_selection_keeps_the_best_points_the_radius_apart_then_fills_with_the_rest() {
        // Ten targets 1 m apart on a line, the first scoring highest.
        let points: Vec<[f32; 2]> = (0..10).map(|k| [k as f32, 0.0]).collect();
        let scores: Vec<f32> = (0..10).map(|k| -(k as f32)).collect();
        assert_eq!(spread_top(&scores, &points, 4, 0.0), [0, 1, 2, 3], "radius 0 is the top M");
        assert_eq!(spread_top(&scores, &points, 4, 2.0), [0, 2, 4, 6]);
        // Only 0, 4 and 8 lie 4 m apart: the fourth is the best of the rest.
        assert_eq!(spread_top(&scores, &points, 4, 4.0), [0, 4, 8, 1]);
        // A branch off the line, scored below everything on it, is kept once spread.
        let mut branched = points.clone();
        branched.push([3.0, 5.0]);
        let mut low = scores.clone();
        low.push(-100.0);
        assert!(!spread_top(&low, &branched, 5, 0.0).contains(&10));
        assert!(spread_top(&low, &branched, 5, 3.0).contains(&10));
        assert_eq!(spread_top(&scores, &points, 20, 2.0).len(), 10, "no more than there are");
        assert!(spread_top(&[], &[], 4, 2.0).is_empty());
    }

    #[test]
    fn ranks_count_from_one_and_break_ties_by_index() {
        assert_eq!(rank_of(&[0.1, 0.9, 0.5], 1), 1);
        assert_eq!(rank_of(&[0.1, 0.9, 0.5], 0), 3);
        assert_eq!(rank_of(&[0.5, 0.5], 1), 2);
        let r = ranks(vec![1, 2, 3, 10, 100], 256);
        assert_eq!(r.median, 3.0);
        assert_eq!(r.within_k, 0.6);
    }
}
