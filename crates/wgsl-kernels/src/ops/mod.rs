//! One module per op; each compiles its kernel once per [`crate::GpuContext`].

pub mod linear;
pub mod weighted_attention;
