//! ProspectNet core.
//!
//! Everything here is plain Rust with no I/O beyond (de)serialisation, so it compiles
//! to `wasm32-unknown-unknown` unchanged:
//!
//! - [`scenario`]: the scenario format (91 steps at 10 Hz, WOMD-like) and its validation;
//! - [`geometry`]: rigid transforms between world and agent frames;
//! - [`render`]: SVG pictures of a scenario in the look of the paper's figures;
//! - [`cpu`]: the CPU reference implementation of every op of the forward pass;
//! - [`synthetic`]: deterministic synthetic junction scenes for tests, benchmarks and demos.

pub mod cpu;
pub mod features;
pub mod geometry;
pub mod lanes;
pub mod metrics;
pub mod model;
pub mod render;
pub mod scenario;
pub mod synthetic;

pub use scenario::{Scenario, ScenarioError};
