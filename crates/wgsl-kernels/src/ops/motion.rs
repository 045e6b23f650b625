//! `motion.wgsl`: trajectories from the motion head's coefficients (a uniform ramp to
//! the end point plus a sum of sine functions, `prospect_core::model::motion`). CPU
//! reference: `CpuBackend::motion_head`.

use prospect_core::model::motion;
use prospect_core::scenario::FUTURE_STEPS;

use crate::backend::GpuBackend;
use crate::context::GpuError;
use crate::ops::threads;
use crate::tensor::GpuTensor;

impl GpuBackend {
    pub(crate) fn motion(
        &self,
        endpoints: &GpuTensor,
        coefficients: &GpuTensor,
        functions: usize,
        relative: bool,
        b: usize,
        m: usize,
    ) -> Result<GpuTensor, GpuError> {
        let count = b * m * FUTURE_STEPS * 2;
        if coefficients.len != b * m * 2 * functions || endpoints.len != b * m * 2 {
            return Err(GpuError::Shape {
                op: "motion",
                message: format!("coefficients {:?}, endpoints {:?}", coefficients.shape, endpoints.shape),
            });
        }
        // The basis is the host's own values: sin() in a shader is only accurate to
        // about 1e-3 over 8π.
        let basis = self.upload_tensor(&motion::basis(functions), &[FUTURE_STEPS, functions])?;
        let out = self.empty(&[b, m, FUTURE_STEPS, 2])?;
        let info = [count as u32, FUTURE_STEPS as u32, functions as u32, relative as u32];
        self.dispatch(self.kernels.get("motion"), &info, &[endpoints, coefficients, &basis, &out], threads(count))?;
        Ok(out)
    }
}
