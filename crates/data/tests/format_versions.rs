//! Shards of the scenario format's version 1 (before `Lane::yields_to`) read as the
//! current version, with the right of way unknown, and write back as the current one.
//! The fixture is the first two records of a version-1 shard of Berlin's test split,
//! cut as written.

use prospect_core::scenario::{FORMAT_VERSION, Scenario};
use prospect_data::{ShardReader, read_shard, write_shard};
use std::path::{Path, PathBuf};

fn version_1_shard() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/format-v1.shard")
}

fn header_format(path: &Path) -> u32 {
    let bytes = std::fs::read(path).unwrap();
    u32::from_le_bytes(bytes[12..16].try_into().unwrap())
}

#[test]
fn a_version_1_shard_reads_as_the_current_version_and_writes_back_as_it() {
    let path = version_1_shard();
    assert_eq!(header_format(&path), 1, "the fixture is a version-1 shard");
    let scenarios = read_shard(&path).unwrap();
    assert_eq!(scenarios.len(), 2);
    for s in &scenarios {
        assert_eq!(s.format_version, FORMAT_VERSION, "{}", s.scenario_id);
        assert!(s.map.lanes.len() > 10 && s.map.lanes.iter().any(|l| l.is_junction), "{}", s.scenario_id);
        assert!(s.map.lanes.iter().all(|l| l.yields_to.is_none()), "{}: version 1 has no right of way", s.scenario_id);
    }
    let streamed: Vec<Scenario> = ShardReader::open(&path).unwrap().collect::<Result<_, _>>().unwrap();
    assert_eq!(streamed, scenarios, "the streaming reader decodes version 1 alike");

    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("current.shard");
    let mut given = scenarios.clone();
    let ids: Vec<i64> = given[0].map.lanes.iter().filter(|l| l.is_junction).map(|l| l.id).collect();
    given[0].map.lanes.iter_mut().find(|l| l.is_junction).unwrap().yields_to = Some(ids[1..].to_vec());
    write_shard(&out, &given).unwrap();
    assert_eq!(header_format(&out), FORMAT_VERSION);
    assert_eq!(read_shard(&out).unwrap(), given, "the current version keeps the right of way");
}
