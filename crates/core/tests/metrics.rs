//! Properties and hand-computed cases of the WOMD interactive metrics.

use proptest::prelude::*;
use prospect_core::metrics::eval::{EvalError, MethodScores, constant_velocity, group_of};
use prospect_core::metrics::group::{average_precision, top_prediction_overlaps_itself};
use prospect_core::metrics::{
    Bucketing, Group, JointPrediction, MetricsConfig, TrajectoryType, TruthTrack, classify_track,
};
use prospect_core::scenario::{CURRENT_STEP, ObjectType};
use prospect_core::synthetic::{SyntheticConfig, junction_scenario};

fn groups(seeds: std::ops::Range<u64>, noise: f64) -> Vec<Group> {
    seeds
        .map(|seed| {
            let s = junction_scenario(seed, &SyntheticConfig::default());
            let mut record = constant_velocity(&s).unwrap();
            // Six modes: the baseline bent a little each, so some hit and some miss.
            let base = record.pairs[0].clone();
            record.pairs = (0..6)
                .map(|m| {
                    let mut p = base.clone();
                    p.score = 1.0 / (1.0 + m as f64 + (seed % 3) as f64);
                    for t in p.trajectories.iter_mut() {
                        for (k, q) in t.iter_mut().enumerate() {
                            let bend = noise * (m as f64 - 2.5) * (k as f64 / 80.0).powi(2);
                            q[0] += bend;
                            q[1] -= 0.5 * bend;
                        }
                    }
                    p
                })
                .collect();
            group_of("test", &s, &record).unwrap()
        })
        .collect()
}

fn transform(track: &mut TruthTrack, theta: f64, shift: [f64; 2]) {
    let (sn, c) = theta.sin_cos();
    for k in 0..track.x.len() {
        let (x, y) = (track.x[k], track.y[k]);
        track.x[k] = c * x - sn * y + shift[0];
        track.y[k] = sn * x + c * y + shift[1];
        let (vx, vy) = (track.vx[k], track.vy[k]);
        track.vx[k] = c * vx - sn * vy;
        track.vy[k] = sn * vx + c * vy;
        track.heading[k] += theta;
    }
}

fn transformed(g: &Group, theta: f64, shift: [f64; 2]) -> Group {
    let mut g = g.clone();
    for t in g.agents.iter_mut().chain(g.others.iter_mut()) {
        transform(t, theta, shift);
    }
    let (sn, c) = theta.sin_cos();
    for p in &mut g.predictions {
        for traj in &mut p.trajectories {
            for q in traj.iter_mut() {
                *q = [
                    c * q[0] - sn * q[1] + shift[0],
                    sn * q[0] + c * q[1] + shift[1],
                ];
            }
        }
    }
    g
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// Rotating and translating the whole scene (ground truth and predictions) changes
    /// no metric.
    #[test]
    fn metrics_are_invariant_under_rigid_transforms(
        theta in -3.2f64..3.2,
        tx in -5.0e5f64..5.0e5,
        ty in -5.0e5f64..5.0e5,
        first in 0u64..500,
    ) {
        let config = MetricsConfig::default();
        let original = groups(first..first + 12, 4.0);
        let moved: Vec<Group> = original.iter().map(|g| transformed(g, theta, [tx, ty])).collect();
        let a = MethodScores::score(&original, &config).report(&config);
        let b = MethodScores::score(&moved, &config).report(&config);
        prop_assert_eq!(a.steps.keys().collect::<Vec<_>>(), b.steps.keys().collect::<Vec<_>>());
        for (k, va) in &a.steps {
            let vb = &b.steps[k];
            for name in prospect_core::metrics::eval::METRIC_NAMES {
                let (x, y) = (va.get(name), vb.get(name));
                prop_assert!((x - y).abs() <= 1e-6 * x.abs().max(1.0), "{} at {} s: {} vs {}", name, k, x, y);
            }
        }
    }
}

#[test]
fn perfect_predictions_score_perfectly() {
    let config = MetricsConfig::default();
    let mut gs = groups(0..20, 0.0);
    for g in &mut gs {
        // One mode, the ground truth itself (further hits of a group would count as
        // false positives in mAP, as in the official metric).
        g.predictions.truncate(1);
        for p in &mut g.predictions {
            for (a, traj) in p.trajectories.iter_mut().enumerate() {
                *traj = (CURRENT_STEP + 1..91)
                    .map(|k| [g.agents[a].x[k], g.agents[a].y[k]])
                    .collect();
            }
        }
    }
    let r = MethodScores::score(&gs, &config).report(&config);
    for v in r.steps.values() {
        assert!(
            v.min_ade < 1e-12 && v.min_fde < 1e-12 && v.miss_rate == 0.0,
            "{v:?}"
        );
        assert!((v.map - 1.0).abs() < 1e-12, "{v:?}");
    }
}

#[test]
fn average_precision_by_hand() {
    // Two positives; samples by confidence: TP, FP, TP.
    // P/R: (1, 1/2), (1/2, 1/2), (2/3, 1): interpolated precision 1, 2/3, 2/3.
    let ap = average_precision(&[(0.9, true), (0.8, false), (0.7, true)], 2);
    assert!((ap - (0.5 * 1.0 + 0.5 * 2.0 / 3.0)).abs() < 1e-12, "{ap}");
    // On a tie, the false positive comes first.
    let ap = average_precision(&[(0.5, true), (0.5, false)], 1);
    assert!((ap - 0.5).abs() < 1e-12, "{ap}");
    assert_eq!(average_precision(&[(0.5, false)], 0), 0.0);
}

