//! `move_points.wgsl`: candidates moved between agent frames by core's
//! `FrameMove::relative`. CPU reference: `FrameMove::apply` (exact in `f64`).

use crate::backend::GpuBackend;
use crate::context::GpuError;
use crate::ops::threads;
use crate::tensor::GpuTensor;

impl GpuBackend {
    /// `points` `[B, …, 2]` moved by `relative` `[B, 4]` (cos, sin, tx, ty).
    pub(crate) fn move_points(&self, points: &GpuTensor, relative: &GpuTensor) -> Result<GpuTensor, GpuError> {
        let b = points.batch();
        if relative.len != b * 4 || points.len % 2 != 0 {
            return Err(GpuError::Shape {
                op: "move_points",
                message: format!("points {:?}, moves {:?}", points.shape, relative.shape),
            });
        }
        let count = points.len / 2;
        let out = self.empty(&points.shape)?;
        let info = [count as u32, (count / b.max(1)) as u32];
        self.dispatch(self.kernels.get("move_points"), &info, &[relative, points, &out], threads(count))?;
        Ok(out)
    }
}
