//! The forward pass over batches: marginal candidates (target prediction → top M →
//! motion → scoring → duplicate rejection to N), the joint stage (Q weighted-attention
//! layers, each followed by a re-prediction) and the pair scoring, with their losses.
//!
//! The selections (top-M, duplicate rejection) and the frame changes between agents run
//! on the host, in core's code shared by every backend; what crosses back into the graph
//! is data, so the joint block learns from the candidates without moving them.

use burn::tensor::activation::log_softmax;
use burn::tensor::{Device, Int, Tensor, TensorData};
pub use prospect_core::model::candidates::Candidates;
use prospect_core::model::candidates::{PairCandidates, colliding_pairs, select_candidates_kept};
use prospect_core::model::config::ModelConfig;
use prospect_core::model::input::{END_FEATURES, PAIR_RULE_FEATURES, PairInput, point_features};
use prospect_core::model::pairs::{l_inf, pair_target, product_prior};
use prospect_core::model::selection::{Margins, top_k};
use prospect_core::scenario::FUTURE_STEPS;

use crate::model::{Encoded, ProspectNet};
use crate::sample::{AgentBatch, TruthBatch};

/// Outputs of the marginal heads for a batch of agents.
#[derive(Debug, Clone)]
pub struct HeadsOutput {
    /// `[B, T]`, masked.
    pub target_logits: Tensor<2>,
    /// `[B, T, 2]`, scaled.
    pub offsets: Tensor<3>,
    /// `[B, M, FUTURE_STEPS, 2]`, scaled: one trajectory per top-M target.
    pub trajectories: Tensor<4>,
    /// `[B, M]`.
    pub score_logits: Tensor<2>,
    /// Per agent: the margins of the top-M selection.
    pub top_margins: Vec<Margins>,
    /// Per agent: the index of each trajectory's target among the agent's targets.
    pub top_targets: Vec<Vec<usize>>,
}

/// The marginal-stage loss terms (means over the batch).
#[derive(Debug, Clone)]
pub struct MarginalLoss {
    pub target: Tensor<1>,
    pub offset: Tensor<1>,
    pub motion: Tensor<1>,
    pub score: Tensor<1>,
}

/// Width of the soft target label, metres.
pub const TARGET_SIGMA_M: f32 = 2.0;

/// Weight of the trajectory term: it is a per-step distance in metres, an order of
/// magnitude above the other terms early on, and the endpoint (what minFDE measures)
/// comes from the target and offset terms.
pub const MOTION_WEIGHT: f32 = 0.1;

impl MarginalLoss {
    /// The total loss, with the trajectory-score term weighted by `score_weight`.
    pub fn weighted(&self, score_weight: f32) -> Tensor<1> {
        self.target.clone() + self.offset.clone() + self.motion.clone() * MOTION_WEIGHT + self.score.clone() * score_weight
    }

    pub fn add(self, other: MarginalLoss) -> MarginalLoss {
        MarginalLoss {
            target: self.target + other.target,
            offset: self.offset + other.offset,
            motion: self.motion + other.motion,
            score: self.score + other.score,
        }
    }
}

/// Target prediction, the top M targets (moved by their offsets), a trajectory for
/// each, and its score. The top M are chosen on the host (core's `top_k`, the tie-break
/// of every backend), or given (`top`: per agent, M target indices).
pub fn heads(model: &ProspectNet, agent: Tensor<2>, batch: &AgentBatch, config: &ModelConfig) -> HeadsOutput {
    heads_with(model, agent, batch, config, None)
}

