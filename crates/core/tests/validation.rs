//! One test per validation rule: each broken rule gives its own typed error, naming the
//! field and the track or lane id.

use prospect_core::scenario::{FORMAT_VERSION, HISTORY_STEPS, LaneSignal, Scenario, ScenarioError, SignalState};
use prospect_core::synthetic::{SyntheticConfig, junction_scenario};

fn scene() -> Scenario {
    junction_scenario(42, &SyntheticConfig::default())
}

fn rejected(s: &Scenario) -> ScenarioError {
    let via_struct = s.validate().expect_err("scenario must be rejected");
    // The JSON path reports the same error (NaN travels as `null`).
    let via_json = Scenario::from_json_str(&s.to_json_string()).expect_err("JSON must be rejected");
    assert_eq!(via_struct, via_json);
    via_struct
}

#[test]
fn a_valid_scene_passes_and_round_trips_through_json_exactly() {
    let s = scene();
    s.validate().unwrap();
    let back = Scenario::from_json_str(&s.to_json_string()).unwrap();
    assert_eq!(back, s);
    assert_eq!(back.to_json_string(), s.to_json_string());
    let pretty = Scenario::from_json_str(&s.to_json_string_pretty()).unwrap();
    assert_eq!(pretty, s);
}

#[test]
fn non_finite_track_value_names_track_field_and_step() {
    let mut s = scene();
    let id = s.tracks[3].id;
    s.tracks[3].vy[57] = f32::INFINITY;
    let e = rejected(&s);
    assert_eq!(
        e,
        ScenarioError::NonFiniteTrack {
            track_id: id,
            field: "vy",
            step: 57
        }
    );
    assert!(e.to_string().contains(&format!("track {id}")) && e.to_string().contains("`vy`"));

    let mut s = scene();
    s.tracks[0].x[0] = f64::NAN;
    assert_eq!(
        rejected(&s),
        ScenarioError::NonFiniteTrack {
            track_id: 1,
            field: "x",
            step: 0
        }
    );
}

#[test]
fn json_null_is_reported_as_a_non_finite_value() {
    let s = scene();
    let mut v: serde_json::Value = serde_json::from_str(&s.to_json_string()).unwrap();
    v["tracks"][1]["heading"][12] = serde_json::Value::Null;
    let e = Scenario::from_json_str(&v.to_string()).unwrap_err();
    assert_eq!(
        e,
        ScenarioError::NonFiniteTrack {
            track_id: 2,
            field: "heading",
            step: 12
        }
    );
}

#[test]
fn wrong_step_count_names_the_field() {
    let mut s = scene();
    s.tracks[2].width.pop();
    let id = s.tracks[2].id;
    assert_eq!(
        rejected(&s),
        ScenarioError::StepCount {
            track_id: id,
            field: "width",
            found: 90,
            expected: 91
        }
    );
}

#[test]
fn history_only_scenes_need_eleven_steps() {
    let mut s = scene();
    s.has_future = false;
    // 91 steps while has_future is false: rejected.
    assert!(matches!(
        rejected(&s),
        ScenarioError::StepCount {
            expected: 11,
            found: 91,
            ..
        }
    ));
    for t in &mut s.tracks {
        t.truncate(HISTORY_STEPS);
    }
    s.validate().unwrap();
    assert_eq!(Scenario::from_json_str(&s.to_json_string()).unwrap(), s);
}

#[test]
fn pair_track_missing() {
    let mut s = scene();
    s.interactive_pair[1] = 999;
    assert_eq!(
        rejected(&s),
        ScenarioError::PairTrackMissing { track_id: 999 }
    );
}

#[test]
fn pair_of_one_track() {
    let mut s = scene();
    s.interactive_pair = [2, 2];
    assert_eq!(rejected(&s), ScenarioError::PairSameTrack { track_id: 2 });
}

#[test]
fn pair_track_invalid_at_current_step() {
    let mut s = scene();
    s.tracks[1].valid[10] = false;
    let e = rejected(&s);
    assert_eq!(e, ScenarioError::PairInvalidAtCurrent { track_id: 2 });
    assert!(e.to_string().contains("current step (10)"));
}

#[test]
fn tracks_to_predict_must_exist() {
    let mut s = scene();
    s.tracks_to_predict.push(-7);
    assert_eq!(
        rejected(&s),
        ScenarioError::PredictTrackMissing { track_id: -7 }
    );
}

#[test]
fn empty_map() {
    let mut s = scene();
    s.map.lanes.clear();
    s.map.stop_lines.clear();
    assert_eq!(rejected(&s), ScenarioError::EmptyMap);
}

#[test]
fn non_finite_lane_point_names_the_lane() {
    let mut s = scene();
    let id = s.map.lanes[4].id;
    s.map.lanes[4].points[3][1] = f64::NEG_INFINITY;
    assert_eq!(
        rejected(&s),
        ScenarioError::NonFiniteMap {
            feature: "lane",
            id,
            field: "points",
            index: 3
        }
    );
}

