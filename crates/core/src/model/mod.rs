//! Pieces of the ProspectNet forward pass that every backend shares: the model config
//! (every size, serialized with the weights), the pair-scoring target and loss, and the
//! greedy selections (duplicate rejection, final K pairs). The network layers themselves
//! are ops: `crate::cpu::ops`, the GPU kernels, and the burn model in `prospect-train`.

pub mod config;
pub mod pairs;
pub mod selection;
