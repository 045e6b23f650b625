//! Our WOMD interactive metrics against golden values from the official
//! `motion_metrics` op (waymo-open-dataset 1.6.7), made by
//! `tools/womd-golden/make_golden.py`. No TensorFlow needed here.

use prospect_core::metrics::{
    Aggregate, BREAKDOWN_TYPES, Group, JointPrediction, Metrics, MetricsConfig, TruthTrack,
    group_type, score_group,
};
use prospect_core::scenario::ObjectType;
use serde::Deserialize;
use std::io::Read;

const TOLERANCE: f64 = 1e-5;

#[derive(Deserialize)]
struct Golden {
    breakdowns: Vec<String>,
    batch: Expected,
    groups: Vec<GoldenGroup>,
}

#[derive(Deserialize)]
struct Expected {
    min_ade: Vec<f64>,
    min_fde: Vec<f64>,
    miss_rate: Vec<f64>,
    overlap_rate: Vec<f64>,
    map: Vec<f64>,
}

#[derive(Deserialize)]
struct GoldenGroup {
    case: String,
    /// [track][step][x, y, length, width, heading, vx, vy]
    gt: Vec<Vec<[f32; 7]>>,
    valid: Vec<Vec<bool>>,
    object_type: Vec<u8>,
    /// [mode][agent][step][x, y]
    trajectories: Vec<Vec<Vec<[f32; 2]>>>,
    scores: Vec<f32>,
    expected: Expected,
}

fn load() -> Golden {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/crates/core/tests/golden/womd_interactive_golden.json.gz"
    );
    let mut text = String::new();
    flate2::read::GzDecoder::new(std::fs::File::open(path).unwrap())
        .read_to_string(&mut text)
        .unwrap();
    serde_json::from_str(&text).unwrap()
}

fn group(g: &GoldenGroup) -> Group {
    let tracks: Vec<TruthTrack> =
        g.gt.iter()
            .zip(&g.valid)
            .zip(&g.object_type)
            .map(|((states, valid), &ty)| {
                let col = |i: usize| states.iter().map(|s| f64::from(s[i])).collect::<Vec<f64>>();
                TruthTrack {
                    object_type: match ty {
                        1 => ObjectType::Vehicle,
                        2 => ObjectType::Pedestrian,
                        3 => ObjectType::Cyclist,
                        _ => ObjectType::Other,
                    },
                    x: col(0),
                    y: col(1),
                    length: col(2),
                    width: col(3),
                    heading: col(4),
                    vx: col(5),
                    vy: col(6),
                    valid: valid.clone(),
                }
            })
            .collect();
    let predictions = g
        .trajectories
        .iter()
        .zip(&g.scores)
        .map(|(mode, &score)| JointPrediction {
            score: f64::from(score),
            trajectories: mode
                .iter()
                .map(|a| {
                    a.iter()
                        .map(|p| [f64::from(p[0]), f64::from(p[1])])
                        .collect()
                })
                .collect(),
        })
        .collect();
    Group {
        agents: tracks[..2].to_vec(),
        others: tracks[2..].to_vec(),
        predictions,
    }
}

/// Our metrics in the op's breakdown order (type-major, then step); −1 where empty.
fn breakdowns(groups: &[Group], config: &MetricsConfig) -> Vec<Metrics> {
    let mut by_type: Vec<Aggregate> = BREAKDOWN_TYPES
        .iter()
        .map(|_| Aggregate::new(config.steps.len()))
        .collect();
    for g in groups {
        let ty = group_type(&g.agents);
        if let Some(i) = BREAKDOWN_TYPES.iter().position(|&t| t == ty) {
            by_type[i].add(&score_group(g, config));
        }
    }
    by_type.iter().flat_map(|a| a.metrics()).collect()
}

fn compare(what: &str, got: &[Metrics], want: &Expected, names: &[String]) -> Vec<String> {
    let mut errors = Vec::new();
    for (i, m) in got.iter().enumerate() {
        let pairs = [
            ("minADE", m.min_ade, want.min_ade[i]),
            ("minFDE", m.min_fde, want.min_fde[i]),
            ("MissRate", m.miss_rate, want.miss_rate[i]),
            ("OverlapRate", m.overlap_rate, want.overlap_rate[i]),
            ("mAP", m.map, want.map[i]),
        ];
        for (metric, ours, theirs) in pairs {
            let ours = ours.unwrap_or(-1.0);
            if (ours - theirs).abs() > TOLERANCE * theirs.abs().max(1.0) {
                errors.push(format!(
                    "{what} {} {metric}: ours {ours:.7}, official {theirs:.7}",
                    names[i]
                ));
            }
        }
    }
    errors
}

#[test]
fn matches_the_official_op_group_by_group_and_over_the_batch() {
    let golden = load();
    assert!(
        golden.groups.len() >= 200,
        "the golden file holds at least 200 edge-case groups"
    );
    let config = MetricsConfig::default();
    let groups: Vec<Group> = golden.groups.iter().map(group).collect();
    let mut errors = Vec::new();
    for (i, (g, golden_group)) in groups.iter().zip(&golden.groups).enumerate() {
        let what = format!("group {i} ({})", golden_group.case);
        errors.extend(compare(
            &what,
            &breakdowns(std::slice::from_ref(g), &config),
            &golden_group.expected,
            &golden.breakdowns,
        ));
    }
    errors.extend(compare(
        "batch",
        &breakdowns(&groups, &config),
        &golden.batch,
        &golden.breakdowns,
    ));
    let shown: Vec<&String> = errors.iter().take(40).collect();
    assert!(
        errors.is_empty(),
        "{} mismatches with the official op:\n{shown:#?}",
        errors.len()
    );
}
