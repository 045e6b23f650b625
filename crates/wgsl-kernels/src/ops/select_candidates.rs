//! `select_candidates.wgsl`: duplicate rejection M → N with the margins of its
//! decisions, on the GPU. CPU reference:
//! `prospect_core::model::candidates::select_candidates`.

use prospect_core::model::backend::CandidateSet;
use prospect_core::model::config::ModelConfig;
use prospect_core::scenario::FUTURE_STEPS;

use crate::backend::{GpuBackend, MAX_TRAJECTORIES};
use crate::context::GpuError;
use crate::tensor::GpuTensor;

impl GpuBackend {
    pub(crate) fn select_candidates_kernel(
        &self,
        trajectories: &GpuTensor,
        score_logits: &GpuTensor,
        targets: &GpuTensor,
        config: &ModelConfig,
    ) -> Result<CandidateSet<GpuTensor>, GpuError> {
        let b = score_logits.batch();
        let m = score_logits.shape.get(1).copied().unwrap_or(0);
        let n = config.n;
        if trajectories.len != b * m * FUTURE_STEPS * 2 || targets.len != b * m || m > MAX_TRAJECTORIES || n > m {
            return Err(GpuError::Shape {
                op: "select_candidates",
                message: format!(
                    "{n} of {m} trajectories (at most {MAX_TRAJECTORIES}), trajectories {:?}, targets {:?}",
                    trajectories.shape, targets.shape
                ),
            });
        }
        let set = CandidateSet {
            trajectories: self.empty(&[b, n, FUTURE_STEPS, 2])?,
            probs: self.empty(&[b, n])?,
            targets: self.empty(&[b, n])?,
            margins: self.empty(&[b, 2])?,
        };
        let d = config.duplicate_selection();
        let info = [
            b as u32,
            m as u32,
            n as u32,
            FUTURE_STEPS as u32,
            d.threshold_m.to_bits(),
            d.decay.to_bits(),
            config.coordinate_scale.to_bits(),
            f32::INFINITY.to_bits(),
        ];
        self.dispatch(
            self.kernels.get("select_candidates"),
            &info,
            &[trajectories, score_logits, &set.trajectories, &set.probs, &set.margins, targets, &set.targets],
            b as u64,
        )?;
        Ok(set)
    }
}
