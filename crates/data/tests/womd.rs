//! WOMD import and export against fixtures written by the official library
//! (`tools/womd-fixtures/make_fixtures.py`): every map feature kind, validity gaps with
//! WOMD's −1 fill, large ids, fields we skip as unknown, an 11-state test-split file,
//! and the official decoding of our submission.

use prospect_core::metrics::eval::constant_velocity;
use prospect_core::scenario::Scenario;
use prospect_data::womd::tfrecord::{RecordError, write_record};
use prospect_data::womd::{SubmissionInfo, WomdError, read_tfrecord, submission, write_tfrecord};
use prost::Message;
use serde_json::Value;
use std::path::{Path, PathBuf};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/womd")
}

fn expected() -> Value {
    serde_json::from_slice(&std::fs::read(fixtures().join("expected.json")).unwrap()).unwrap()
}

fn check(ours: &Scenario, want: &Value) {
    let id = want["scenario_id"].as_str().unwrap();
    assert_eq!(ours.scenario_id, id);
    assert_eq!(
        ours.has_future,
        want["has_future"].as_bool().unwrap(),
        "{id}"
    );
    assert_eq!(ours.num_steps() as u64, want["steps"].as_u64().unwrap());
    assert_eq!(
        ours.source.window_s[0],
        want["window_s"][0].as_f64().unwrap()
    );
    assert_eq!(
        ours.source.window_s[1],
        want["window_s"][1].as_f64().unwrap()
    );
    let tracks = want["tracks"].as_array().unwrap();
    assert_eq!(ours.tracks.len(), tracks.len());
    for (t, w) in ours.tracks.iter().zip(tracks) {
        assert_eq!(t.id, w["id"].as_i64().unwrap());
        assert_eq!(
            t.object_type.name(),
            w["object_type"].as_str().unwrap(),
            "track {}",
            t.id
        );
        let valid: Vec<bool> = w["valid"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_bool().unwrap())
            .collect();
        assert_eq!(t.valid, valid, "track {}", t.id);
        for (k, (x, y)) in t.x.iter().zip(&t.y).enumerate() {
            assert_eq!(*x, w["x"][k].as_f64().unwrap(), "track {} x[{k}]", t.id);
            assert_eq!(*y, w["y"][k].as_f64().unwrap(), "track {} y[{k}]", t.id);
            // f32 fields: the proto holds f32, Python printed them as f64.
            assert_eq!(f64::from(t.heading[k]), w["heading"][k].as_f64().unwrap());
            assert_eq!(f64::from(t.length[k]), w["length"][k].as_f64().unwrap());
        }
    }
    let lanes = want["lanes"].as_array().unwrap();
    assert_eq!(
        ours.map.lanes.len(),
        lanes.len(),
        "lanes of under two points are dropped"
    );
    for (l, w) in ours.map.lanes.iter().zip(lanes) {
        assert_eq!(l.id, w["id"].as_i64().unwrap());
        let ids = |v: &Value| {
            v.as_array()
                .unwrap()
                .iter()
                .map(|i| i.as_i64().unwrap())
                .collect::<Vec<_>>()
        };
        assert_eq!(l.predecessors, ids(&w["predecessors"]), "lane {}", l.id);
        assert_eq!(l.successors, ids(&w["successors"]), "lane {}", l.id);
        assert_eq!(l.left_neighbors, ids(&w["left_neighbors"]), "lane {}", l.id);
        assert_eq!(
            l.right_neighbors,
            ids(&w["right_neighbors"]),
            "lane {}",
            l.id
        );
        assert_eq!(l.is_junction, w["is_junction"].as_bool().unwrap());
        assert_eq!(serde_json::to_value(l.lane_type).unwrap(), w["lane_type"]);
        let points: Vec<[f64; 2]> = w["points"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()])
            .collect();
        assert_eq!(l.points, points);
        match w["speed_limit_mph"].as_f64() {
            Some(mph) => assert_eq!(l.speed_limit_mps, Some((mph * 0.44704) as f32)),
            None => assert_eq!(l.speed_limit_mps, None),
        }
    }
    let pairs = |v: &Value| -> Vec<(i64, String)> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|p| (p[0].as_i64().unwrap(), p[1].as_str().unwrap().to_string()))
            .collect()
    };
    let lines: Vec<(i64, String)> = ours
        .map
        .road_lines
        .iter()
        .map(|l| {
            (
                l.id,
                serde_json::to_value(l.kind)
                    .unwrap()
                    .as_str()
                    .unwrap()
                    .into(),
            )
        })
        .collect();
    assert_eq!(
        lines,
        pairs(&want["road_lines"]),
        "all nine road line kinds"
    );
    let edges: Vec<(i64, String)> = ours
        .map
        .road_edges
        .iter()
        .map(|e| {
            (
                e.id,
                serde_json::to_value(e.kind)
                    .unwrap()
                    .as_str()
                    .unwrap()
                    .into(),
            )
        })
        .collect();
    assert_eq!(edges, pairs(&want["road_edges"]));
    let stops = want["stop_lines"].as_array().unwrap();
    assert_eq!(ours.map.stop_lines.len(), stops.len());
    for (s, w) in ours.map.stop_lines.iter().zip(stops) {
        assert_eq!(s.id, w[0].as_i64().unwrap());
        assert_eq!(
            s.lane_ids,
            w[1].as_array()
                .unwrap()
                .iter()
                .map(|i| i.as_i64().unwrap())
                .collect::<Vec<_>>()
        );
        assert_eq!(
            s.points,
            vec![[w[2][0].as_f64().unwrap(), w[2][1].as_f64().unwrap()]]
        );
    }
    let signals: Vec<u64> = ours
        .map
        .traffic_lights
        .iter()
        .map(|s| s.len() as u64)
        .collect();
    let want_signals: Vec<u64> = want["signals_per_step"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    assert_eq!(signals, want_signals);
    assert_eq!(
        ours.interactive_pair.to_vec(),
        want["interactive_pair"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_i64().unwrap())
            .collect::<Vec<_>>()
    );
    assert_eq!(
        ours.tracks_to_predict,
        want["tracks_to_predict"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_i64().unwrap())
            .collect::<Vec<_>>()
    );
}

