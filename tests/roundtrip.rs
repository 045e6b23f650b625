//! Lossless conversion: JSON → shard → JSON reproduces every value bit for bit,
//! including −0.0, subnormals and values near the limits of f32 and f64.

use proptest::prelude::*;
use prospect_core::scenario::Scenario;
use prospect_core::synthetic::{SyntheticConfig, junction_scenario};
use prospect_data::files::{convert, read_scenarios};
use prospect_data::{read_shard, write_shard};

/// Every float of a scenario as raw bits, in a fixed order.
fn float_bits(s: &Scenario) -> Vec<u64> {
    let mut bits = Vec::new();
    bits.extend(s.source.window_s.iter().map(|v| v.to_bits()));
    for t in &s.tracks {
        for (_, column) in t.f64_columns() {
            bits.extend(column.iter().map(|v| v.to_bits()));
        }
        for (_, column) in t.f32_columns() {
            bits.extend(column.iter().map(|v| u64::from(v.to_bits())));
        }
    }
    for lane in &s.map.lanes {
        bits.extend(lane.points.iter().flatten().map(|v| v.to_bits()));
        bits.extend(lane.speed_limit_mps.map(|v| u64::from(v.to_bits())));
    }
    for e in &s.map.road_edges {
        bits.extend(e.points.iter().flatten().map(|v| v.to_bits()));
    }
    for stop in &s.map.stop_lines {
        bits.extend(stop.points.iter().flatten().map(|v| v.to_bits()));
    }
    bits
}

/// Coordinates: any value within the format's limit (`scenario::limits`), with the odd
/// bit patterns a lossless format must keep (−0, subnormals, the limit itself).
fn finite_f64() -> impl Strategy<Value = f64> {
    let max = prospect_core::scenario::limits::MAX_COORDINATE_M;
    prop_oneof![
        -max..=max,
        any::<f64>().prop_filter("finite, small", |v| v.is_finite() && v.abs() < 1.0),
        Just(-0.0),
        Just(f64::MIN_POSITIVE / 3.0),
        Just(max),
        Just(386_012.345_678_9),
    ]
}

/// Velocity components within the limit.
fn speed_f32() -> impl Strategy<Value = f32> {
    let max = prospect_core::scenario::limits::MAX_SPEED_MPS;
    prop_oneof![-max..=max, Just(-0.0f32), Just(f32::MIN_POSITIVE / 7.0), Just(max)]
}

fn finite_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        any::<f32>().prop_filter("finite", |v| v.is_finite()),
        Just(-0.0f32),
        Just(f32::MIN_POSITIVE / 7.0),
        Just(f32::MAX),
    ]
}

/// JSON text → Scenario → shard → Scenario → JSON text.
fn through_shard(json: &str) -> (Scenario, Scenario, String) {
    let dir = tempfile::tempdir().unwrap();
    let parsed = Scenario::from_json_str(json).unwrap();
    let path = dir.path().join("one.shard");
    write_shard(&path, std::slice::from_ref(&parsed)).unwrap();
    let back = read_shard(&path).unwrap().remove(0);
    let json_back = back.to_json_string();
    (parsed, back, json_back)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_finite_values_survive_json_and_shard(
        seed in 0u64..1000,
        positions in proptest::collection::vec(finite_f64(), 16),
        headings in proptest::collection::vec(finite_f32(), 8),
        speeds in proptest::collection::vec(speed_f32(), 8),
        lane_offsets in proptest::collection::vec(-1000.0f64..1000.0, 8),
    ) {
        let mut s = junction_scenario(seed, &SyntheticConfig::default());
        let (tracks, lanes) = (s.tracks.len(), s.map.lanes.len());
        for (i, v) in positions.into_iter().enumerate() {
            let t = &mut s.tracks[i % tracks];
            let step = (i * 7) % 91;
            if i % 2 == 0 { t.x[step] = v } else { t.y[step] = v }
        }
        for (i, v) in headings.into_iter().enumerate() {
            s.tracks[i % tracks].heading[(i * 11) % 91] = v;
        }
        for (i, v) in speeds.into_iter().enumerate() {
            let t = &mut s.tracks[i % tracks];
            let step = (i * 13) % 91;
            if i % 2 == 0 { t.vx[step] = v } else { t.vy[step] = v }
        }
        // Lane points moved by arbitrary amounts (a lane stays shorter than the limit).
        for (i, v) in lane_offsets.into_iter().enumerate() {
            let lane = &mut s.map.lanes[i % lanes];
            lane.points[i % 2][i % 2] += v;
        }
        let json = s.to_json_string();
        let (parsed, back, json_back) = through_shard(&json);
        prop_assert_eq!(float_bits(&parsed), float_bits(&s));
        prop_assert_eq!(float_bits(&back), float_bits(&s));
        prop_assert_eq!(json_back, json);
    }
}

#[test]
fn bundled_demo_scenarios_convert_to_a_shard_and_back_bit_exactly() {
    let demo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/demo");
    let originals = read_scenarios(&demo).unwrap();
    assert!(originals.len() >= 10, "the demo bundles scenarios");
    let dir = tempfile::tempdir().unwrap();
    let shard = dir.path().join("demo.shard");
    assert_eq!(convert(&demo, &shard).unwrap().scenarios, originals.len());
    let back_dir = dir.path().join("back");
    convert(&shard, &back_dir).unwrap();
    let mut files: Vec<_> = std::fs::read_dir(&demo)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    for original in files {
        let name = original.file_name().unwrap();
        let a = std::fs::read(&original).unwrap();
        let b = std::fs::read(back_dir.join(name)).unwrap();
        assert!(
            a == b,
            "{} differs after JSON → shard → JSON",
            name.to_string_lossy()
        );
    }
}

#[test]
fn history_only_scenarios_round_trip() {
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("docs/examples/minimal-scenario.json"),
    )
    .unwrap();
    let (parsed, back, json_back) = through_shard(&text);
    assert!(!parsed.has_future);
    assert_eq!(float_bits(&back), float_bits(&parsed));
    assert_eq!(json_back, parsed.to_json_string());
}
