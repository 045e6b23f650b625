//! `attention.wgsl`: weighted attention, fused (logits with the K_b bias, online
//! softmax, times V), one workgroup per query. CPU reference:
//! `prospect_core::cpu::ops::weighted_attention`.

use crate::backend::GpuBackend;
use crate::context::GpuError;
use crate::tensor::GpuTensor;

impl GpuBackend {
    /// `q` `[B · queries, h]` over `k`, `v` `[B, keys, h]` with `bias` and `mask`
    /// `[B, keys]` (no bias: the global graph) → `[B · queries, h]`.
    #[allow(clippy::too_many_arguments)]
    pub fn attention(
        &self,
        q: &GpuTensor,
        k: &GpuTensor,
        v: &GpuTensor,
        bias: Option<&GpuTensor>,
        mask: &GpuTensor,
        batch: usize,
        queries: usize,
        keys: usize,
    ) -> Result<GpuTensor, GpuError> {
        let rows = batch * queries;
        let h = if rows == 0 { 0 } else { q.len / rows };
        let shapes = [
            ("k", k.len, batch * keys * h),
            ("v", v.len, batch * keys * h),
            ("mask", mask.len, batch * keys),
            ("bias", bias.map_or(batch * keys, |b| b.len), batch * keys),
        ];
        for (what, got, want) in shapes {
            if got != want {
                return Err(GpuError::Shape {
                    op: "attention",
                    message: format!("{what} has {got} values, expected {want}"),
                });
            }
        }
        if h > crate::backend::MAX_HIDDEN {
            return Err(GpuError::Unsupported(format!("attention over width {h}")));
        }
        let out = self.empty(&[rows, h])?;
        let info = [rows as u32, queries.max(1) as u32, keys as u32, h as u32, u32::from(bias.is_some())];
        let bias = bias.unwrap_or(&self.dummy);
        self.dispatch(self.kernels.get("attention"), &info, &[q, k, v, bias, mask, &out], rows as u64)?;
        Ok(out)
    }
}