#[test]
fn official_files_import_as_the_definitions_say() {
    let want = expected();
    let interactive = read_tfrecord(&fixtures().join("official-interactive.tfrecord")).unwrap();
    assert_eq!(interactive.len(), 2);
    for (s, w) in interactive
        .iter()
        .zip(want["interactive"].as_array().unwrap())
    {
        check(s, w);
        assert!(
            s.tracks.iter().any(|t| t.id == 2_147_483_000),
            "large track ids survive"
        );
        assert!(
            s.map.lanes.iter().any(|l| l.id == 9_000_000_000),
            "large feature ids survive"
        );
    }
    let test = read_tfrecord(&fixtures().join("official-test.tfrecord-00000-of-00001")).unwrap();
    assert_eq!(test.len(), 1);
    check(&test[0], &want["test"][0]);
    assert!(!test[0].has_future);
}

#[test]
fn our_writer_round_trips_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let official = read_tfrecord(&fixtures().join("official-interactive.tfrecord")).unwrap();
    let path = dir.path().join("ours.tfrecord");
    write_tfrecord(&path, &official).unwrap();
    let back = read_tfrecord(&path).unwrap();
    for (a, b) in official.iter().zip(&back) {
        assert_eq!(a.tracks, b.tracks);
        assert_eq!(a.map, b.map);
        assert_eq!(
            (a.interactive_pair, &a.tracks_to_predict),
            (b.interactive_pair, &b.tracks_to_predict)
        );
        assert_eq!(a.source.window_s, b.source.window_s);
    }
    // Simulator scenes too (ids fit int32): tracks, map and pair come back bit for bit,
    // but for the right of way, which WOMD has no field for: it comes back unknown.
    let demo =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/test/sumo-berlin-test-200.shard");
    let scenes: Vec<Scenario> = prospect_data::read_shard(&demo)
        .unwrap()
        .into_iter()
        .take(5)
        .collect();
    write_tfrecord(&path, &scenes).unwrap();
    assert!(scenes.iter().any(|s| s.map.lanes.iter().any(|l| l.yields_to.is_some())));
    for (a, b) in scenes.iter().zip(read_tfrecord(&path).unwrap()) {
        assert_eq!(a.tracks, b.tracks);
        let mut lanes = a.map.lanes.clone();
        lanes.iter_mut().for_each(|l| l.yields_to = None);
        assert_eq!(lanes, b.map.lanes);
        assert_eq!(a.interactive_pair, b.interactive_pair);
    }
}

