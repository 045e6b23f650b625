//! ProspectNet data (native only): binary scenario shards, dataset directories with
//! their manifest, and discovery of scenario files. The SUMO pipeline and the Waymo
//! Open Motion Dataset import live here too.

pub mod dataset;
pub mod files;
pub mod quality;
pub mod shard;
pub mod sumo;
pub mod womd;

pub use dataset::{
    Dataset, DatasetError, Manifest, SimulationRecord, Split, append_simulation, write_dataset,
};
pub use files::{InputError, InputKind, convert, read_scenarios};
pub use shard::{ShardError, ShardReader, read_shard, write_shard};
