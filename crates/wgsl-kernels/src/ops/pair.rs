//! The pair scorer ψ(s_A, ĥ_A, s_B, ĥ_B): `pair_sides.wgsl` (each agent's side of
//! the input: candidate and embedding),
//! `pair_scores.wgsl` (decomposed: U_i + V_j per pair, never the N² × D input) and
//! `pair_inputs.wgsl` (the naive input, materialised, for the oracle); with
//! `pair_rule`, `pair_rule.wgsl` (each pair's flags of the junction's rule). CPU
//! references: `CpuBackend::pair_scorer`, `CpuBackend::pair_scorer_naive` and
//! `prospect_core::model::input::pair_rule_flags`.

use prospect_core::model::backend::{CandidateSet, PairRuleTensors};
use prospect_core::model::input::PAIR_RULE_FEATURES;
use prospect_core::model::params::PAIR_SIDE;
use prospect_core::scenario::FUTURE_STEPS;

use crate::backend::GpuBackend;
use crate::context::GpuError;
use crate::ops::{LinearOptions, NormOptions, threads};
use crate::params::{GpuParams, MlpAt};
use crate::tensor::GpuTensor;

/// What both forms of ψ start from: its MLP, the batch B, the candidates N, ψ's
/// hidden width, the width of one side, each agent's side rows `[B · N, side]` and with
/// `pair_rule` the pairs' flags of the rule `[B · N², 2]`.
struct PairSetup<'a> {
    mlp: &'a MlpAt,
    b: usize,
    n: usize,
    h: usize,
    side: usize,
    sa: GpuTensor,
    sb: GpuTensor,
    rule: Option<GpuTensor>,
}

