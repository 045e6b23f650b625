//! `score_rows.wgsl`: the score head's input rows (trajectory, end features, target
//! log-probability, with `score_lanes` the lane features of the trajectory's target).
//! CPU reference: `CpuBackend::score_head` with
//! `prospect_core::model::input::point_features`.

use prospect_core::model::backend::{AgentTensors, TopM};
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
        inputs: &AgentTensors<GpuTensor>,
        b: usize,
        m: usize,
    ) -> Result<GpuTensor, GpuError> {
        let config = &params.config;
        let lanes = if config.score_lanes { config.lane_features() } else { 0 };
        let (t, features) = (inputs.target_mask.shape.get(1).copied().unwrap_or(0), config.target_features());
        let cv_end = &inputs.constant_velocity_end;
        let lanes_fit = lanes == 0 || (top.targets.len == b * m && t > 0 && inputs.target_features.len == b * t * features);
        if top.log_probs.len != b * m || cv_end.len != b * 2 || !lanes_fit {
            return Err(GpuError::Shape {
                op: "score_rows",
                message: format!(
                    "log-probabilities {:?}, targets {:?}, target features {:?}, end points {:?}",
                    top.log_probs.shape, top.targets.shape, inputs.target_features.shape, cv_end.shape
                ),
            });
        }
        let width = config.score_row_width();
        let out = self.empty(&[b * m, width])?;
        let info = [
            (b * m) as u32,
            m as u32,
            FUTURE_STEPS as u32,
            config.coordinate_scale.to_bits(),
            lanes as u32,
            t as u32,
            features as u32,
        ];
        self.dispatch(
            self.kernels.get("score_rows"),
            &info,
            &[trajectories, &top.log_probs, cv_end, &inputs.target_features, &top.targets, &out],
            threads(b * m),
        )?;
        Ok(out)
    }
}
