//! `linear`: `y = act(x · W + b)`. CPU reference: `prospect_core::cpu::ops::linear`.

use crate::context::{GpuContext, GpuError};
use crate::tensor::{GpuTensor, info_buffer};
use prospect_core::cpu::ops::Activation;

const WORKGROUP: u32 = 64;
const MAX_GROUPS_PER_DIM: u32 = 65_535;

/// The compiled kernel.
pub struct Linear {
    pipeline: wgpu::ComputePipeline,
}

/// A layer's weight and bias packed in one buffer: `W [in, out]` then `b [out]`.
pub struct LinearParams {
    pub packed: GpuTensor,
    pub in_dim: usize,
    pub out_dim: usize,
}

impl LinearParams {
    pub fn upload(
        ctx: &GpuContext,
        weight: &[f32],
        bias: &[f32],
        in_dim: usize,
        out_dim: usize,
    ) -> Result<LinearParams, GpuError> {
        if weight.len() != in_dim * out_dim || bias.len() != out_dim {
            return Err(GpuError::Shape {
                op: "linear",
                message: format!(
                    "weight has {} values and bias {}, expected {in_dim}×{out_dim} and {out_dim}",
                    weight.len(),
                    bias.len()
                ),
            });
        }
        let mut packed = Vec::with_capacity(weight.len() + bias.len());
        packed.extend_from_slice(weight);
        packed.extend_from_slice(bias);
        Ok(LinearParams {
            packed: GpuTensor::upload(ctx, &packed),
            in_dim,
            out_dim,
        })
    }
}

impl Linear {
    pub fn new(ctx: &GpuContext) -> Linear {
        Linear {
            pipeline: ctx.pipeline("linear", include_str!("../kernels/linear.wgsl")),
        }
    }

    /// Records `y = act(x · W + b)` for `rows` rows of `x` into `encoder`.
    pub fn encode(
        &self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        x: &GpuTensor,
        rows: usize,
        params: &LinearParams,
        activation: Activation,
    ) -> Result<GpuTensor, GpuError> {
        let (in_dim, out_dim) = (params.in_dim, params.out_dim);
        if x.len != rows * in_dim {
            return Err(GpuError::Shape {
                op: "linear",
                message: format!("x has {} values, expected {rows}×{in_dim}", x.len),
            });
        }
        let y = GpuTensor::zeros(ctx, rows * out_dim);
        if rows == 0 || out_dim == 0 {
            return Ok(y);
        }
        let info = info_buffer(
            ctx,
            &[
                rows as u32,
                in_dim as u32,
                out_dim as u32,
                match activation {
                    Activation::Identity => 0,
                    Activation::Relu => 1,
                },
                0,
                (in_dim * out_dim) as u32,
            ],
        );
        let bind_group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("linear"),
            layout: &self.pipeline.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: info.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: x.buffer.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: params.packed.buffer.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: y.buffer.as_entire_binding(),
                },
            ],
        });
        let rows = rows as u32;
        let groups_y = rows.min(MAX_GROUPS_PER_DIM);
        let groups_z = rows.div_ceil(groups_y);
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("linear"),
            timestamp_writes: None,
        });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &bind_group, &[]);
        pass.dispatch_workgroups((out_dim as u32).div_ceil(WORKGROUP), groups_y, groups_z);
        drop(pass);
        Ok(y)
    }

    /// Uploads, runs and reads back in one call (tests and small jobs).
    pub async fn run(
        &self,
        ctx: &GpuContext,
        x: &[f32],
        rows: usize,
        params: &LinearParams,
        activation: Activation,
    ) -> Result<Vec<f32>, GpuError> {
        let x = GpuTensor::upload(ctx, x);
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        let y = self.encode(ctx, &mut encoder, &x, rows, params, activation)?;
        ctx.queue.submit([encoder.finish()]);
        y.read(ctx).await
    }
}
