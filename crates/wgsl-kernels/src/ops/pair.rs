//! The pair scorer ψ(s_A, ĥ_A, s_B, ĥ_B): `pair_sides.wgsl` (each agent's side of
//! the input: candidate and embedding),
//! `pair_scores.wgsl` (decomposed: U_i + V_j per pair, never the N² × D input) and
//! `pair_inputs.wgsl` (the naive input, materialised, for the oracle). CPU references:
//! `CpuBackend::pair_scorer` and `CpuBackend::pair_scorer_naive`.

use prospect_core::model::backend::CandidateSet;
use prospect_core::model::params::PAIR_SIDE;
use prospect_core::scenario::FUTURE_STEPS;

use crate::backend::GpuBackend;
use crate::context::GpuError;
use crate::ops::{LinearOptions, NormOptions, threads};
use crate::params::{GpuParams, MlpAt};
use crate::tensor::GpuTensor;

/// What both forms of ψ start from: its MLP, the batch B, the candidates N, ψ's
/// hidden width, the width of one side and each agent's side rows `[B · N, side]`.
struct PairSetup<'a> {
    mlp: &'a MlpAt,
    b: usize,
    n: usize,
    h: usize,
    side: usize,
    sa: GpuTensor,
    sb: GpuTensor,
}

impl GpuBackend {
    fn pair_setup<'a>(
        &self,
        params: &'a GpuParams,
        a: &CandidateSet<GpuTensor>,
        b_in_a: &CandidateSet<GpuTensor>,
        agents: [&GpuTensor; 2],
    ) -> Result<PairSetup<'a>, GpuError> {
        let mlp = params.pair.as_ref().ok_or_else(|| GpuError::Shape {
            op: "pair_scorer",
            message: "the model has no pair scorer (a marginal-stage file)".into(),
        })?;
        Ok(PairSetup {
            mlp,
            b: a.probs.batch(),
            n: a.probs.shape.get(1).copied().unwrap_or(0),
            h: mlp.input.out_dim as usize,
            side: PAIR_SIDE + params.config.hidden,
            sa: self.pair_sides(params, a, agents[0])?,
            sb: self.pair_sides(params, b_in_a, agents[1])?,
        })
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
    ) -> Result<GpuTensor, GpuError> {
        let PairSetup { mlp, b, n, h, side, sa, sb } = self.pair_setup(params, a, b_in_a, agents)?;
        let side = side as u32;
        let u = self.linear(&params.buffer, &sa, mlp.input.rows(0, side), &[b * n, h], LinearOptions { bias: false, ..LinearOptions::default() })?;
        let v = self.linear(&params.buffer, &sb, mlp.input.rows(side, 2 * side), &[b * n, h], LinearOptions::default())?;
        let pairs = b * n * n;
        let logits = self.empty(&[b, n * n])?;
        let info = [
            pairs as u32,
            n as u32,
            h as u32,
            mlp.norm.gamma,
            mlp.norm.beta,
            mlp.output.w,
            mlp.output.b,
        ];
        self.dispatch(self.kernels.get("pair_scores"), &info, &[&u, &v, &params.buffer, &logits], threads(pairs))?;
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
    ) -> Result<GpuTensor, GpuError> {
        let PairSetup { mlp, b, n, h, side, sa, sb } = self.pair_setup(params, a, b_in_a, agents)?;
        let count = b * n * n * 2 * side;
        let rows = self.empty(&[b * n * n, 2 * side])?;
        let info = [count as u32, n as u32, side as u32];
        self.dispatch(self.kernels.get("pair_inputs"), &info, &[&sa, &sb, &rows], threads(count))?;
        let hidden = self.linear_norm(&params.buffer, &rows, mlp.input, mlp.norm, &[b * n * n, h], NormOptions::default())?;
        self.linear(&params.buffer, &hidden, mlp.output, &[b, n * n], LinearOptions::default())
    }
}
