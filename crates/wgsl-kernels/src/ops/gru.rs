//! `gru.wgsl`: the candidate GRU, one workgroup per candidate. CPU reference:
//! `prospect_core::cpu::ops::gru_step`.

use prospect_core::scenario::FUTURE_STEPS;

use crate::backend::GpuBackend;
use crate::context::GpuError;
use crate::params::{GateAt, GpuParams};
use crate::tensor::GpuTensor;

impl GpuBackend {
    /// Every `gru_stride`-th point of `trajectories` `[B, N, F, 2]` (metres) → the last
    /// hidden state `[B, N, h]`.
    pub(crate) fn gru(&self, params: &GpuParams, trajectories: &GpuTensor, gates: [GateAt; 3]) -> Result<GpuTensor, GpuError> {
        let c = &params.config;
        let (b, n, h) = (trajectories.batch(), trajectories.shape.get(1).copied().unwrap_or(0), c.hidden);
        if trajectories.len != b * n * FUTURE_STEPS * 2 {
            return Err(GpuError::Shape {
                op: "gru",
                message: format!("trajectories {:?}", trajectories.shape),
            });
        }
        let out = self.empty(&[b, n, h])?;
        let gate = |g: GateAt| [g.input.w, g.input.b, g.hidden.w, g.hidden.b];
        let mut info = vec![
            (b * n) as u32,
            c.gru_steps() as u32,
            c.gru_stride as u32,
            FUTURE_STEPS as u32,
            h as u32,
            c.coordinate_scale.to_bits(),
            0,
            0,
        ];
        for g in gates {
            info.extend(gate(g));
        }
        self.dispatch(self.kernels.get("gru"), &info, &[trajectories, &params.buffer, &out], (b * n) as u64)?;
        Ok(out)
    }
}
