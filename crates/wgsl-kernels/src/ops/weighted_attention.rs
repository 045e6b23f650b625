//! `weighted_attention`, batched over queries. CPU reference:
//! `prospect_core::cpu::ops::weighted_attention` (one query).

use crate::context::{GpuContext, GpuError};
use crate::tensor::{GpuTensor, info_buffer};

const WORKGROUP: u32 = 64;

pub struct WeightedAttention {
    pipeline: wgpu::ComputePipeline,
}

impl WeightedAttention {
    pub fn new(ctx: &GpuContext) -> WeightedAttention {
        WeightedAttention {
            pipeline: ctx.pipeline(
                "weighted_attention",
                include_str!("../kernels/weighted_attention.wgsl"),
            ),
        }
    }

    /// `batch` queries `[batch, e]`, each over `m` keys/values `[batch, m, e]` with a bias
    /// and a mask per key (`[batch, m]`). Uploads, runs, reads back.
    #[allow(clippy::too_many_arguments)]
    pub async fn run(
        &self,
        ctx: &GpuContext,
        q: &[f32],
        keys: &[f32],
        values: &[f32],
        bias: &[f32],
        mask: &[bool],
        batch: usize,
        m: usize,
        e: usize,
    ) -> Result<Vec<f32>, GpuError> {
        let shape = |what: &str, got: usize, want: usize| {
            if got == want {
                Ok(())
            } else {
                Err(GpuError::Shape {
                    op: "weighted_attention",
                    message: format!("{what} has {got} values, expected {want}"),
                })
            }
        };
        shape("q", q.len(), batch * e)?;
        shape("keys", keys.len(), batch * m * e)?;
        shape("values", values.len(), batch * m * e)?;
        shape("bias", bias.len(), batch * m)?;
        shape("mask", mask.len(), batch * m)?;
        let out = GpuTensor::zeros(ctx, batch * e);
        if batch == 0 || e == 0 {
            return Ok(Vec::new());
        }
        let bias_mask: Vec<f32> = bias
            .iter()
            .zip(mask)
            .flat_map(|(&b, &k)| [b, f32::from(u8::from(k))])
            .collect();
        let tensors = [q, keys, values, &bias_mask].map(|data| GpuTensor::upload(ctx, data));
        let info = info_buffer(ctx, &[batch as u32, m as u32, e as u32, 0]);
        let bind_group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("weighted_attention"),
            layout: &self.pipeline.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: info.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: tensors[0].buffer.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: tensors[1].buffer.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: tensors[2].buffer.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 4,
                    resource: tensors[3].buffer.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 5,
                    resource: out.buffer.as_entire_binding(),
                },
            ],
        });
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("weighted_attention"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &bind_group, &[]);
            pass.dispatch_workgroups((e as u32).div_ceil(WORKGROUP), batch as u32, 1);
        }
        ctx.queue.submit([encoder.finish()]);
        out.read(ctx).await
    }
}