#[test]
fn damage_is_a_typed_error() {
    let dir = tempfile::tempdir().unwrap();
    let good = std::fs::read(fixtures().join("official-interactive.tfrecord")).unwrap();
    let path = dir.path().join("bad.tfrecord");

    let mut flipped = good.clone();
    flipped[100] ^= 0x20;
    std::fs::write(&path, &flipped).unwrap();
    let e = read_tfrecord(&path).unwrap_err();
    assert!(
        matches!(
            e,
            WomdError::Record {
                source: RecordError::DataChecksum { record: 0 },
                ..
            }
        ),
        "{e}"
    );

    std::fs::write(&path, &good[..good.len() - 7]).unwrap();
    let e = read_tfrecord(&path).unwrap_err();
    assert!(
        matches!(
            e,
            WomdError::Record {
                source: RecordError::Truncated { record: 1, .. },
                ..
            }
        ),
        "{e}"
    );

    let mut not_proto = Vec::new();
    write_record(&mut not_proto, b"\xff\xff\xff\xff not a protocol buffer").unwrap();
    std::fs::write(&path, &not_proto).unwrap();
    let e = read_tfrecord(&path).unwrap_err();
    assert!(matches!(e, WomdError::Decode { record: 0, .. }), "{e}");
    assert!(e.to_string().contains("not a Scenario proto"));
}

#[test]
fn test_split_predictions_export_as_the_official_library_decodes_them() {
    let test = read_tfrecord(&fixtures().join("official-test.tfrecord-00000-of-00001")).unwrap();
    let records: Vec<_> = test.iter().map(|s| constant_velocity(s).unwrap()).collect();
    // The fields of the command in docs/womd.md that made submission.bin.
    let info = SubmissionInfo {
        account_name: "prospect@example.org".into(),
        method_name: "prospectnet-cv".into(),
        authors: vec!["A. Author".into(), "B. Author".into()],
        affiliation: "ProspectNet".into(),
        description: "constant velocity".into(),
        num_model_parameters: "0".into(),
        ..SubmissionInfo::default()
    };
    let bytes = submission(&records, &info).unwrap().encode_to_vec();
    let committed = std::fs::read(fixtures().join("submission.bin")).unwrap();
    assert!(
        bytes == committed,
        "our submission bytes changed: regenerate and re-decode them (docs/womd.md)"
    );
    // The official decoding of those bytes (protobuf text format).
    let text = std::fs::read_to_string(fixtures().join("submission.txt")).unwrap();
    assert!(text.contains("submission_type: INTERACTION_PREDICTION"));
    assert!(text.contains("scenario_id: \"fixture-test-1\""));
    assert!(
        text.contains("account_name: \"prospect@example.org\"")
            && text.contains("unique_method_name: \"prospectnet-cv\"")
    );
    assert_eq!(text.matches("object_id: 7\n").count(), 1);
    assert_eq!(text.matches("object_id: 2147483000\n").count(), 1);
    assert_eq!(
        text.matches("center_x:").count(),
        32,
        "two agents × 16 points at 2 Hz"
    );
    assert!(text.contains("confidence: 1"));
}