#[test]
fn lane_needs_two_points() {
    let mut s = scene();
    let id = s.map.lanes[0].id;
    s.map.lanes[0].points.truncate(1);
    assert_eq!(
        rejected(&s),
        ScenarioError::TooFewPoints {
            feature: "lane",
            id,
            found: 1,
            needed: 2
        }
    );
}

#[test]
fn lane_topology_must_refer_to_known_lanes() {
    let mut s = scene();
    let id = s.map.lanes[0].id;
    s.map.lanes[0].successors.push(4242);
    assert_eq!(
        rejected(&s),
        ScenarioError::UnknownLane {
            feature: "lane",
            id,
            field: "successors",
            target: 4242
        }
    );
}

#[test]
fn duplicate_ids() {
    let mut s = scene();
    let dup = s.tracks[0].clone();
    s.tracks.push(dup);
    assert_eq!(rejected(&s), ScenarioError::DuplicateTrack { track_id: 1 });

    let mut s = scene();
    let dup = s.map.lanes[5].clone();
    s.map.lanes.push(dup.clone());
    assert_eq!(
        rejected(&s),
        ScenarioError::DuplicateMapId {
            feature: "lane",
            id: dup.id
        }
    );
}

#[test]
fn box_size_must_be_positive_where_valid() {
    let mut s = scene();
    s.tracks[0].length[20] = 0.0;
    assert_eq!(
        rejected(&s),
        ScenarioError::NonPositiveSize {
            track_id: 1,
            field: "length",
            step: 20
        }
    );
}

#[test]
fn traffic_lights_need_one_entry_per_step() {
    let mut s = scene();
    let lane_id = s.map.lanes[0].id;
    let signal = LaneSignal {
        lane_id,
        state: SignalState::Go,
        stop_point: None,
    };
    s.map.traffic_lights = vec![vec![signal.clone()]; 90];
    assert_eq!(
        rejected(&s),
        ScenarioError::SignalStepCount {
            found: 90,
            expected: 91
        }
    );
    s.map.traffic_lights = vec![vec![signal]; 91];
    s.validate().unwrap();
    s.map.traffic_lights[30][0].lane_id = 77_777;
    assert!(matches!(
        rejected(&s),
        ScenarioError::UnknownLane { target: 77_777, .. }
    ));
}

#[test]
fn unsupported_version_and_empty_id() {
    let mut s = scene();
    s.format_version = 9;
    assert_eq!(
        rejected(&s),
        ScenarioError::UnsupportedVersion {
            found: 9,
            supported: FORMAT_VERSION
        }
    );
    let mut s = scene();
    s.scenario_id.clear();
    assert_eq!(rejected(&s), ScenarioError::EmptyScenarioId);
}

#[test]
fn malformed_json_reports_line_and_column() {
    let e = Scenario::from_json_str("{\n  \"format_version\": 1,\n  oops").unwrap_err();
    match e {
        ScenarioError::Json { line, .. } => assert_eq!(line, 3),
        other => panic!("expected a JSON error, got {other:?}"),
    }
    let e = Scenario::from_json_str(
        &scene()
            .to_json_string()
            .replace("\"has_future\"", "\"has_futur\""),
    )
    .unwrap_err();
    assert!(e.to_string().contains("has_futur"), "{e}");
}

#[test]
fn at_step_re_indexes_tracks_and_signals() {
    use prospect_core::scenario::{CURRENT_STEP, LaneSignal, NUM_STEPS, SignalState};
    let mut s = scene();
    // A signal state per step that names its step, to follow the shift.
    let lane = s.map.lanes[0].id;
    s.map.traffic_lights = (0..NUM_STEPS)
        .map(|k| {
            vec![LaneSignal {
                lane_id: lane,
                state: if k < 30 { SignalState::Stop } else { SignalState::Go },
                stop_point: Some([k as f64, 0.0]),
            }]
        })
        .collect();
    s.validate().unwrap();
    assert_eq!(s.at_step(CURRENT_STEP).unwrap(), s, "step 10 is the scenario itself");

    let later = s.at_step(35).unwrap();
    later.validate().unwrap();
    let (a, b) = (s.track(s.interactive_pair[0]).unwrap(), later.track(s.interactive_pair[0]).unwrap());
    assert_eq!(b.position(CURRENT_STEP), a.position(35));
    assert_eq!(b.position(0), a.position(25));
    assert_eq!(b.valid[NUM_STEPS - 25..], [false; 25], "the future past the end is invalid");
    assert!(b.valid[..NUM_STEPS - 25].iter().zip(&a.valid[25..]).all(|(x, y)| x == y));
    assert_eq!(later.map.traffic_lights[CURRENT_STEP][0].stop_point, Some([35.0, 0.0]));
    assert_eq!(later.map.traffic_lights[CURRENT_STEP][0].state, SignalState::Go);
    assert!(later.map.traffic_lights[NUM_STEPS - 1].is_empty());
    assert!((later.source.window_s[0] - s.source.window_s[0] - 2.5).abs() < 1e-9);

    let early = s.at_step(3).unwrap();
    early.validate().unwrap();
    let e = early.track(s.interactive_pair[0]).unwrap();
    assert_eq!(e.valid[..7], [false; 7], "steps before 0 are invalid");
    assert_eq!(e.position(CURRENT_STEP), a.position(3));

    assert!(matches!(s.at_step(NUM_STEPS), Err(ScenarioError::StepOutOfRange { .. })));
    let mut gone = s.clone();
    let id = gone.interactive_pair[1];
    gone.tracks.iter_mut().find(|t| t.id == id).unwrap().valid[50] = false;
    assert!(matches!(gone.at_step(50), Err(ScenarioError::PairInvalidAtStep { track_id, step: 50 }) if track_id == id));
}

