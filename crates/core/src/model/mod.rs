//! ProspectNet outside any framework: the config (every size, serialized with the
//! weights), the weights file and its typed parameters, the model inputs, the
//! [`Backend`] trait and the forward pass written once over it, the host-side greedy
//! steps (duplicate rejection, pair selection) and the inference API ([`Model`]).
//!
//! The CPU backend is [`crate::cpu::CpuBackend`]; the GPU backend lives in
//! `prospect-wgsl-kernels`; burn's training model in `prospect-train` uses the same
//! inputs, selections and weights contract.

pub mod backend;
pub mod candidates;
pub mod compare;
pub mod config;
pub mod forward;
pub mod input;
pub mod motion;
pub mod pairs;
pub mod params;
pub mod predict;
pub mod selection;
pub mod weights;

pub use backend::Backend;
pub use forward::Mode;
pub use predict::{Model, PredictError, Prediction, block_on};
pub use weights::{Weights, WeightsError};
