//! Shard bytes → scenarios or a typed `ShardError`.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = prospect_data::shard::decode_shard(data, std::path::Path::new("fuzz.shard"));
});
