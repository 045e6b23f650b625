//! Scoring one group: per measurement step, its minADE, minFDE, miss, overlap and mAP
//! samples.

use super::buckets::group_bucket;
use super::{Group, MetricsConfig, StepConfig, TruthTrack, at_2hz, track_index};
use crate::geometry::{box_corners, polygons_overlap};
use crate::scenario::{CURRENT_STEP, Point};

/// One group at one measurement step. `None`: not measurable there.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StepScore {
    pub min_ade: Option<f64>,
    pub min_fde: Option<f64>,
    pub miss: Option<bool>,
    pub overlap: Option<bool>,
    /// The group's trajectory-type bucket (none: not in mAP).
    pub bucket: Option<usize>,
    /// (confidence, true positive) per visited prediction.
    pub ap_samples: Vec<(f64, bool)>,
    /// Whether the group counts as one possible positive.
    pub ap_positive: bool,
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct GroupScore {
    pub steps: Vec<StepScore>,
}

fn dist(a: Point, b: Point) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// The speed scale of the miss thresholds, from the speed at the current step.
fn speed_scale(track: &TruthTrack, config: &MetricsConfig) -> f64 {
    speed_scale_at(track.speed(CURRENT_STEP), config)
}

/// The speed scale of the miss thresholds at speed `v` (m/s): `speed_scale_lower`
/// below `speed_lower_bound`, `speed_scale_upper` above `speed_upper_bound`, linear
/// between.
pub fn speed_scale_at(v: f64, config: &MetricsConfig) -> f64 {
    let (lo, hi) = (config.speed_lower_bound, config.speed_upper_bound);
    if v < lo {
        config.speed_scale_lower
    } else if v > hi {
        config.speed_scale_upper
    } else {
        config.speed_scale_lower
            + (config.speed_scale_upper - config.speed_scale_lower) * (v - lo) / (hi - lo)
    }
}

/// Whether an error `[dx, dy]` (prediction − truth, metres) is within `step`'s miss
/// thresholds times `scale`, its lateral and longitudinal parts taken along the truth's
/// `heading`.
pub fn within_miss_thresholds(error: [f64; 2], heading: f64, step: &StepConfig, scale: f64) -> bool {
    let [lon, lat] = along(error, heading);
    lat.abs() <= step.lateral_miss_threshold * scale && lon.abs() <= step.longitudinal_miss_threshold * scale
}

/// How far `error` is from changing [`within_miss_thresholds`]' answer, metres: the
/// nearer of its lateral and longitudinal parts to its threshold.
pub fn miss_threshold_margin(error: [f64; 2], heading: f64, step: &StepConfig, scale: f64) -> f64 {
    let [lon, lat] = along(error, heading);
    (lat.abs() - step.lateral_miss_threshold * scale)
        .abs()
        .min((lon.abs() - step.longitudinal_miss_threshold * scale).abs())
}

/// `error`'s longitudinal and lateral parts along `heading`.
fn along(error: [f64; 2], heading: f64) -> [f64; 2] {
    let (c, s) = (heading.cos(), heading.sin());
    [c * error[0] + s * error[1], -s * error[0] + c * error[1]]
}

/// Heading of a predicted trajectory at point `t`: the mean of the adjacent segments'
/// angles.
fn predicted_heading(traj: &[Point], t: usize) -> f64 {
    let angle = |i: usize| (traj[i + 1][1] - traj[i][1]).atan2(traj[i + 1][0] - traj[i][0]);
    let n = traj.len();
    match (t > 0, t + 1 < n) {
        (true, true) => {
            let (a, b) = (angle(t - 1), angle(t));
            a + crate::geometry::wrap_angle(b - a) / 2.0
        }
        (true, false) => angle(t - 1),
        (false, true) => angle(t),
        (false, false) => 0.0,
    }
}

