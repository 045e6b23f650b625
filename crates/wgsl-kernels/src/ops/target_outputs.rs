//! `target_outputs.wgsl`: the target head's logits → masked log-softmax, and its
//! offsets. CPU reference: `prospect_core::cpu::ops::masked_log_softmax`.

use crate::backend::GpuBackend;
use crate::context::GpuError;
use crate::tensor::GpuTensor;

impl GpuBackend {
    /// `head` `[B · T, 3]`, `mask` `[B, T]` → (log-probabilities `[B, T]`, offsets `[B, T, 2]`).
    pub(crate) fn target_outputs(&self, head: &GpuTensor, mask: &GpuTensor, b: usize, t: usize) -> Result<(GpuTensor, GpuTensor), GpuError> {
        if head.len != b * t * 3 || mask.len != b * t {
            return Err(GpuError::Shape {
                op: "target_outputs",
                message: format!("head {:?} and mask {:?} for {b} × {t} targets", head.shape, mask.shape),
            });
        }
        let log_probs = self.empty(&[b, t])?;
        let offsets = self.empty(&[b, t, 2])?;
        let info = [b as u32, t as u32, f32::NEG_INFINITY.to_bits()];
        self.dispatch(self.kernels.get("target_outputs"), &info, &[head, mask, &log_probs, &offsets], b as u64)?;
        Ok((log_probs, offsets))
    }
}