fn straight_track(dx: f64, dy: f64, dh: f64, speed: f64) -> TruthTrack {
    let n = 91;
    let mut t = TruthTrack {
        object_type: ObjectType::Vehicle,
        x: vec![0.0; n],
        y: vec![0.0; n],
        length: vec![4.5; n],
        width: vec![2.0; n],
        heading: vec![0.0; n],
        vx: vec![speed; n],
        vy: vec![0.0; n],
        valid: vec![true; n],
    };
    t.x[90] = dx;
    t.y[90] = dy;
    t.heading[90] = dh;
    t
}

#[test]
fn the_top_prediction_overlapping_itself() {
    // Both agents drive east, B 3 m or 1 m beside A (2 m wide boxes); the top prediction decides.
    let along = |y: f64| (0..16).map(|t| [2.0 * t as f64, y]).collect::<Vec<_>>();
    let prediction = |score: f64, gap: f64| JointPrediction {
        score,
        trajectories: vec![along(0.0), along(gap)],
    };
    let group = |predictions| Group {
        agents: vec![straight_track(0.0, 0.0, 0.0, 0.0), straight_track(0.0, 0.0, 0.0, 0.0)],
        others: vec![],
        predictions,
    };
    let config = MetricsConfig::default();
    let overlapping = group(vec![prediction(0.2, 3.0), prediction(0.7, 1.0)]);
    assert_eq!(top_prediction_overlaps_itself(&overlapping, &config), Some(true));
    let clear = group(vec![prediction(0.7, 3.0), prediction(0.2, 1.0)]);
    assert_eq!(top_prediction_overlaps_itself(&clear, &config), Some(false));
    assert_eq!(top_prediction_overlaps_itself(&group(vec![]), &config), None);
}

#[test]
fn trajectory_types_official_and_2022() {
    use TrajectoryType::*;
    let cases = [
        // (dx, dy, Δheading, speed) → (official, 2022)
        ((1.0, 0.5, 0.0, 1.0), (Stationary, Stationary)),
        ((4.0, 0.0, 0.0, 1.0), (Straight, Stationary)),
        ((40.0, 3.0, 0.1, 8.0), (StraightLeft, Straight)),
        ((40.0, -3.0, -0.1, 8.0), (StraightRight, Straight)),
        ((20.0, 15.0, 1.5, 8.0), (LeftTurn, LeftTurn)),
        ((20.0, -15.0, -1.5, 8.0), (RightTurn, RightTurn)),
        ((-2.0, 10.0, 3.0, 8.0), (LeftUTurn, LeftTurn)),
        ((-8.0, -10.0, -3.0, 8.0), (RightUTurn, RightUTurn)),
        // Δheading of +5.5 rad is −0.78 once normalised: a right turn officially, a left
        // turn in 2022 (whose right branch needs Δheading < −π/6 unnormalised).
        ((20.0, -15.0, 5.5, 8.0), (RightTurn, LeftTurn)),
    ];
    for ((dx, dy, dh, v), (official, old)) in cases {
        let t = straight_track(dx, dy, dh, v);
        assert_eq!(
            classify_track(&t, Bucketing::Official),
            Some(official),
            "official {dx} {dy} {dh}"
        );
        assert_eq!(
            classify_track(&t, Bucketing::Release2022),
            Some(old),
            "2022 {dx} {dy} {dh}"
        );
    }
    let mut t = straight_track(10.0, 0.0, 0.0, 5.0);
    t.valid[CURRENT_STEP] = false;
    assert_eq!(
        classify_track(&t, Bucketing::Official),
        None,
        "invalid now: unclassified"
    );
}

#[test]
fn scenarios_without_a_future_cannot_be_evaluated() {
    let mut s = junction_scenario(1, &SyntheticConfig::default());
    let record = constant_velocity(&s).unwrap();
    s.has_future = false;
    for t in &mut s.tracks {
        t.truncate(11);
    }
    assert!(matches!(
        group_of("m", &s, &record),
        Err(EvalError::NoFuture { .. })
    ));
}

#[test]
fn malformed_predictions_are_typed_errors() {
    let s = junction_scenario(2, &SyntheticConfig::default());
    let good = constant_velocity(&s).unwrap();
    let mut wrong_agents = good.clone();
    wrong_agents.agent_ids = [1, 99];
    assert!(matches!(
        group_of("m", &s, &wrong_agents),
        Err(EvalError::WrongAgents { .. })
    ));
    let mut short = good.clone();
    short.pairs[0].trajectories[1].pop();
    assert!(matches!(
        group_of("m", &s, &short),
        Err(EvalError::WrongLength {
            agent: 1,
            found: 79,
            ..
        })
    ));
    let mut empty = good.clone();
    empty.pairs.clear();
    assert!(matches!(
        group_of("m", &s, &empty),
        Err(EvalError::NoPairs { .. })
    ));
    let mut nan = good.clone();
    nan.pairs[0].score = f64::NAN;
    assert!(matches!(
        group_of("m", &s, &nan),
        Err(EvalError::NonFinite { pair: 0, .. })
    ));
    let text = format!(
        "{}\n{}\n",
        serde_json::to_string(&good).unwrap(),
        serde_json::to_string(&good).unwrap()
    );
    assert!(matches!(
        prospect_core::metrics::eval::parse_predictions("m", &text),
        Err(EvalError::Duplicate { .. })
    ));
    let e =
        prospect_core::metrics::eval::parse_predictions("m", "{\"scenario_id\": 3}").unwrap_err();
    assert!(e.to_string().contains("line 1"), "{e}");
}
