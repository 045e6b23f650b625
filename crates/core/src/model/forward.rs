//! The ProspectNet forward pass, written once over a [`Backend`] (paper §III):
//! encoder → target head → top-M → motion → scoring → duplicate rejection, then Q
//! joint layers (each agent attends to the other's candidates, then both are
//! re-predicted), pair scoring over N², and the K-pair selection; or, in marginal
//! mode, the product of both agents' top K.

use crate::features::VECTOR_FEATURES;
use crate::metrics::eval::PredictionRecord;
use crate::model::backend::{AgentTensors, Backend, CandidateSet, PairRuleTensors, SubgraphInput};
use crate::model::candidates::{
    Candidates, FrameMove, PairCandidates, joint_selection, marginal_pool_selection, marginal_selection,
};
use crate::model::config::{ModelConfig, Stage};
use crate::model::input::{AgentInput, PAIR_RULE_FEATURES, PairInput, PairRule, STATE_FEATURES};
use crate::model::pairs::product_prior;
use crate::model::selection::Margins;
use crate::scenario::FUTURE_STEPS;

/// How the K pairs are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Table 1's "Marginal": the Cartesian product of both agents' top K candidates,
    /// scored by the product of their probabilities.
    Marginal,
    /// The joint stage and the pair scoring (needs a joint model).
    Joint,
    /// The marginal product over the pool the joint mode picks from: all N × N pairs
    /// of the marginal candidates, scored by the product of their probabilities and
    /// selected by the same rule as the joint scores — what the pool's size alone does.
    MarginalPool,
}

impl Mode {
    pub const ALL: [Mode; 3] = [Mode::Marginal, Mode::Joint, Mode::MarginalPool];

    pub fn name(self) -> &'static str {
        match self {
            Mode::Marginal => "marginal",
            Mode::Joint => "joint",
            Mode::MarginalPool => "marginal-pool",
        }
    }

    /// The mode called `name` (`Mode::name`).
    pub fn parse(name: &str) -> Option<Mode> {
        Mode::ALL.into_iter().find(|m| m.name() == name)
    }

    /// The mode a model's own stage implies.
    pub fn of_stage(stage: Stage) -> Mode {
        match stage {
            Stage::Joint => Mode::Joint,
            Stage::Marginal => Mode::Marginal,
        }
    }
}

/// The encoder's outputs for B agents.
pub struct Encoded<T> {
    /// `[B, h]`.
    pub agent: T,
    /// `[B, P, h]`.
    pub context: T,
}

/// An agent's candidates and the margins of the top-M selection they came from.
pub struct Predicted<T> {
    pub candidates: CandidateSet<T>,
    pub top_margins: T,
}

/// One model on one backend, ready to run stages or whole forwards.
pub struct Forward<'a, B: Backend> {
    pub backend: &'a B,
    pub params: &'a B::Params,
    pub config: &'a ModelConfig,
}

