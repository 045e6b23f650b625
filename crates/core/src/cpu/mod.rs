//! The CPU backend: plain Rust, `f32`, no dependencies, one thread per forward.
//!
//! [`ops`] defines what each op computes (plain loops, the reference the GPU kernels
//! are tested against); [`backend`] runs the forward on them.

pub mod backend;
pub mod ops;

pub use backend::{CpuBackend, CpuError, CpuParams, CpuTensor};
