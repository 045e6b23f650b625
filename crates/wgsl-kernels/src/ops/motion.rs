//! `motion.wgsl`: trajectories from the motion head's residuals (a uniform ramp to the
//! end point plus the residual). CPU reference: `CpuBackend::motion_head`.

use prospect_core::scenario::FUTURE_STEPS;

use crate::backend::GpuBackend;
use crate::context::GpuError;
use crate::ops::threads;
use crate::tensor::GpuTensor;

impl GpuBackend {
    pub(crate) fn motion(&self, endpoints: &GpuTensor, residual: &GpuTensor, b: usize, m: usize) -> Result<GpuTensor, GpuError> {
        let count = b * m * FUTURE_STEPS * 2;
        if residual.len != count || endpoints.len != b * m * 2 {
            return Err(GpuError::Shape {
                op: "motion",
                message: format!("residual {:?}, endpoints {:?}", residual.shape, endpoints.shape),
            });
        }
        let out = self.empty(&[b, m, FUTURE_STEPS, 2])?;
        let info = [count as u32, FUTURE_STEPS as u32];
        self.dispatch(self.kernels.get("motion"), &info, &[endpoints, residual, &out], threads(count))?;
        Ok(out)
    }
}
