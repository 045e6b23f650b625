//! ProspectNet's GPU backend: core's `Backend` on hand-written WGSL compute kernels,
//! driven through wgpu.
//!
//! One op = one `.wgsl` file under `kernels/` + one thin Rust caller under `ops/`,
//! checked against the CPU backend in `prospect_core::cpu` on random inputs of
//! awkward sizes (the workspace's `tests/gpu_ops.rs`); the whole model against the CPU
//! backend by the parity rules (`tests/gpu_model.rs`).
//!
//! Every kernel is written to the WebGPU default limits (8 storage buffers per stage,
//! 256 invocations and 16 KiB of workgroup storage per workgroup), and the device is
//! requested with exactly those limits natively too, so what passes on lavapipe also
//! runs in a browser.

pub mod backend;
pub mod context;
pub mod ops;
pub mod params;
pub mod tensor;

pub use backend::GpuBackend;
pub use context::{GpuContext, GpuError};
pub use params::GpuParams;
pub use tensor::{GpuTensor, PoolStats};
