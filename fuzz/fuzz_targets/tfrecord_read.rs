//! TFRecord bytes → records (length and data CRCs) → WOMD protos → scenarios, or typed
//! errors at each step.
#![no_main]

use libfuzzer_sys::fuzz_target;
use prost::Message;
use prospect_data::womd::tfrecord::RecordReader;
use prospect_data::womd::{from_proto, proto};

fuzz_target!(|data: &[u8]| {
    for record in RecordReader::new(data).take(64) {
        let Ok(bytes) = record else { break };
        let Ok(p) = proto::Scenario::decode(bytes.as_slice()) else { continue };
        let _ = from_proto(&p, "fuzz", std::path::Path::new("fuzz.tfrecord"));
    }
});
