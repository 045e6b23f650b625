//! `score_rows.wgsl`: the score head's input rows (trajectory, end features, target
//! log-probability). CPU reference: `CpuBackend::score_head` with
//! `prospect_core::model::input::point_features`.

use prospect_core::scenario::FUTURE_STEPS;

use crate::backend::GpuBackend;
use crate::context::GpuError;
use crate::ops::threads;
use crate::params::GpuParams;
use crate::tensor::GpuTensor;

impl GpuBackend {
    pub(crate) fn score_rows(
        &self,
        params: &GpuParams,
        trajectories: &GpuTensor,
        top_log_probs: &GpuTensor,
        constant_velocity_end: &GpuTensor,
        b: usize,
        m: usize,
    ) -> Result<GpuTensor, GpuError> {
        if top_log_probs.len != b * m || constant_velocity_end.len != b * 2 {
            return Err(GpuError::Shape {
                op: "score_rows",
                message: format!("log-probabilities {:?}, end points {:?}", top_log_probs.shape, constant_velocity_end.shape),
            });
        }
        let width = 2 * FUTURE_STEPS + prospect_core::model::input::END_FEATURES + 1;
        let out = self.empty(&[b * m, width])?;
        let info = [(b * m) as u32, m as u32, FUTURE_STEPS as u32, params.config.coordinate_scale.to_bits()];
        self.dispatch(
            self.kernels.get("score_rows"),
            &info,
            &[trajectories, top_log_probs, constant_velocity_end, &out],
            threads(b * m),
        )?;
        Ok(out)
    }
}