pub fn heads_with(
    model: &ProspectNet,
    agent: Tensor<2>,
    batch: &AgentBatch,
    config: &ModelConfig,
    top: Option<&[Vec<usize>]>,
) -> HeadsOutput {
    let (target_logits, offsets) =
        model
            .heads
            .targets(agent.clone(), batch.target_features.clone(), batch.target_mask.clone());
    let m = config.m;
    let log_probs = log_softmax(target_logits.clone().detach(), 1);
    let [b, t] = log_probs.dims();
    let (chosen, top_margins): (Vec<Vec<usize>>, Vec<Margins>) = match top {
        Some(given) => (given.to_vec(), vec![Margins::NONE; b]),
        None => {
            let host = to_vec(log_probs.clone());
            host.chunks_exact(t)
                .map(|row| {
                    let s = top_k(row, m);
                    (s.kept, s.margins)
                })
                .unzip()
        }
    };
    let device = agent.device();
    let index: Vec<i64> = chosen.iter().flatten().map(|&i| i as i64).collect();
    let top_index: Tensor<2, Int> = Tensor::from_data(TensorData::new(index, vec![b, m]), &device);
    let top_log_probs = log_probs.gather(1, top_index.clone());
    let top = top_index.clone().unsqueeze_dim::<3>(2).expand([b, m, 2]);
    let endpoints = (batch.targets.clone().gather(1, top.clone()) + offsets.clone().gather(1, top)).detach();
    let trajectories = model.heads.motion(agent.clone(), endpoints, config.motion_relative);
    // The score head reads the features of each trajectory's end (core's point_features).
    let ends = to_vec(
        trajectories
            .clone()
            .detach()
            .slice([0..b, 0..m, FUTURE_STEPS - 1..FUTURE_STEPS, 0..2]),
    );
    let end_features: Vec<f32> = ends
        .chunks_exact(2 * m)
        .zip(&batch.constant_velocity_end)
        .flat_map(|(e, &cv)| point_features(e, cv, config.coordinate_scale))
        .collect();
    let end_features = Tensor::from_data(
        TensorData::new(end_features, vec![b, m, prospect_core::model::input::END_FEATURES]),
        &device,
    );
    // With `score_lanes` also the lane features of each trajectory's target: all of its
    // features after its END_FEATURES.
    let lanes = config.score_lanes.then(|| {
        let [_, _, features] = batch.target_features.dims();
        batch
            .target_features
            .clone()
            .slice([0..b, 0..t, END_FEATURES..features])
            .gather(1, top_index.clone().unsqueeze_dim::<3>(2).expand([b, m, features - END_FEATURES]))
    });
    let score_logits = model
        .heads
        .score(agent, trajectories.clone().detach(), end_features, top_log_probs, lanes);
    HeadsOutput {
        target_logits,
        offsets,
        trajectories,
        score_logits,
        top_margins,
        top_targets: chosen,
    }
}

/// Each agent's N candidates of a batch, the target each one was drawn to, and the
/// margins of each agent's decisions.
pub struct Drawn {
    pub candidates: Vec<Candidates>,
    /// Per agent, N indices among the agent's targets.
    pub targets: Vec<Vec<usize>>,
    pub margins: Vec<Margins>,
}

/// Duplicate rejection of the M trajectories to N, per agent of the batch (core's
/// `select_candidates`).
pub fn candidates(output: &HeadsOutput, config: &ModelConfig) -> Drawn {
    let [b, m, t, _] = output.trajectories.dims();
    let points: Vec<f32> = to_vec(output.trajectories.clone());
    let logits: Vec<f32> = to_vec(output.score_logits.clone());
    let mut drawn = Drawn {
        candidates: Vec::with_capacity(b),
        targets: Vec::with_capacity(b),
        margins: Vec::with_capacity(b),
    };
    for i in 0..b {
        let (c, kept, margins) =
            select_candidates_kept(&points[i * m * t * 2..(i + 1) * m * t * 2], &logits[i * m..(i + 1) * m], config);
        drawn.candidates.push(c);
        drawn.targets.push(kept.iter().map(|&k| output.top_targets[i][k]).collect());
        drawn.margins.push(margins.min(output.top_margins[i]));
    }
    drawn
}