impl GpuBackend {
    fn pair_setup<'a>(
        &self,
        params: &'a GpuParams,
        a: &CandidateSet<GpuTensor>,
        b_in_a: &CandidateSet<GpuTensor>,
        agents: [&GpuTensor; 2],
        rule: Option<&PairRuleTensors<GpuTensor>>,
    ) -> Result<PairSetup<'a>, GpuError> {
        let mlp = params.pair.as_ref().ok_or_else(|| GpuError::Shape {
            op: "pair_scorer",
            message: "the model has no pair scorer (a marginal-stage file)".into(),
        })?;
        let rule = match (params.config.pair_rule, rule) {
            (false, _) => None,
            (true, Some(r)) => Some(self.pair_rule(a, b_in_a, r)?),
            (true, None) => {
                return Err(GpuError::Shape {
                    op: "pair_scorer",
                    message: "the config's pair_rule needs the junction's rule between the pairs' ways".into(),
                });
            }
        };
        Ok(PairSetup {
            mlp,
            b: a.probs.batch(),
            n: a.probs.shape.get(1).copied().unwrap_or(0),
            h: mlp.input.out_dim as usize,
            side: PAIR_SIDE + params.config.hidden,
            sa: self.pair_sides(params, a, agents[0])?,
            sb: self.pair_sides(params, b_in_a, agents[1])?,
            rule,
        })
    }

    /// The flags of the junction's rule of every candidate pair → `[B · N², 2]`, pair
    /// (i, j) of batch row b at row (b · N + i) · N + j.
    pub fn pair_rule(
        &self,
        a: &CandidateSet<GpuTensor>,
        b_in_a: &CandidateSet<GpuTensor>,
        rule: &PairRuleTensors<GpuTensor>,
    ) -> Result<GpuTensor, GpuError> {
        let (b, n) = (a.probs.batch(), a.probs.shape.get(1).copied().unwrap_or(0));
        let t = rule.target_links[0].shape.get(1).copied().unwrap_or(0);
        let [la, lb] = rule.links;
        let fits = a.targets.len == b * n
            && b_in_a.targets.len == b * n
            && rule.target_links.iter().all(|l| l.len == b * t)
            && rule.flags.len == b * la * lb * PAIR_RULE_FEATURES;
        if !fits {
            return Err(GpuError::Shape {
                op: "pair_rule",
                message: format!(
                    "candidate targets {:?} and {:?}, target links {:?} and {:?}, flags {:?} for {la} × {lb} links",
                    a.targets.shape, b_in_a.targets.shape, rule.target_links[0].shape, rule.target_links[1].shape, rule.flags.shape
                ),
            });
        }
        let pairs = b * n * n;
        let out = self.empty(&[pairs, PAIR_RULE_FEATURES])?;
        let info = [pairs as u32, n as u32, t as u32, la as u32, lb as u32, 0, 0, 0];
        self.dispatch(
            self.kernels.get("pair_rule"),
            &info,
            &[&a.targets, &b_in_a.targets, &rule.target_links[0], &rule.target_links[1], &rule.flags, &out],
            threads(pairs),
        )?;
        Ok(out)
    }

    /// `[B · N, 1 + 2F + h]`: probability, trajectory ÷ scale and the agent's
    /// embedding per candidate.
    fn pair_sides(&self, params: &GpuParams, c: &CandidateSet<GpuTensor>, agent: &GpuTensor) -> Result<GpuTensor, GpuError> {
        let (b, n) = (c.probs.batch(), c.probs.shape.get(1).copied().unwrap_or(0));
        let h = params.config.hidden;
        if c.trajectories.len != b * n * FUTURE_STEPS * 2 || agent.len != b * h {
            return Err(GpuError::Shape {
                op: "pair_sides",
                message: format!(
                    "trajectories {:?}, probabilities {:?}, embeddings {:?}",
                    c.trajectories.shape, c.probs.shape, agent.shape
                ),
            });
        }
        let width = PAIR_SIDE + h;
        let count = b * n * width;
        let out = self.empty(&[b * n, width])?;
        let info = [
            count as u32,
            width as u32,
            params.config.coordinate_scale.to_bits(),
            n as u32,
            (2 * FUTURE_STEPS) as u32,
            h as u32,
        ];
        self.dispatch(self.kernels.get("pair_sides"), &info, &[&c.probs, &c.trajectories, agent, &out], threads(count))?;
        Ok(out)
    }

    /// ψ over all N × N pairs, decomposed → logits `[B, N²]`. ĥ is part of each
    /// side, so U_i and V_j carry it and the N² pass stays the same.
    pub(crate) fn pair_scores(
        &self,
        params: &GpuParams,
        a: &CandidateSet<GpuTensor>,
        b_in_a: &CandidateSet<GpuTensor>,
        agents: [&GpuTensor; 2],
        rule: Option<&PairRuleTensors<GpuTensor>>,
    ) -> Result<GpuTensor, GpuError> {
        let PairSetup { mlp, b, n, h, side, sa, sb, rule } = self.pair_setup(params, a, b_in_a, agents, rule)?;
        let side = side as u32;
        let u = self.linear(&params.buffer, &sa, mlp.input.rows(0, side), &[b * n, h], LinearOptions { bias: false, ..LinearOptions::default() })?;
        let v = self.linear(&params.buffer, &sb, mlp.input.rows(side, 2 * side), &[b * n, h], LinearOptions::default())?;
        let pairs = b * n * n;
        let logits = self.empty(&[b, n * n])?;
        // The rule's rows follow both sides' rows of the first layer.
        let rule_offset = if rule.is_some() { mlp.input.rows(2 * side, 2 * side + PAIR_RULE_FEATURES as u32).w } else { u32::MAX };
        let info = [
            pairs as u32,
            n as u32,
            h as u32,
            mlp.norm.gamma,
            mlp.norm.beta,
            mlp.output.w,
            mlp.output.b,
            rule_offset,
        ];
        // Without the rule the kernel reads nothing of its binding: any buffer serves.
        let rule = rule.as_ref().unwrap_or(&u);
        self.dispatch(self.kernels.get("pair_scores"), &info, &[&u, &v, &params.buffer, &logits, rule], threads(pairs))?;
        Ok(logits)
    }

    /// ψ in its naive form: the `[B · N², 2(1 + 2F + h)]` input materialised, then the
    /// generic `linear_norm` and `linear` kernels over it. The peer and test oracle of
    /// the decomposed form.
    pub fn pair_scorer_naive(
        &self,
        params: &GpuParams,
        a: &CandidateSet<GpuTensor>,
        b_in_a: &CandidateSet<GpuTensor>,
        agents: [&GpuTensor; 2],
        rule: Option<&PairRuleTensors<GpuTensor>>,
    ) -> Result<GpuTensor, GpuError> {
        let PairSetup { mlp, b, n, h, side, sa, sb, rule } = self.pair_setup(params, a, b_in_a, agents, rule)?;
        let r = if rule.is_some() { PAIR_RULE_FEATURES } else { 0 };
        let count = b * n * n * (2 * side + r);
        let rows = self.empty(&[b * n * n, 2 * side + r])?;
        let info = [count as u32, n as u32, side as u32, r as u32];
        // Without the rule the kernel reads nothing of its binding: any buffer serves.
        let rule = rule.as_ref().unwrap_or(&sa);
        self.dispatch(self.kernels.get("pair_inputs"), &info, &[&sa, &sb, &rows, rule], threads(count))?;
        let hidden = self.linear_norm(&params.buffer, &rows, mlp.input, mlp.norm, &[b * n * n, h], NormOptions::default())?;
        self.linear(&params.buffer, &hidden, mlp.output, &[b, n * n], LinearOptions::default())
    }
}
