//! Adapter and device creation, and what can go wrong talking to the GPU.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

/// Everything that can go wrong talking to the GPU.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GpuError {
    #[error(
        "no GPU adapter found ({0}); on Linux install a Vulkan driver (e.g. Mesa's lavapipe: \
         `apt-get install mesa-vulkan-drivers`), in a browser enable WebGPU"
    )]
    NoAdapter(String),
    #[error("the GPU adapter refused a device with the WebGPU default limits: {0}")]
    Device(String),
    #[error("the GPU device was lost ({0}); create a new backend to go on")]
    DeviceLost(String),
    #[error("the GPU reported an error: {0}")]
    Validation(String),
    #[error("reading a GPU buffer back failed: {0}")]
    Readback(String),
    #[error("{op}: {message}")]
    Shape { op: &'static str, message: String },
    #[error("the GPU backend does not support this model: {0}")]
    Unsupported(String),
}

/// A device and queue with the WebGPU default limits, and what the device has
/// reported since: loss, or an error outside any error scope.
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter_info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
    lost: Arc<AtomicBool>,
    lost_reason: Arc<Mutex<Option<String>>>,
    error: Arc<Mutex<Option<String>>>,
}

impl GpuContext {
    /// Picks an adapter (honouring `WGPU_BACKEND`, `WGPU_ADAPTER_NAME`, …) and opens a
    /// device with `wgpu::Limits::default()`: the limits browsers guarantee.
    pub async fn new() -> Result<GpuContext, GpuError> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = instance
            .request_adapter(&wgpu::RequestAdapterOptions::default())
            .await
            .map_err(|e| GpuError::NoAdapter(e.to_string()))?;
        let adapter_info = adapter.get_info();
        let limits = wgpu::Limits::default();
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("prospect"),
                required_limits: limits.clone(),
                ..Default::default()
            })
            .await
            .map_err(|e| GpuError::Device(e.to_string()))?;
        let lost = Arc::new(AtomicBool::new(false));
        let lost_reason = Arc::new(Mutex::new(None));
        let error = Arc::new(Mutex::new(None));
        {
            let (lost, reason) = (lost.clone(), lost_reason.clone());
            device.set_device_lost_callback(move |why, message| {
                lost.store(true, Ordering::SeqCst);
                if let Ok(mut r) = reason.lock() {
                    *r = Some(format!("{why:?}: {message}"));
                }
            });
        }
        {
            // wgpu's default handler panics; an error is a value here.
            let error = error.clone();
            device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
                let message = match &e {
                    wgpu::Error::Validation { description, .. } | wgpu::Error::Internal { description, .. } => {
                        description.trim().to_string()
                    }
                    other => other.to_string(),
                };
                if let Ok(mut slot) = error.lock() {
                    slot.get_or_insert(message);
                }
            }));
        }
        Ok(GpuContext {
            device,
            queue,
            adapter_info,
            limits,
            lost,
            lost_reason,
            error,
        })
    }

    /// [`GpuContext::new`], blocking (native only).
    #[cfg(not(target_arch = "wasm32"))]
    pub fn new_blocking() -> Result<GpuContext, GpuError> {
        pollster::block_on(Self::new())
    }

    /// A one-line description of the adapter, e.g. for test logs and benchmarks.
    pub fn describe(&self) -> String {
        let i = &self.adapter_info;
        format!("{} ({:?}, {:?}, driver {})", i.name, i.backend, i.device_type, i.driver_info)
    }

    /// An error if the device is lost or has reported one; the first error is kept.
    pub fn check(&self) -> Result<(), GpuError> {
        if self.lost.load(Ordering::SeqCst) {
            let reason = self
                .lost_reason
                .lock()
                .ok()
                .and_then(|r| r.clone())
                .unwrap_or_else(|| "no reason given".into());
            return Err(GpuError::DeviceLost(reason));
        }
        match self.error.lock().ok().and_then(|e| e.clone()) {
            Some(e) => Err(GpuError::Validation(e)),
            None => Ok(()),
        }
    }

    pub fn is_lost(&self) -> bool {
        self.lost.load(Ordering::SeqCst)
    }

    pub(crate) fn pipeline(&self, label: &str, source: &str) -> wgpu::ComputePipeline {
        let module = self.device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(label),
            source: wgpu::ShaderSource::Wgsl(source.into()),
        });
        self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(label),
            layout: None,
            module: &module,
            entry_point: Some("main"),
            compilation_options: Default::default(),
            cache: None,
        })
    }
}
