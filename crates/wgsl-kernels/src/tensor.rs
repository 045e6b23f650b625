//! `f32` storage buffers and their upload/readback.

use crate::context::{GpuContext, GpuError};
use wgpu::util::DeviceExt;

/// A flat `f32` array on the GPU. Empty arrays hold a 4-byte buffer (WebGPU cannot
/// bind a zero-sized one) and are never dispatched over.
pub struct GpuTensor {
    pub buffer: wgpu::Buffer,
    pub len: usize,
}

impl GpuTensor {
    pub fn upload(ctx: &GpuContext, data: &[f32]) -> GpuTensor {
        let contents: &[u8] = if data.is_empty() {
            &[0u8; 4]
        } else {
            bytemuck::cast_slice(data)
        };
        let buffer = ctx
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: None,
                contents,
                usage: wgpu::BufferUsages::STORAGE
                    | wgpu::BufferUsages::COPY_SRC
                    | wgpu::BufferUsages::COPY_DST,
            });
        GpuTensor {
            buffer,
            len: data.len(),
        }
    }

    pub fn zeros(ctx: &GpuContext, len: usize) -> GpuTensor {
        let buffer = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: None,
            size: (len.max(1) * 4) as u64,
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        GpuTensor { buffer, len }
    }

    /// Copies the tensor back to the CPU. Asynchronous, as it must be in a browser;
    /// natively the device is polled until the copy is done.
    pub async fn read(&self, ctx: &GpuContext) -> Result<Vec<f32>, GpuError> {
        if self.len == 0 {
            return Ok(Vec::new());
        }
        let size = (self.len * 4) as u64;
        let staging = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        encoder.copy_buffer_to_buffer(&self.buffer, 0, &staging, 0, size);
        ctx.queue.submit([encoder.finish()]);
        let slice = staging.slice(..);
        let (sender, receiver) = futures_channel::oneshot::channel();
        slice.map_async(wgpu::MapMode::Read, move |result| {
            let _ = sender.send(result);
        });
        #[cfg(not(target_arch = "wasm32"))]
        ctx.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::Readback(e.to_string()))?;
        receiver
            .await
            .map_err(|_| GpuError::Readback("the device dropped the mapping request".into()))?
            .map_err(|e| GpuError::Readback(e.to_string()))?;
        let data = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| GpuError::Readback(e.to_string()))?;
            bytemuck::cast_slice::<u8, f32>(&view).to_vec()
        };
        staging.unmap();
        Ok(data)
    }
}

/// A small uniform buffer of `u32` shape information (the op's "info" block).
pub(crate) fn info_buffer(ctx: &GpuContext, words: &[u32]) -> wgpu::Buffer {
    // Uniform buffers are read in 16-byte rows: pad to a multiple of four words.
    let mut padded = words.to_vec();
    padded.resize(words.len().div_ceil(4).max(1) * 4, 0);
    ctx.device
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("info"),
            contents: bytemuck::cast_slice(&padded),
            usage: wgpu::BufferUsages::UNIFORM,
        })
}
