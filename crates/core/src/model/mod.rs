//! Pieces of the ProspectNet forward pass that every backend shares: the pair-scoring
//! target and loss, and the final selection of K joint predictions. (The network layers
//! themselves are ops: `crate::cpu::ops` and the GPU kernels.)

pub mod pairs;
pub mod selection;