/// TNT's losses: target classification (the target nearest the ground-truth endpoint),
/// its offset, the teacher-forced trajectory to the true endpoint, and the scores of
/// the M trajectories against softmax(−D/α), D the max-over-time distance to the truth.
/// Regression terms are smooth L1 in metres.
pub fn marginal_loss(
    model: &ProspectNet,
    agent: Tensor<2>,
    batch: &AgentBatch,
    truth: &TruthBatch,
    output: &HeadsOutput,
    config: &ModelConfig,
) -> MarginalLoss {
    let scale = config.coordinate_scale;
    let [b, _] = output.target_logits.dims();
    let label = truth.label.clone().unsqueeze_dim::<2>(1); // [B, 1]
    // Soft labels: targets lie 1 m apart, so the neighbours of the nearest are nearly
    // as right; the label is a Gaussian of the distance to the true endpoint.
    let to_end = (batch.targets.clone() - truth.endpoint.clone().unsqueeze_dim::<3>(1)) * scale;
    let squared = to_end.square().sum_dim(2).squeeze_dim::<2>(2); // [B, T], m²
    let soft = burn::tensor::activation::softmax(
        squared * (-0.5 / (TARGET_SIGMA_M * TARGET_SIGMA_M)) + crate::model::mask_bias(batch.target_mask.clone()),
        1,
    );
    let target = -(soft * log_softmax(output.target_logits.clone(), 1))
        .sum_dim(1)
        .mean();
    let label2 = label.unsqueeze_dim::<3>(2).expand([b, 1, 2]);
    let chosen = batch.targets.clone().gather(1, label2.clone()).squeeze_dim::<2>(1);
    let offset_truth = truth.endpoint.clone() - chosen;
    let offset_pred = output.offsets.clone().gather(1, label2).squeeze_dim::<2>(1);
    let offset = smooth_l1((offset_pred - offset_truth) * scale).sum_dim(1).mean();
    // Teacher forcing: the trajectory to the true endpoint.
    let forced = model
        .heads
        .motion(agent, truth.endpoint.clone().unsqueeze_dim::<3>(1), config.motion_relative)
        .squeeze_dim::<3>(1)
        * scale; // [B, T, 2]
    let valid = truth.valid.clone();
    let steps = valid.clone().sum().clamp_min(1.0);
    let motion = (smooth_l1(forced - truth.future.clone()).sum_dim(2).squeeze_dim::<2>(2)
        * valid.clone())
    .sum()
        / steps;
    // Scoring target from the (detached) predicted trajectories.
    let predicted = output.trajectories.clone().detach() * scale; // [B, M, T, 2]
    let distance = (predicted - truth.future.clone().unsqueeze_dim::<4>(1))
        .square()
        .sum_dim(3)
        .sqrt()
        .squeeze_dim::<3>(3)
        * valid.unsqueeze_dim::<3>(1); // [B, M, T]
    let d = distance.max_dim(2).squeeze_dim::<2>(2); // [B, M]
    let score_target = burn::tensor::activation::softmax(d * (-1.0 / config.score_alpha), 1);
    let score = -(score_target * log_softmax(output.score_logits.clone(), 1))
        .sum_dim(1)
        .mean();
    MarginalLoss {
        target,
        offset,
        motion,
        score,
    }
}

/// Huber with δ = 1: ½x² below 1, |x| − ½ above.
fn smooth_l1<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    let a = x.abs();
    let quad = a.clone().clamp_max(1.0);
    quad.clone() * (a - quad * 0.5)
}

/// Everything the joint stage produces for a batch of pairs.
pub struct JointOutput {
    /// Each agent's candidates after the last joint layer.
    pub candidates: [Vec<Candidates>; 2],
    /// The target each of them was drawn to.
    pub targets: [Vec<Vec<usize>>; 2],
    /// `[B, N²]` pair logits, pair (i, j) at i·N + j.
    pub pair_logits: Tensor<2>,
    /// Per pair: the margins of every greedy decision so far.
    pub margins: Vec<Margins>,
    /// The marginal losses of every re-prediction (training only).
    pub loss: Option<MarginalLoss>,
    /// Each agent's heads after the last joint layer: what scored the final candidates.
    pub last_heads: Vec<HeadsOutput>,
}

/// The joint stage over a batch of pairs: both agents encoded, their marginal
/// candidates, then Q layers of weighted attention, each followed by a re-prediction
/// through the marginal heads, then the pair scores of the final N × N candidates.
pub fn joint(
    model: &ProspectNet,
    pairs: &[&PairInput],
    batches: &[AgentBatch; 2],
    config: &ModelConfig,
    with_loss: bool,
    device: &Device,
) -> JointOutput {
    let encoded: [Encoded; 2] = [model.encoder.forward(&batches[0]), model.encoder.forward(&batches[1])];
    let [a, b] = [0, 1].map(|x| candidates(&heads(model, encoded[x].agent.clone(), &batches[x], config), config));
    let margins: Vec<Margins> = a.margins.iter().zip(&b.margins).map(|(a, b)| a.min(*b)).collect();
    let mut out = joint_from(model, pairs, batches, &encoded, [a, b], config, with_loss, device);
    for (m, earlier) in out.margins.iter_mut().zip(margins) {
        *m = m.min(earlier);
    }
    out
}

