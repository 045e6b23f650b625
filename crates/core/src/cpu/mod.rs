//! The CPU reference backend: plain loops, one function per op of the forward pass.
//!
//! These functions define what each op computes. The GPU kernels in
//! `prospect-wgsl-kernels` are tested against them op by op.

pub mod ops;