/// Scores `group` at every measurement step of `config`.
pub fn score_group(group: &Group, config: &MetricsConfig) -> GroupScore {
    let k = group.predictions.len().min(config.max_predictions);
    let predictions = &group.predictions[..k];
    let trajectories: Vec<Vec<Vec<Point>>> = predictions
        .iter()
        .map(|p| p.trajectories.iter().map(|t| at_2hz(t)).collect())
        .collect();
    let agents = &group.agents;
    let scales: Vec<f64> = agents.iter().map(|a| speed_scale(a, config)).collect();
    let bucket = group_bucket(agents, config.bucketing);
    let gt = |a: &TruthTrack, t: usize| [a.x[track_index(t)], a.y[track_index(t)]];
    let valid = |a: &TruthTrack, t: usize| a.valid.get(track_index(t)).copied().unwrap_or(false);
    // The highest-confidence prediction for the overlap.
    let top = most_confident(predictions);

    let steps = config
        .steps
        .iter()
        .map(|step| {
            let s = step.measurement_step;
            let mut out = StepScore {
                bucket,
                ..StepScore::default()
            };
            // minADE: every agent needs a valid step up to s.
            let ade = |m: usize| -> Option<f64> {
                let mut total = 0.0;
                for (a, agent) in agents.iter().enumerate() {
                    let errs: Vec<f64> = (0..=s)
                        .filter(|&t| valid(agent, t))
                        .map(|t| dist(trajectories[m][a][t], gt(agent, t)))
                        .collect();
                    if errs.is_empty() {
                        return None;
                    }
                    total += errs.iter().sum::<f64>() / errs.len() as f64;
                }
                Some(total / agents.len() as f64)
            };
            out.min_ade = (0..k).filter_map(ade).reduce(f64::min);
            let measurable = !agents.is_empty() && agents.iter().all(|a| valid(a, s));
            if measurable {
                let fde = |m: usize| {
                    agents
                        .iter()
                        .enumerate()
                        .map(|(a, agent)| dist(trajectories[m][a][s], gt(agent, s)))
                        .sum::<f64>()
                        / agents.len() as f64
                };
                out.min_fde = (0..k).map(fde).reduce(f64::min);
                let hit = |m: usize| {
                    agents.iter().enumerate().all(|(a, agent)| {
                        let i = track_index(s);
                        let (dx, dy) = (
                            trajectories[m][a][s][0] - agent.x[i],
                            trajectories[m][a][s][1] - agent.y[i],
                        );
                        within_miss_thresholds([dx, dy], agent.heading[i], step, scales[a])
                    })
                };
                if k > 0 {
                    out.miss = Some(!(0..k).any(hit));
                    let mut order: Vec<usize> = (0..k).collect();
                    order.sort_by(|&x, &y| predictions[y].score.total_cmp(&predictions[x].score));
                    let mut found = false;
                    for m in order {
                        let tp = !found && hit(m);
                        found |= tp;
                        out.ap_samples.push((predictions[m].score, tp));
                    }
                    out.ap_positive = true;
                }
            }
            if let Some(m) = top {
                let everyone: Vec<&TruthTrack> = agents.iter().chain(&group.others).collect();
                let mut any = false;
                for (a, agent) in agents.iter().enumerate() {
                    // As the official op: the predicted agent's box takes its size from
                    // the ground truth at that step whether or not that state is valid.
                    for t in 0..=s {
                        let i = track_index(t);
                        let p = trajectories[m][a][t];
                        let mine = box_corners(
                            p,
                            predicted_heading(&trajectories[m][a], t),
                            agent.length[i],
                            agent.width[i],
                        );
                        for (j, other) in everyone.iter().enumerate() {
                            if j == a || !(other.valid[CURRENT_STEP] && other.valid[i]) {
                                continue;
                            }
                            let theirs = box_corners(
                                [other.x[i], other.y[i]],
                                other.heading[i],
                                other.length[i],
                                other.width[i],
                            );
                            any |= polygons_overlap(&mine, &theirs);
                        }
                    }
                }
                out.overlap = Some(any);
            }
            out
        })
        .collect();
    GroupScore { steps }
}

/// The most confident of `predictions` (the first of equals), as the official op.
fn most_confident(predictions: &[super::JointPrediction]) -> Option<usize> {
    (0..predictions.len()).fold(None, |best: Option<usize>, i| match best {
        Some(b) if predictions[b].score >= predictions[i].score => Some(b),
        _ => Some(i),
    })
}

/// Whether the most confident prediction of a two-agent group has its agents' predicted
/// boxes overlap each other at any 2 Hz step up to 8 s (the boxes as the overlap
/// metric draws them: heading along the prediction, size from the ground truth). A
/// joint prediction should not: the two agents cannot both be there. `None`: no
/// prediction, or not two agents.
pub fn top_prediction_overlaps_itself(group: &Group, config: &MetricsConfig) -> Option<bool> {
    let k = group.predictions.len().min(config.max_predictions);
    let predictions = &group.predictions[..k];
    let top = most_confident(predictions)?;
    let [a, b] = group.agents.as_slice() else { return None };
    let trajectories: Vec<Vec<Point>> = predictions[top].trajectories.iter().map(|t| at_2hz(t)).collect();
    let [ta, tb] = trajectories.as_slice() else { return None };
    let box_of = |track: &TruthTrack, traj: &[Point], t: usize| {
        let i = track_index(t);
        box_corners(traj[t], predicted_heading(traj, t), track.length[i], track.width[i])
    };
    Some((0..ta.len().min(tb.len())).any(|t| polygons_overlap(&box_of(a, ta, t), &box_of(b, tb, t))))
}

/// PASCAL all-points average precision of `samples` with `positives` possible positives:
/// samples sorted by confidence (false positives first on ties), precision made
/// monotone from the right, area under the precision-recall steps.
pub fn average_precision(samples: &[(f64, bool)], positives: usize) -> f64 {
    if positives == 0 {
        return 0.0;
    }
    let mut sorted = samples.to_vec();
    sorted.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    let (mut tp, mut fp) = (0usize, 0usize);
    let mut points = Vec::with_capacity(sorted.len());
    for &(_, is_tp) in &sorted {
        if is_tp {
            tp += 1
        } else {
            fp += 1
        }
        points.push((tp as f64 / positives as f64, tp as f64 / (tp + fp) as f64));
    }
    for i in (0..points.len().saturating_sub(1)).rev() {
        points[i].1 = points[i].1.max(points[i + 1].1);
    }
    let mut ap = 0.0;
    let mut last_recall = 0.0;
    for (recall, precision) in points {
        ap += (recall - last_recall) * precision;
        last_recall = recall;
    }
    ap
}
