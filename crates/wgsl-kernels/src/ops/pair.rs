//! The pair scorer ψ: `pair_sides.wgsl` (each agent's side of the input),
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

impl GpuBackend {
    fn pair_mlp<'a>(&self, params: &'a GpuParams) -> Result<&'a MlpAt, GpuError> {
        params.pair.as_ref().ok_or_else(|| GpuError::Shape {
            op: "pair_scorer",
            message: "the model has no pair scorer (a marginal-stage file)".into(),
        })
    }

    /// `[B · N, 1 + 2F]`: probability and trajectory ÷ scale per candidate.
    fn pair_sides(&self, params: &GpuParams, c: &CandidateSet<GpuTensor>) -> Result<GpuTensor, GpuError> {
        let (b, n) = (c.probs.batch(), c.probs.shape.get(1).copied().unwrap_or(0));
        if c.trajectories.len != b * n * FUTURE_STEPS * 2 {
            return Err(GpuError::Shape {
                op: "pair_sides",
                message: format!("trajectories {:?}, probabilities {:?}", c.trajectories.shape, c.probs.shape),
            });
        }
        let count = b * n * PAIR_SIDE;
        let out = self.empty(&[b * n, PAIR_SIDE])?;
        let info = [count as u32, PAIR_SIDE as u32, params.config.coordinate_scale.to_bits()];
        self.dispatch(self.kernels.get("pair_sides"), &info, &[&c.probs, &c.trajectories, &out], threads(count))?;
        Ok(out)
    }

    /// ψ over all N × N pairs, decomposed → logits `[B, N²]`.
    pub(crate) fn pair_scores(&self, params: &GpuParams, a: &CandidateSet<GpuTensor>, b_in_a: &CandidateSet<GpuTensor>) -> Result<GpuTensor, GpuError> {
        let mlp = self.pair_mlp(params)?;
        let (b, n) = (a.probs.batch(), a.probs.shape.get(1).copied().unwrap_or(0));
        let h = mlp.input.out_dim as usize;
        let side = PAIR_SIDE as u32;
        let (sa, sb) = (self.pair_sides(params, a)?, self.pair_sides(params, b_in_a)?);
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

    /// ψ in its naive form: the `[B · N², 2(1 + 2F)]` input materialised, then the
    /// generic `linear_norm` and `linear` kernels over it. The peer and test oracle of
    /// the decomposed form.
    pub fn pair_scorer_naive(&self, params: &GpuParams, a: &CandidateSet<GpuTensor>, b_in_a: &CandidateSet<GpuTensor>) -> Result<GpuTensor, GpuError> {
        let mlp = self.pair_mlp(params)?;
        let (b, n) = (a.probs.batch(), a.probs.shape.get(1).copied().unwrap_or(0));
        let h = mlp.input.out_dim as usize;
        let (sa, sb) = (self.pair_sides(params, a)?, self.pair_sides(params, b_in_a)?);
        let count = b * n * n * 2 * PAIR_SIDE;
        let rows = self.empty(&[b * n * n, 2 * PAIR_SIDE])?;
        let info = [count as u32, n as u32, PAIR_SIDE as u32];
        self.dispatch(self.kernels.get("pair_inputs"), &info, &[&sa, &sb, &rows], threads(count))?;
        let hidden = self.linear_norm(&params.buffer, &rows, mlp.input, mlp.norm, &[b * n * n, h], NormOptions::default())?;
        self.linear(&params.buffer, &hidden, mlp.output, &[b, n * n], LinearOptions::default())
    }
}
