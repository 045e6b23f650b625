//! `joint_keys.wgsl`: a joint layer's K_b row and mask per key: candidate
//! probabilities, then 1/H for the H real context rows. CPU reference:
//! `CpuBackend::weighted_attention`.

use crate::backend::GpuBackend;
use crate::context::GpuError;
use crate::ops::threads;
use crate::tensor::GpuTensor;

impl GpuBackend {
    pub(crate) fn joint_keys(
        &self,
        probs: Option<&GpuTensor>,
        polyline_mask: &GpuTensor,
        b: usize,
        n: usize,
        p: usize,
    ) -> Result<(GpuTensor, GpuTensor), GpuError> {
        if polyline_mask.len != b * p || probs.is_some_and(|t| t.len != b * n) {
            return Err(GpuError::Shape {
                op: "joint_keys",
                message: format!("polyline mask {:?} for {b} × {p}", polyline_mask.shape),
            });
        }
        let rows = b * (n + p);
        let bias = self.empty(&[b, n + p])?;
        let mask = self.empty(&[b, n + p])?;
        let info = [rows as u32, n as u32, p as u32];
        let probs = probs.unwrap_or(&self.dummy);
        self.dispatch(self.kernels.get("joint_keys"), &info, &[probs, polyline_mask, &bias, &mask], threads(rows))?;
        Ok((bias, mask))
    }
}