/// The joint stage from given marginal candidates (both agents', in their own frames).
#[allow(clippy::too_many_arguments)]
pub fn joint_from(
    model: &ProspectNet,
    pairs: &[&PairInput],
    batches: &[AgentBatch; 2],
    encoded: &[Encoded; 2],
    [first_a, first_b]: [Drawn; 2],
    config: &ModelConfig,
    with_loss: bool,
    device: &Device,
) -> JointOutput {
    let mut candidates = [first_a.candidates, first_b.candidates];
    let mut targets = [first_a.targets, first_b.targets];
    let block = model.joint.as_ref().expect("a joint model");
    let mut agent = [encoded[0].agent.clone(), encoded[1].agent.clone()];
    let mut margins = vec![Margins::NONE; pairs.len()];
    let mut loss: Option<MarginalLoss> = None;
    let mut last_heads = Vec::with_capacity(2);
    for layer in &block.layers {
        last_heads.clear();
        let updated = [0, 1].map(|x| {
            let y = 1 - x;
            let (keys, bias, mask) = keys_of(block, &encoded[x], pairs, &candidates[y], x, config, device);
            layer.forward(agent[x].clone(), keys, bias, mask)
        });
        agent = updated;
        for x in 0..2 {
            let output = heads(model, agent[x].clone(), &batches[x], config);
            if with_loss {
                let truth = batches[x].truth.as_ref().expect("training pairs have a future");
                let l = marginal_loss(model, agent[x].clone(), &batches[x], truth, &output, config);
                loss = Some(match loss {
                    Some(acc) => acc.add(l),
                    None => l,
                });
            }
            let next = self::candidates(&output, config);
            for (acc, m) in margins.iter_mut().zip(next.margins) {
                *acc = acc.min(m);
            }
            candidates[x] = next.candidates;
            targets[x] = next.targets;
            last_heads.push(output);
        }
    }
    let pair_logits = pair_logits(model, pairs, &candidates, &targets, agent, config, device);
    JointOutput {
        candidates,
        targets,
        pair_logits,
        margins,
        loss,
        last_heads,
    }
}

/// ψ over both agents' candidates (B's moved into A's frame) and their embeddings
/// after the joint layers, with `pair_rule` the junction's rule between the links of
/// each pair's two targets (`targets`: the target each candidate was drawn to), plus
/// the product prior when the config sets it → `[B, N²]` logits.
pub fn pair_logits(
    model: &ProspectNet,
    pairs: &[&PairInput],
    candidates: &[Vec<Candidates>; 2],
    targets: &[Vec<Vec<usize>>; 2],
    [agent_a, agent_b]: [Tensor<2>; 2],
    config: &ModelConfig,
    device: &Device,
) -> Tensor<2> {
    let scorer = model.pair.as_ref().expect("a joint model");
    let in_a: Vec<Candidates> = pairs
        .iter()
        .zip(&candidates[1])
        .map(|(pair, c)| c.in_frame(&pair.agents[1].frame, &pair.agents[0].frame))
        .collect();
    let (probs_a, trajectories_a) = candidate_tensors(&candidates[0], 1, config, device);
    let (probs_b, trajectories_b) = candidate_tensors(&in_a, 1, config, device);
    let n = config.n;
    let rule = config.pair_rule.then(|| {
        // The rule's flags are data, like the candidates: core's `pair_rule_flags`.
        let flags: Vec<f32> = pairs
            .iter()
            .enumerate()
            .flat_map(|(i, pair)| match &pair.rule {
                Some(r) => r.flags_of([&targets[0][i], &targets[1][i]]),
                // A pair made without the rule reads none (as core's forward).
                None => vec![0.0; n * n * PAIR_RULE_FEATURES],
            })
            .collect();
        Tensor::from_data(TensorData::new(flags, vec![pairs.len(), n, n, PAIR_RULE_FEATURES]), device)
    });
    let psi = scorer.forward((probs_a, trajectories_a, agent_a), (probs_b, trajectories_b, agent_b), rule);
    if !config.pair_prior {
        return psi;
    }
    // ψ corrects the marginal product: + log p_A,i + log p_B,j (data, like the candidates).
    let prior: Vec<f32> = candidates[0].iter().zip(&in_a).flat_map(|(a, b)| product_prior(&a.probs, &b.probs)).collect();
    let nn = config.n * config.n;
    psi + Tensor::from_data(TensorData::new(prior, vec![pairs.len(), nn]), device)
}

