//! The `prospectnet` facade: one name for the whole workspace, and the package whose
//! top-level `tests/` hold the cross-crate integration tests.

pub use prospect_core as core;
pub use prospect_data as data;
