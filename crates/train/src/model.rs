//! The ProspectNet modules in burn (paper §III): the TNT-style marginal stage
//! (polyline subgraph → global interaction graph → target prediction → motion
//! estimation → trajectory scoring), the joint block (GRU over the other agent's
//! candidates, weighted attention) and the pair-scoring MLP.
//!
//! Masks are float tensors (1 real, 0 padding) so they broadcast: a padded vector,
//! polyline or target gets −1e9 added before every max-pool and softmax, and is
//! multiplied by zero after every layer, so it never reaches a result.

use burn::module::{Module, ModuleVisitor, Param};
use burn::nn::{Gru, GruConfig, LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::tensor::activation::{relu, softmax};
use burn::tensor::{Device, Tensor};
use prospect_core::features::VECTOR_FEATURES;
use prospect_core::model::config::{ModelConfig, Stage};
use prospect_core::model::motion;
use prospect_core::model::input::STATE_FEATURES;
use prospect_core::scenario::FUTURE_STEPS;

/// Added to the logit of a padded item: exp() of it is exactly 0 in f32.
pub const MASKED: f32 = -1e9;

/// 0 where `mask` is 1, [`MASKED`] where it is 0: added to logits before a softmax or
/// to activations before a max-pool.
pub fn mask_bias<const D: usize>(mask: Tensor<D>) -> Tensor<D> {
    (mask - 1.0) * -MASKED
}

/// Linear → layer norm → ReLU → linear.
#[derive(Module, Debug)]
pub struct Mlp {
    pub input: Linear,
    pub norm: LayerNorm,
    pub output: Linear,
}

impl Mlp {
    pub fn new(d_in: usize, hidden: usize, d_out: usize, device: &Device) -> Mlp {
        Mlp {
            input: LinearConfig::new(d_in, hidden).init(device),
            norm: LayerNormConfig::new(hidden).init(device),
            output: LinearConfig::new(hidden, d_out).init(device),
        }
    }

    pub fn forward<const D: usize>(&self, x: Tensor<D>) -> Tensor<D> {
        self.output
            .forward(relu(self.norm.forward(self.input.forward(x))))
    }
}

/// One layer of the polyline subgraph: per-vector linear, layer norm, ReLU.
#[derive(Module, Debug)]
pub struct SubgraphLayer {
    pub linear: Linear,
    pub norm: LayerNorm,
}

/// VectorNet encoder: polyline subgraph (masked max-pool) and one global
/// self-attention layer over the polylines.
#[derive(Module, Debug)]
pub struct Encoder {
    pub subgraph: Vec<SubgraphLayer>,
    pub query: Linear,
    pub key: Linear,
    pub value: Linear,
    pub output: Linear,
    pub norm: LayerNorm,
    /// The agent's own state (`STATE_FEATURES`), added to its embedding.
    pub state: Mlp,
}

/// What the encoder gives the rest of the model.
#[derive(Debug, Clone)]
pub struct Encoded {
    /// `[B, h]`: the agent's own polyline after the global graph.
    pub agent: Tensor<2>,
    /// `[B, P, h]`: every polyline after the global graph (zero where padded).
    pub context: Tensor<3>,
    /// `[B, P]`: 1 for a polyline with at least one vector.
    pub polyline_mask: Tensor<2>,
}

impl Encoder {
    pub fn new(config: &ModelConfig, device: &Device) -> Encoder {
        let h = config.hidden;
        let subgraph = (0..config.subgraph_layers)
            .map(|i| SubgraphLayer {
                linear: LinearConfig::new(if i == 0 { VECTOR_FEATURES } else { 2 * h }, h)
                    .init(device),
                norm: LayerNormConfig::new(h).init(device),
            })
            .collect();
        let square = || LinearConfig::new(h, h).init(device);
        Encoder {
            subgraph,
            query: square(),
            key: square(),
            value: square(),
            output: square(),
            norm: LayerNormConfig::new(h).init(device),
            state: Mlp::new(STATE_FEATURES, h, h, device),
        }
    }

    /// The polylines and state of a batch of agents.
    pub fn forward(&self, batch: &crate::sample::AgentBatch) -> Encoded {
        let (vectors, vector_mask) = (batch.vectors.clone(), batch.vector_mask.clone());
        let [b, p, v, _] = vectors.dims();
        let mask = vector_mask.clone().unsqueeze_dim::<4>(3); // [B, P, V, 1]
        let pool_bias = mask_bias(mask.clone()); // 0 real, −1e9 padded
        let mut x = vectors;
        let layers = self.subgraph.len();
        let mut polyline = None;
        for (i, layer) in self.subgraph.iter().enumerate() {
            let y = relu(layer.norm.forward(layer.linear.forward(x))) * mask.clone();
            let pool = (y.clone() + pool_bias.clone()).max_dim(2); // [B, P, 1, h]
            if i + 1 == layers {
                polyline = Some(pool);
                break;
            }
            let h = pool.dims()[3];
            x = Tensor::cat(vec![y, pool.expand([b, p, v, h])], 3);
        }
        let polyline_mask = vector_mask.max_dim(2).squeeze_dim::<2>(2); // [B, P]
        let row_mask = polyline_mask.clone().unsqueeze_dim::<3>(2); // [B, P, 1]
        // A polyline without vectors pooled −1e9: zero it.
        let nodes = polyline.expect("at least one subgraph layer").squeeze_dim::<3>(2) * row_mask.clone();
        let h = nodes.dims()[2];
        let q = self.query.forward(nodes.clone());
        let k = self.key.forward(nodes.clone());
        let val = self.value.forward(nodes.clone());
        let key_mask = polyline_mask.clone().unsqueeze_dim::<3>(1);
        let logits = q.matmul(k.swap_dims(1, 2)) / (h as f32).sqrt() + mask_bias(key_mask.clone());
        let attended = (softmax(logits, 2) * key_mask).matmul(val);
        let context = self.norm.forward(nodes + self.output.forward(attended)) * row_mask;
        let agent = context.clone().slice([0..b, 0..1, 0..h]).squeeze_dim::<2>(1)
            + self.state.forward(batch.state.clone());
        Encoded {
            agent,
            context,
            polyline_mask,
        }
    }
}

/// TNT's three heads, shared by the marginal stage and every joint re-prediction.
#[derive(Module, Debug)]
pub struct MarginalHeads {
    /// `[agent ; target features] → [logit, dx, dy]`.
    pub target: Mlp,
    /// `[agent ; endpoint xy] → motion_basis × xy` sine coefficients.
    pub motion: Mlp,
    /// `[agent ; trajectory ; end features ; target log-probability]`, with
    /// `score_lanes` `[… ; the target's lane features]` → logit.
    pub score: Mlp,
}

impl MarginalHeads {
    pub fn new(config: &ModelConfig, device: &Device) -> MarginalHeads {
        let h = config.hidden;
        MarginalHeads {
            target: Mlp::new(h + config.target_features(), h, 3, device),
            motion: Mlp::new(h + 2, h, 2 * config.motion_basis, device),
            score: Mlp::new(h + config.score_row_width(), h, 1, device),
        }
    }

    /// `agent [B, h]`, `targets [B, T, ModelConfig::target_features]`, `target_mask [B, T]` →
    /// (masked logits `[B, T]`, offsets `[B, T, 2]`).
    pub fn targets(
        &self,
        agent: Tensor<2>,
        targets: Tensor<3>,
        target_mask: Tensor<2>,
    ) -> (Tensor<2>, Tensor<3>) {
        let [b, t, _] = targets.dims();
        let out = self.target.forward(with_agent(agent, targets));
        let logits = out.clone().slice([0..b, 0..t, 0..1]).squeeze_dim::<2>(2)
            + mask_bias(target_mask);
        let offsets = out.slice([0..b, 0..t, 1..3]);
        (logits, offsets)
    }

    /// `agent [B, h]`, `endpoints [B, M, 2]` → trajectories `[B, M, FUTURE_STEPS, 2]`.
    ///
    /// The uniform ramp to the endpoint plus the head's coefficients of K sine
    /// functions (core's `model::motion`), multiplied by the distance to the endpoint
    /// when `relative`: every trajectory starts at the agent and ends on its target,
    /// and the layer only learns a smooth speed profile and shape.
    pub fn motion(&self, agent: Tensor<2>, endpoints: Tensor<3>, relative: bool) -> Tensor<4> {
        let [b, m, _] = endpoints.dims();
        let device = endpoints.device();
        let fractions: Vec<f32> = (0..FUTURE_STEPS).map(motion::ramp).collect();
        let ramp = Tensor::<1>::from_data(fractions.as_slice(), &device).reshape([1, 1, FUTURE_STEPS, 1]);
        let coefficients = self.motion.forward(with_agent(agent, endpoints.clone())); // [B, M, 2K]
        let k = coefficients.dims()[2] / 2;
        let basis = Tensor::<1>::from_data(motion::basis(k).as_slice(), &device).reshape([1, FUTURE_STEPS, k]);
        // [B·M, K, 2] → [B·M, F, 2] through the basis [F, K].
        let wiggle = basis
            .expand([b * m, FUTURE_STEPS, k])
            .matmul(coefficients.reshape([b * m, k, 2]))
            .reshape([b, m, FUTURE_STEPS, 2]);
        let wiggle = if relative {
            // |e| per trajectory, [B, M, 1, 1] (core's `motion::amplitude`).
            let distance = (endpoints.clone() * endpoints.clone()).sum_dim(2).sqrt();
            wiggle * distance.unsqueeze_dim::<4>(3)
        } else {
            wiggle
        };
        endpoints.unsqueeze_dim::<4>(2) * ramp + wiggle
    }

    /// `agent [B, h]`, `trajectories [B, M, FUTURE_STEPS, 2]`, the features of their
    /// ends `[B, M, END_FEATURES]`, their targets' log-probabilities `[B, M]` and, for a
    /// head that reads them (`score_lanes`), their targets' lane features
    /// `[B, M, ModelConfig::lane_features]` → logits `[B, M]`.
    pub fn score(
        &self,
        agent: Tensor<2>,
        trajectories: Tensor<4>,
        end_features: Tensor<3>,
        target_log_probs: Tensor<2>,
        lanes: Option<Tensor<3>>,
    ) -> Tensor<2> {
        let [b, m, _, _] = trajectories.dims();
        let flat = trajectories.reshape([b, m, 2 * FUTURE_STEPS]);
        let mut parts = vec![flat, end_features, target_log_probs.unsqueeze_dim::<3>(2)];
        parts.extend(lanes);
        let rows = Tensor::cat(parts, 2);
        self.score.forward(with_agent(agent, rows)).reshape([b, m])
    }
}

/// `[agent ; rows]`: the agent embedding `[B, h]` repeated beside every row `[B, R, d]`.
fn with_agent(agent: Tensor<2>, rows: Tensor<3>) -> Tensor<3> {
    let [b, r, _] = rows.dims();
    let h = agent.dims()[1];
    Tensor::cat(vec![agent.unsqueeze_dim::<3>(1).expand([b, r, h]), rows], 2)
}

/// One joint layer: weighted attention from the agent to [the other agent's
/// candidates ; this agent's context rows] (Algorithm 1).
#[derive(Module, Debug)]
pub struct JointLayer {
    pub query: Linear,
    pub key: Linear,
    pub value: Linear,
    pub output: Linear,
    pub norm: LayerNorm,
}

/// The joint block: the candidate GRU and Q joint layers.
#[derive(Module, Debug)]
pub struct JointBlock {
    pub gru: Gru,
    pub layers: Vec<JointLayer>,
}

impl JointBlock {
    pub fn new(config: &ModelConfig, device: &Device) -> JointBlock {
        let h = config.hidden;
        let square = || LinearConfig::new(h, h).init(device);
        JointBlock {
            gru: GruConfig::new(2, h, true).init(device),
            layers: (0..config.joint_layers)
                .map(|_| JointLayer {
                    query: square(),
                    key: square(),
                    value: square(),
                    output: square(),
                    norm: LayerNormConfig::new(h).init(device),
                })
                .collect(),
        }
    }

    /// The other agent's candidates, in this agent's frame, subsampled and scaled:
    /// `[B, N, S, 2]` → `[B, N, h]` (the GRU's last hidden state).
    pub fn embed_candidates(&self, candidates: Tensor<4>) -> Tensor<3> {
        let [b, n, s, _] = candidates.dims();
        let states = self.gru.forward(candidates.reshape([b * n, s, 2]), None);
        let h = states.dims()[2];
        states
            .slice([0..b * n, s - 1..s, 0..h])
            .reshape([b, n, h])
    }
}

impl JointLayer {
    /// Weighted attention (Algorithm 1): `q = W_q agent`; `K = W_k X`, `V = W_v X` for
    /// `X = [candidates ; context]`; `K_b` is not projected: its row j is `bias[j]`
    /// (candidate probability p_j, or 1/H for the H real context rows) over the whole
    /// embedding, so `q·k_b,j = bias_j Σ_e q_e`. Logits `(q·k_j + q·k_b,j)/√d`.
    ///
    /// `agent [B, h]`, `keys [B, R, h]`, `bias [B, R]`, `mask [B, R]` → the updated agent
    /// embedding `[B, h]` (residual, layer norm).
    pub fn forward(
        &self,
        agent: Tensor<2>,
        keys: Tensor<3>,
        bias: Tensor<2>,
        mask: Tensor<2>,
    ) -> Tensor<2> {
        let h = agent.dims()[1];
        let q = self.query.forward(agent.clone()).unsqueeze_dim::<3>(1); // [B, 1, h]
        let k = self.key.forward(keys.clone());
        let v = self.value.forward(keys);
        let q_sum = q.clone().sum_dim(2); // [B, 1, 1]
        let key_mask = mask.unsqueeze_dim::<3>(1); // [B, 1, R]
        let logits = (q.matmul(k.swap_dims(1, 2)) + q_sum * bias.unsqueeze_dim::<3>(1))
            / (h as f32).sqrt()
            + mask_bias(key_mask.clone());
        let attended = (softmax(logits, 2) * key_mask).matmul(v).squeeze_dim::<2>(1);
        self.norm.forward(agent + self.output.forward(attended))
    }
}

/// ψ: a two-layer MLP over `(s_A, ĥ_A, s_B, ĥ_B)` (each s: the candidate's
/// probability and trajectory), both trajectories in A's frame.
#[derive(Module, Debug)]
pub struct PairScorer {
    pub mlp: Mlp,
}

impl PairScorer {
    pub fn new(config: &ModelConfig, device: &Device) -> PairScorer {
        PairScorer {
            mlp: Mlp::new(config.pair_input_width(), config.hidden, 1, device),
        }
    }

    /// `probs_a/b [B, N]`, `trajectories_a/b [B, N, FUTURE_STEPS, 2]` (scaled, A's
    /// frame), `agent_a/b [B, h]` (the embeddings after the joint layers: the pair
    /// loss trains the joint block through them), with `pair_rule` the pairs' flags of
    /// the junction's rule `[B, N, N, PAIR_RULE_FEATURES]` (the last rows of the first
    /// layer) → logits `[B, N·N]`, pair (i, j) at `i·N + j`.
    pub fn forward(
        &self,
        (probs_a, trajectories_a, agent_a): (Tensor<2>, Tensor<4>, Tensor<2>),
        (probs_b, trajectories_b, agent_b): (Tensor<2>, Tensor<4>, Tensor<2>),
        rule: Option<Tensor<4>>,
    ) -> Tensor<2> {
        let [b, n, _, _] = trajectories_a.dims();
        let side = |probs: Tensor<2>, trajectories: Tensor<4>, agent: Tensor<2>| {
            let h = agent.dims()[1];
            Tensor::cat(
                vec![
                    probs.unsqueeze_dim::<3>(2),
                    trajectories.reshape([b, n, 2 * FUTURE_STEPS]),
                    agent.unsqueeze_dim::<3>(1).expand([b, n, h]),
                ],
                2,
            ) // [B, N, 1 + 2T + h]
        };
        let (a, bb) = (side(probs_a, trajectories_a, agent_a), side(probs_b, trajectories_b, agent_b));
        let d = a.dims()[2];
        let a = a.unsqueeze_dim::<4>(2).expand([b, n, n, d]);
        let bb = bb.unsqueeze_dim::<4>(1).expand([b, n, n, d]);
        let mut rows = vec![a, bb];
        rows.extend(rule);
        self.mlp.forward(Tensor::cat(rows, 3)).reshape([b, n * n])
    }
}

/// The whole model. A marginal-stage model has no joint block and no pair scorer.
#[derive(Module, Debug)]
pub struct ProspectNet {
    pub encoder: Encoder,
    pub heads: MarginalHeads,
    pub joint: Option<JointBlock>,
    pub pair: Option<PairScorer>,
}

impl ProspectNet {
    pub fn new(config: &ModelConfig, device: &Device) -> ProspectNet {
        let joint = config.stage == Stage::Joint;
        ProspectNet {
            encoder: Encoder::new(config, device),
            heads: MarginalHeads::new(config, device),
            joint: joint.then(|| JointBlock::new(config, device)),
            pair: joint.then(|| PairScorer::new(config, device)),
        }
    }

    /// A joint model that starts from a marginal-stage model's encoder and heads.
    pub fn joint_from_marginal(
        marginal: ProspectNet,
        config: &ModelConfig,
        device: &Device,
    ) -> ProspectNet {
        ProspectNet {
            encoder: marginal.encoder,
            heads: marginal.heads,
            joint: Some(JointBlock::new(config, device)),
            pair: Some(PairScorer::new(config, device)),
        }
    }

    /// The model with every parameter drawn now, in the modules' order. burn draws a
    /// parameter's initial value when it is first used, so the draws would follow the
    /// first forward pass and whichever thread runs it; drawn here, a stage's initial
    /// weights depend on the seed alone, also where stages train side by side in threads.
    pub fn initialized(self) -> ProspectNet {
        struct Draw;
        impl ModuleVisitor for Draw {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                let _ = param.val();
            }
        }
        self.visit(&mut Draw);
        self
    }
}
