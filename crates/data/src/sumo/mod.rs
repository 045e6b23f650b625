//! The SUMO pipeline: a road network and simulated traffic become interactive scenarios.

pub mod mining;
pub mod net;
pub mod tracks;
