//! `score_rows.wgsl`: the score head's input rows (trajectory, end features, target
//! log-probability, with `score_lanes` the target's lane features). CPU reference: `CpuBackend::score_head` with
//! `prospect_core::model::input::point_features`.

use prospect_core::model::backend::TopM;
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
        top: &TopM<GpuTensor>,
        constant_velocity_end: &GpuTensor,
        b: usize,
        m: usize,
    ) -> Result<GpuTensor, GpuError> {
        let lanes = if params.config.score_lanes { params.config.lane_features() } else { 0 };
        if top.log_probs.len != b * m || constant_velocity_end.len != b * 2 || (lanes > 0 && top.lanes.len != b * m * lanes) {
            return Err(GpuError::Shape {
                op: "score_rows",
                message: format!(
                    "log-probabilities {:?}, lane features {:?}, end points {:?}",
                    top.log_probs.shape, top.lanes.shape, constant_velocity_end.shape
                ),
            });
        }
        let width = params.config.score_row_width();
        let out = self.empty(&[b * m, width])?;
        let info = [(b * m) as u32, m as u32, FUTURE_STEPS as u32, params.config.coordinate_scale.to_bits(), lanes as u32];
        self.dispatch(
            self.kernels.get("score_rows"),
            &info,
            &[trajectories, &top.log_probs, constant_velocity_end, &top.lanes, &out],
            threads(b * m),
        )?;
        Ok(out)
    }
}
