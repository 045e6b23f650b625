//! ProspectNet's GPU backend: hand-written WGSL compute kernels driven through wgpu.
//!
//! One op = one `.wgsl` file under `kernels/` + one thin Rust caller under `ops/`,
//! checked against the CPU reference in `prospect_core::cpu` on random inputs of
//! awkward sizes (see the workspace's `tests/gpu_ops.rs`).
//!
//! Every kernel is written to the WebGPU default limits (8 storage buffers per stage,
//! 256 invocations per workgroup), and the device is requested with exactly those
//! limits natively too, so what passes on lavapipe also runs in a browser.

pub mod context;
pub mod ops;
pub mod tensor;

pub use context::{GpuContext, GpuError};
pub use tensor::GpuTensor;
