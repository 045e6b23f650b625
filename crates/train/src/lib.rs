//! ProspectNet in burn: the model (`model`), its forward pass and losses (`forward`),
//! the inputs (`sample`), inference to joint predictions (`predict`), training
//! (`train`) and the safetensors export every backend loads (`export`).
//!
//! burn stays in this crate (and the CLI feature that uses it): the wasm build and
//! `prospect-core` never compile it.

pub mod diagnose;
pub mod error;
pub mod export;
pub mod forward;
pub mod model;
pub mod predict;
pub mod sample;
pub mod train;

pub use error::ModelError;
pub use model::ProspectNet;
