//! `subgraph_layer.wgsl`: one polyline subgraph layer with its masked max-pool. CPU
//! reference: `CpuBackend::subgraph_layer` (`prospect_core::cpu`).

use prospect_core::model::backend::SubgraphOutput;

use crate::backend::GpuBackend;
use crate::context::GpuError;
use crate::params::{GpuParams, LinearAt, NormAt};
use crate::tensor::GpuTensor;

impl GpuBackend {
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn subgraph_kernel(
        &self,
        params: &GpuParams,
        x: &GpuTensor,
        prev_pool: &GpuTensor,
        mask: &GpuTensor,
        linear: LinearAt,
        norm: NormAt,
        first: bool,
        out: &SubgraphOutput<GpuTensor>,
    ) -> Result<(), GpuError> {
        let c = &params.config;
        let (b, p, v, h) = (mask.batch(), c.features.max_polylines, c.features.max_vectors, c.hidden);
        let in_dim = if first { linear.in_dim } else { h as u32 };
        let info = [
            (b * p) as u32,
            v as u32,
            in_dim,
            h as u32,
            u32::from(first),
            linear.w,
            linear.b,
            norm.gamma,
            norm.beta,
        ];
        self.dispatch(
            self.kernels.get("subgraph_layer"),
            &info,
            &[x, prev_pool, &params.buffer, mask, &out.vectors, &out.pool],
            (b * p) as u64,
        )
    }
}