/// K/V rows, their K_b bias and mask for agent `x`: the other agent's candidates (in
/// x's frame, GRU-embedded; bias p_j) and x's context rows (bias 1/H).
pub fn keys_of(
    block: &crate::model::JointBlock,
    encoded: &Encoded,
    pairs: &[&PairInput],
    other: &[Candidates],
    x: usize,
    config: &ModelConfig,
    device: &Device,
) -> (Tensor<3>, Tensor<2>, Tensor<2>) {
    let pmask = encoded.polyline_mask.clone();
    let real = pmask.clone().sum_dim(1).clamp_min(1.0); // [B, 1]: H
    let context_bias = pmask.clone() / real;
    if !config.attend_other_candidates {
        return (encoded.context.clone(), context_bias, pmask);
    }
    let y = 1 - x;
    let moved: Vec<Candidates> = pairs
        .iter()
        .zip(other)
        .map(|(pair, c)| c.in_frame(&pair.agents[y].frame, &pair.agents[x].frame))
        .collect();
    let (probs, points) = candidate_tensors(&moved, config.gru_stride, config, device);
    let embedded = block.embed_candidates(points);
    let [b, n, _] = embedded.dims();
    let keys = Tensor::cat(vec![embedded, encoded.context.clone()], 1);
    let bias = Tensor::cat(vec![probs, context_bias], 1);
    let mask = Tensor::cat(vec![Tensor::ones([b, n], device), pmask], 1);
    (keys, bias, mask)
}

/// Candidates as tensors: probabilities `[B, N]` and every `stride`-th point (the
/// last point of each stride: stride 5 gives 0.5 s, 1 s, … 8 s) `[B, N, S, 2]`, scaled.
pub fn candidate_tensors(
    candidates: &[Candidates],
    stride: usize,
    config: &ModelConfig,
    device: &Device,
) -> (Tensor<2>, Tensor<4>) {
    let b = candidates.len();
    let n = config.n;
    let s = FUTURE_STEPS / stride;
    let mut probs = Vec::with_capacity(b * n);
    let mut points = Vec::with_capacity(b * n * s * 2);
    for c in candidates {
        debug_assert_eq!(c.probs.len(), n, "duplicate rejection keeps N candidates");
        probs.extend_from_slice(&c.probs);
        for t in &c.trajectories {
            for k in 0..s {
                let p = t[(k + 1) * stride - 1];
                points.push(p[0] / config.coordinate_scale);
                points.push(p[1] / config.coordinate_scale);
            }
        }
    }
    (
        Tensor::from_data(TensorData::new(probs, vec![b, n]), device),
        Tensor::from_data(TensorData::new(points, vec![b, n, s, 2]), device),
    )
}

/// The pair target D of pair `i` of a batch over its N² final candidate pairs.
pub fn pair_target_of(output: &JointOutput, i: usize, pair: &PairInput, config: &ModelConfig) -> Vec<f32> {
    let per_agent = [0, 1].map(|x| {
        let truth = pair.agents[x].truth.as_ref().expect("pairs with a future");
        let future = truth.future_points();
        output.candidates[x][i]
            .trajectories
            .iter()
            .map(|t| l_inf(t, &future, &truth.valid))
            .collect::<Vec<f32>>()
    });
    let colliding = (config.pair_overlap_penalty > 0.0)
        .then(|| colliding_pairs(&PairCandidates::new(pair, [&output.candidates[0][i], &output.candidates[1][i]])));
    pair_target(&per_agent[0], &per_agent[1], colliding.as_deref(), config.pair_alpha, config.pair_overlap_penalty)
}

/// The pair-scoring loss: cross-entropy of softmax(logits) against D = softmax(−l∞/2α)
/// (less the overlap penalty on colliding pairs).
pub fn pair_loss(
    output: &JointOutput,
    pairs: &[&PairInput],
    config: &ModelConfig,
    device: &Device,
) -> Tensor<1> {
    let mut target = Vec::new();
    for (i, pair) in pairs.iter().enumerate() {
        target.extend(pair_target_of(output, i, pair, config));
    }
    let b = pairs.len();
    let target: Tensor<2> = Tensor::from_data(TensorData::new(target, vec![b, config.n * config.n]), device);
    -(target * log_softmax(output.pair_logits.clone(), 1)).sum_dim(1).mean()
}

pub fn to_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .expect("f32 data")
}
