//! `top_m.wgsl`: the M best targets (the CPU's tie-break) and the margin at the
//! boundary. CPU reference: `prospect_core::model::selection::top_k`, as
//! `CpuBackend::top_m` uses it.

use prospect_core::model::backend::{AgentTensors, TopM};

use crate::backend::{GpuBackend, MAX_TARGETS};
use crate::context::GpuError;
use crate::tensor::GpuTensor;

impl GpuBackend {
    pub(crate) fn top_m_kernel(
        &self,
        log_probs: &GpuTensor,
        offsets: &GpuTensor,
        inputs: &AgentTensors<GpuTensor>,
        m: usize,
    ) -> Result<TopM<GpuTensor>, GpuError> {
        let b = log_probs.batch();
        let t = log_probs.shape.get(1).copied().unwrap_or(0);
        let targets = &inputs.targets;
        if offsets.len != b * t * 2 || targets.len != b * t * 2 || t > MAX_TARGETS || m > t {
            return Err(GpuError::Shape {
                op: "top_m",
                message: format!(
                    "top {m} of {t} targets (offsets {:?}, targets {:?}, at most {MAX_TARGETS})",
                    offsets.shape, targets.shape
                ),
            });
        }
        let out = TopM {
            endpoints: self.empty(&[b, m, 2])?,
            log_probs: self.empty(&[b, m])?,
            targets: self.empty(&[b, m])?,
            margins: self.empty(&[b, 2])?,
        };
        let info = [b as u32, t as u32, m as u32, f32::INFINITY.to_bits()];
        self.dispatch(
            self.kernels.get("top_m"),
            &info,
            &[log_probs, targets, offsets, &out.endpoints, &out.log_probs, &out.margins, &out.targets],
            b as u64,
        )?;
        Ok(out)
    }
}