impl<B: Backend> Forward<'_, B> {
    /// One agent of each pair as backend tensors.
    pub fn upload(&self, agents: &[&AgentInput]) -> Result<AgentTensors<B::Tensor>, B::Error> {
        let b = agents.len();
        let f = &self.config.features;
        let (p, v, t) = (f.max_polylines, f.max_vectors, f.targets.count);
        let stack = |part: &dyn Fn(&AgentInput) -> Vec<f32>| -> Vec<f32> { agents.iter().flat_map(|a| part(a)).collect() };
        let mask = |m: &[bool]| m.iter().map(|&x| f32::from(u8::from(x))).collect::<Vec<f32>>();
        let up = |data: Vec<f32>, shape: &[usize]| self.backend.upload(&data, shape);
        Ok(AgentTensors {
            vectors: up(stack(&|a| a.vectors.clone()), &[b, p, v, VECTOR_FEATURES])?,
            vector_mask: up(stack(&|a| mask(&a.vector_mask)), &[b, p, v])?,
            polyline_mask: up(
                stack(&|a| a.vector_mask.chunks(v).map(|c| f32::from(u8::from(c.iter().any(|&m| m)))).collect()),
                &[b, p],
            )?,
            targets: up(stack(&|a| a.targets.clone()), &[b, t, 2])?,
            target_features: up(stack(&|a| a.target_features.clone()), &[b, t, self.config.target_features()])?,
            target_mask: up(stack(&|a| mask(&a.target_mask)), &[b, t])?,
            state: up(stack(&|a| a.state.to_vec()), &[b, STATE_FEATURES])?,
            constant_velocity_end: up(stack(&|a| a.constant_velocity_end.to_vec()), &[b, 2])?,
        })
    }

    /// Host candidates (one per batch row) as a backend candidate set, with the index
    /// of the target each one was drawn to (`targets[row]`, N each).
    pub fn upload_candidates(&self, candidates: &[&Candidates], targets: &[&[usize]]) -> Result<CandidateSet<B::Tensor>, B::Error> {
        let (b, n) = (candidates.len(), self.config.n);
        let trajectories: Vec<f32> = candidates.iter().flat_map(|c| c.trajectories.iter().flatten().flatten().copied()).collect();
        let probs: Vec<f32> = candidates.iter().flat_map(|c| c.probs.iter().copied()).collect();
        let targets: Vec<f32> = targets.iter().flat_map(|t| t.iter().map(|&i| i as f32)).collect();
        Ok(CandidateSet {
            trajectories: self.backend.upload(&trajectories, &[b, n, FUTURE_STEPS, 2])?,
            probs: self.backend.upload(&probs, &[b, n])?,
            targets: self.backend.upload(&targets, &[b, n])?,
            margins: self.backend.upload(&vec![f32::INFINITY; 2 * b], &[b, 2])?,
        })
    }

    /// The junction's rule of each pair as backend tensors, where the config has ψ read
    /// it (`ModelConfig::pair_rule`; None otherwise). The link tables are padded to
    /// the batch's most links, and at least one, so that no buffer is empty.
    pub fn upload_rule(&self, pairs: &[&PairInput]) -> Result<Option<PairRuleTensors<B::Tensor>>, B::Error> {
        if !self.config.pair_rule {
            return Ok(None);
        }
        let (b, count) = (pairs.len(), self.config.features.targets.count);
        let rules: Vec<Option<&PairRule>> = pairs.iter().map(|p| p.rule.as_ref()).collect();
        let links = [0, 1].map(|x| rules.iter().flatten().map(|r| r.links[x]).max().unwrap_or(0).max(1));
        let mut flags = vec![0.0; b * links[0] * links[1] * PAIR_RULE_FEATURES];
        let mut target_links = [vec![-1.0; b * count], vec![-1.0; b * count]];
        for (row, rule) in rules.iter().enumerate() {
            // A pair made without the rule reads none.
            let Some(rule) = rule else { continue };
            for x in 0..2 {
                let n = rule.target_links[x].len().min(count);
                target_links[x][row * count..row * count + n].copy_from_slice(&rule.target_links[x][..n]);
            }
            let table = &mut flags[row * links[0] * links[1] * PAIR_RULE_FEATURES..];
            for k in 0..rule.links[0] {
                let from = &rule.flags[k * rule.links[1] * PAIR_RULE_FEATURES..(k + 1) * rule.links[1] * PAIR_RULE_FEATURES];
                table[k * links[1] * PAIR_RULE_FEATURES..][..from.len()].copy_from_slice(from);
            }
        }
        let [a, bb] = target_links;
        Ok(Some(PairRuleTensors {
            target_links: [self.backend.upload(&a, &[b, count])?, self.backend.upload(&bb, &[b, count])?],
            flags: self.backend.upload(&flags, &[b, links[0], links[1], PAIR_RULE_FEATURES])?,
            links,
        }))
    }

    /// The polyline subgraph, the global graph and the agent embedding.
    pub fn encode(&self, inputs: &AgentTensors<B::Tensor>) -> Result<Encoded<B::Tensor>, B::Error> {
        let backend = self.backend;
        let mut layer = backend.subgraph_layer(self.params, 0, SubgraphInput::Vectors(&inputs.vectors), &inputs.vector_mask)?;
        for i in 1..self.config.subgraph_layers {
            layer = backend.subgraph_layer(self.params, i, SubgraphInput::Previous(&layer), &inputs.vector_mask)?;
        }
        let context = backend.self_attention(self.params, &layer.pool, &inputs.polyline_mask)?;
        let agent = backend.agent_embedding(self.params, &context, &inputs.state)?;
        Ok(Encoded { agent, context })
    }

    /// The marginal heads and duplicate rejection: an agent embedding → N candidates.
    pub async fn predict(&self, agent: &B::Tensor, inputs: &AgentTensors<B::Tensor>) -> Result<Predicted<B::Tensor>, B::Error> {
        let backend = self.backend;
        let (log_probs, offsets) = backend.target_head(self.params, agent, inputs)?;
        let top = backend.top_m(&log_probs, &offsets, inputs, self.config.m).await?;
        let trajectories = backend.motion_head(self.params, agent, &top)?;
        let score_logits = backend.score_head(self.params, agent, &trajectories, &top, inputs)?;
        let candidates = backend
            .select_candidates(&trajectories, &score_logits, &top.targets, self.config)
            .await?;
        Ok(Predicted {
            candidates,
            top_margins: top.margins,
        })
    }

    /// Joint layer `layer` for agent `to` of each pair: it attends to `other`, the other
    /// agent's candidates (in their own frame; moved into `to`'s here), unless the
    /// config leaves them out (the ablation).
    pub fn joint_layer(
        &self,
        layer: usize,
        agent: &B::Tensor,
        encoded: &Encoded<B::Tensor>,
        inputs: &AgentTensors<B::Tensor>,
        other: &CandidateSet<B::Tensor>,
        moves: &[FrameMove],
    ) -> Result<B::Tensor, B::Error> {
        let backend = self.backend;
        let attended = if self.config.attend_other_candidates {
            let moved = backend.move_candidates(other, moves)?;
            Some((backend.candidate_gru(self.params, &moved)?, moved.probs))
        } else {
            None
        };
        backend.weighted_attention(
            self.params,
            layer,
            agent,
            attended.as_ref().map(|(e, p)| (e, p)),
            &encoded.context,
            &inputs.polyline_mask,
        )
    }

    /// The whole forward over a batch of pairs → one record per pair, with both agents'
    /// candidates and the margins of every greedy decision. Batches larger than the
    /// backend takes run as several forwards.
    pub async fn run(&self, pairs: &[&PairInput], mode: Mode) -> Result<Vec<PredictionRecord>, B::Error> {
        let most = self.backend.max_batch(self.config).max(1);
        let mut out = Vec::with_capacity(pairs.len());
        for chunk in pairs.chunks(most) {
            out.extend(self.run_batch(chunk, mode).await?);
        }
        Ok(out)
    }

    async fn run_batch(&self, pairs: &[&PairInput], mode: Mode) -> Result<Vec<PredictionRecord>, B::Error> {
        if pairs.is_empty() {
            return Ok(Vec::new());
        }
        let backend = self.backend;
        let inputs = [self.upload_side(pairs, 0)?, self.upload_side(pairs, 1)?];
        let encoded = [self.encode(&inputs[0])?, self.encode(&inputs[1])?];
        let mut margins: Vec<B::Tensor> = Vec::new();
        let mut predicted = [
            self.predict(&encoded[0].agent, &inputs[0]).await?,
            self.predict(&encoded[1].agent, &inputs[1]).await?,
        ];
        let mut pair_logits = None;
        if mode == Mode::Joint {
            let mut agent_now: [Option<B::Tensor>; 2] = [None, None];
            for layer in 0..self.config.joint_layers {
                let mut updated = Vec::with_capacity(2);
                for x in 0..2 {
                    let y = 1 - x;
                    let agent = agent_now[x].as_ref().unwrap_or(&encoded[x].agent);
                    let other = &predicted[y].candidates;
                    updated.push(self.joint_layer(layer, agent, &encoded[x], &inputs[x], other, &moves(pairs, y, x))?);
                }
                let [a, b]: [B::Tensor; 2] = updated.try_into().ok().expect("two agents");
                for (x, agent) in [a, b].into_iter().enumerate() {
                    let next = self.predict(&agent, &inputs[x]).await?;
                    let before = std::mem::replace(&mut predicted[x], next);
                    margins.extend([before.top_margins, before.candidates.margins]);
                    agent_now[x] = Some(agent);
                }
            }
            let b_in_a = backend.move_candidates(&predicted[1].candidates, &moves(pairs, 1, 0))?;
            let agents = [0, 1].map(|x| agent_now[x].as_ref().unwrap_or(&encoded[x].agent));
            let rule = self.upload_rule(pairs)?;
            pair_logits = Some(backend.pair_scorer(self.params, &predicted[0].candidates, &b_in_a, agents, rule.as_ref())?);
        }
        let mut wanted: Vec<&B::Tensor> = Vec::new();
        for p in &predicted {
            wanted.extend([
                &p.candidates.trajectories,
                &p.candidates.probs,
                &p.candidates.targets,
                &p.top_margins,
                &p.candidates.margins,
            ]);
        }
        wanted.extend(margins.iter());
        wanted.extend(pair_logits.iter());
        let values = backend.read(&wanted).await?;
        Ok(self.records(pairs, mode, &values, margins.len()))
    }

    fn upload_side(&self, pairs: &[&PairInput], x: usize) -> Result<AgentTensors<B::Tensor>, B::Error> {
        let agents: Vec<&AgentInput> = pairs.iter().map(|p| &p.agents[x]).collect();
        self.upload(&agents)
    }

    /// The final selection of every pair from the values [`Forward::run`] read back.
    fn records(&self, pairs: &[&PairInput], mode: Mode, values: &[Vec<f32>], earlier_margins: usize) -> Vec<PredictionRecord> {
        let n = self.config.n;
        let [a_traj, a_probs, a_targets, a_top, a_dup, b_traj, b_probs, b_targets, b_top, b_dup] = std::array::from_fn(|i| &values[i]);
        let earlier = &values[10..10 + earlier_margins];
        let logits = values.get(10 + earlier_margins);
        let per_pair = n * FUTURE_STEPS * 2;
        pairs
            .iter()
            .enumerate()
            .map(|(i, pair)| {
                let candidates = |traj: &[f32], probs: &[f32]| Candidates {
                    trajectories: traj[i * per_pair..(i + 1) * per_pair]
                        .chunks_exact(FUTURE_STEPS * 2)
                        .map(|t| t.chunks_exact(2).map(|p| [p[0], p[1]]).collect())
                        .collect(),
                    probs: probs[i * n..(i + 1) * n].to_vec(),
                };
                let (a, b) = (candidates(a_traj, a_probs), candidates(b_traj, b_probs));
                let row = |m: &Vec<f32>| Margins {
                    score: m[2 * i],
                    distance: m[2 * i + 1],
                };
                let mut margins = [a_top, a_dup, b_top, b_dup]
                    .into_iter()
                    .chain(earlier)
                    .map(row)
                    .fold(Margins::NONE, Margins::min);
                let [ta, tb] = [a_targets, b_targets].map(|t| drawn_targets(&t[i * n..(i + 1) * n]));
                let view = PairCandidates::new(pair, [&a, &b]).drawn_to([&ta, &tb]);
                let (mut record, selection) = match (mode, logits) {
                    (Mode::Joint, Some(l)) => {
                        let mut l = l[i * n * n..(i + 1) * n * n].to_vec();
                        if self.config.pair_prior {
                            for (x, p) in l.iter_mut().zip(product_prior(&a.probs, &b.probs)) {
                                *x += p;
                            }
                        }
                        joint_selection(&view, &l, self.config)
                    }
                    (Mode::MarginalPool, _) => marginal_pool_selection(&view, self.config),
                    _ => marginal_selection(&view, self.config),
                };
                margins = margins.min(selection);
                record.decisions = Some(margins);
                record
            })
            .collect()
    }
}

/// The target indices of one agent's candidates as read back (f32; a negative one, a
/// target not known, reads as one past every target: no link).
fn drawn_targets(values: &[f32]) -> Vec<usize> {
    values.iter().map(|&t| if t >= 0.0 { t as usize } else { usize::MAX }).collect()
}

/// The frame moves of agent `from`'s candidates into agent `to`'s frame, per pair.
pub fn moves(pairs: &[&PairInput], from: usize, to: usize) -> Vec<FrameMove> {
    pairs
        .iter()
        .map(|p| FrameMove {
            from: p.agents[from].frame,
            to: p.agents[to].frame,
        })
        .collect()
}