#[test]
fn absurd_sizes_and_magnitudes_are_refused_naming_the_limit() {
    use prospect_core::scenario::limits;
    let good = scene();
    let limit_of = |s: &Scenario| match s.validate() {
        Err(ScenarioError::Limit { what, found, limit }) => format!("{what}: {found} > {limit}"),
        other => panic!("expected a limit error, got {other:?}"),
    };
    let mut s = good.clone();
    s.tracks[0].x[3] = 1e38;
    assert!(limit_of(&s).starts_with(&format!("track {}: `x` at step 3", s.tracks[0].id)), "{}", limit_of(&s));
    let mut s = good.clone();
    s.tracks[1].vy[50] = 1e6;
    assert!(limit_of(&s).contains("`vy` at step 50"));
    let mut s = good.clone();
    let far = s.map.lanes[0].points[0];
    s.map.lanes[0].points.push([far[0] + 80_000.0, far[1]]);
    assert!(limit_of(&s).contains("m long"), "{}", limit_of(&s));
    let mut s = good.clone();
    s.scenario_id = "x".repeat(5000);
    assert!(limit_of(&s).starts_with("scenario_id: 5000 bytes"));
    let mut s = good.clone();
    let track = s.tracks[2].clone();
    s.tracks = (0..limits::MAX_TRACKS as i64 + 1).map(|i| prospect_core::scenario::Track { id: 10_000 + i, ..track.clone() }).collect();
    assert!(limit_of(&s).starts_with("tracks: 10001 tracks"));
    // Text beyond the JSON limit is refused before it is parsed.
    let huge = " ".repeat(limits::MAX_JSON_BYTES + 1);
    assert!(matches!(Scenario::from_json_str(&huge), Err(ScenarioError::Limit { .. })));
    // Deep nesting is a JSON error, not a stack overflow.
    let deep = format!("{}{}", "[".repeat(100_000), "]".repeat(100_000));
    assert!(matches!(Scenario::from_json_str(&deep), Err(ScenarioError::Json { .. })));
    // The scene itself passes, with its coordinates near UTM's.
    good.validate().unwrap();
}

#[test]
fn right_of_way_names_lanes_of_the_map() {
    let mut s = scene();
    let junction: Vec<i64> = s.map.lanes.iter().filter(|l| l.is_junction).map(|l| l.id).collect();
    s.map.lanes.iter_mut().find(|l| l.id == junction[0]).unwrap().yields_to = Some(vec![junction[1], junction[2]]);
    s.map.lanes.iter_mut().find(|l| l.id == junction[1]).unwrap().yields_to = Some(vec![]);
    s.validate().unwrap();
    assert_eq!(Scenario::from_json_str(&s.to_json_string()).unwrap(), s, "JSON keeps it");
    s.map.lanes.iter_mut().find(|l| l.id == junction[1]).unwrap().yields_to = Some(vec![77_777]);
    assert_eq!(
        rejected(&s),
        ScenarioError::UnknownLane { feature: "lane", id: junction[1], field: "yields_to", target: 77_777 }
    );
}

#[test]
fn version_1_reads_as_the_current_version_without_the_right_of_way() {
    let s = scene();
    let mut v1: serde_json::Value = serde_json::from_str(&s.to_json_string()).unwrap();
    v1["format_version"] = 1.into();
    for lane in v1["map"]["lanes"].as_array_mut().unwrap() {
        lane.as_object_mut().unwrap().remove("yields_to");
    }
    let read = Scenario::from_json_str(&v1.to_string()).unwrap();
    assert_eq!(read.format_version, FORMAT_VERSION);
    assert!(read.map.lanes.iter().all(|l| l.yields_to.is_none()));
    assert_eq!(read, s, "the synthetic scene gives no right of way either");
    // A version-1 file holding the newer field is refused, not half read.
    v1["map"]["lanes"][0]["yields_to"] = serde_json::json!([]);
    assert_eq!(
        Scenario::from_json_str(&v1.to_string()).unwrap_err(),
        ScenarioError::NewerField { field: "yields_to", version: 2 }
    );
}

