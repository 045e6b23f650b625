//! Evaluating predictions of scenarios: the predictions file format, the
//! constant-velocity baseline, per-method reports and paired-bootstrap intervals.

use super::{
    Aggregate, BREAKDOWN_TYPES, Group, GroupScore, JointPrediction, Metrics, MetricsConfig,
    TruthTrack,
};
use super::{group_type, score_group};
use crate::scenario::{CURRENT_STEP, FUTURE_STEPS, ObjectType, STEP_HZ, Scenario};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One line of a predictions file (JSON Lines): the K joint predictions of a scenario's
/// pair, world coordinates, steps 11..=90 at 10 Hz, in descending score.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PredictionRecord {
    pub scenario_id: String,
    pub agent_ids: [i64; 2],
    pub pairs: Vec<ScoredPair>,
    /// A model's N marginal candidates of each agent (optional in files: `prospect
    /// predict --candidates` writes them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub candidates: Option<[AgentCandidates; 2]>,
    /// The narrowest margins of the model's greedy decisions (top-M, duplicate
    /// rejection, pair selection): what the parity comparator needs to tell a
    /// near-tie from a disagreement (docs/inference.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub decisions: Option<crate::model::selection::Margins>,
}

/// One agent's candidates: world coordinates, 80 points each, with probabilities.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentCandidates {
    pub probs: Vec<f64>,
    pub trajectories: Vec<Vec<[f64; 2]>>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScoredPair {
    /// A probability comparable across scenarios.
    pub score: f64,
    /// `[agent A, agent B]`, each 80 `[x, y]` points.
    pub trajectories: [Vec<[f64; 2]>; 2],
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EvalError {
    #[error(
        "scenario {scenario_id} has no future (has_future is false): it can be predicted, not evaluated"
    )]
    NoFuture { scenario_id: String },
    #[error("scenario {scenario_id}: {source}")]
    Scenario {
        scenario_id: String,
        source: crate::scenario::ScenarioError,
    },
    #[error("{method}: no prediction for scenario {scenario_id}")]
    MissingPrediction { method: String, scenario_id: String },
    #[error(
        "{method}: scenario {scenario_id}: agent_ids {got:?} are not the interactive pair {want:?}"
    )]
    WrongAgents {
        method: String,
        scenario_id: String,
        got: [i64; 2],
        want: [i64; 2],
    },
    #[error(
        "{method}: scenario {scenario_id}: pair {pair} agent {agent} has {found} points, expected 80"
    )]
    WrongLength {
        method: String,
        scenario_id: String,
        pair: usize,
        agent: usize,
        found: usize,
    },
    #[error("{method}: scenario {scenario_id}: pair {pair} has a non-finite score or point")]
    NonFinite {
        method: String,
        scenario_id: String,
        pair: usize,
    },
    #[error(
        "{method}: scenario {scenario_id} has no predicted pair (an empty prediction would leave the scenario out of every metric)"
    )]
    NoPairs { method: String, scenario_id: String },
    #[error("{method}: scenario {scenario_id} is predicted more than once")]
    Duplicate { method: String, scenario_id: String },
    #[error("{method}: line {line}: {message}")]
    BadLine {
        method: String,
        line: usize,
        message: String,
    },
}

/// Parses a predictions file (JSON Lines; blank lines are skipped).
pub fn parse_predictions(
    method: &str,
    text: &str,
) -> Result<BTreeMap<String, PredictionRecord>, EvalError> {
    let mut out = BTreeMap::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let record: PredictionRecord =
            serde_json::from_str(line).map_err(|e| EvalError::BadLine {
                method: method.into(),
                line: i + 1,
                message: e.to_string(),
            })?;
        let id = record.scenario_id.clone();
        if out.insert(id.clone(), record).is_some() {
            return Err(EvalError::Duplicate {
                method: method.into(),
                scenario_id: id,
            });
        }
    }
    Ok(out)
}

/// The pair's tracks, or the scenario's error naming it.
pub fn pair_tracks(scenario: &Scenario) -> Result<[&crate::scenario::Track; 2], EvalError> {
    scenario.pair_tracks().map_err(|source| EvalError::Scenario {
        scenario_id: scenario.scenario_id.clone(),
        source,
    })
}

/// The constant-velocity baseline: both agents continue at their current velocity.
pub fn constant_velocity(scenario: &Scenario) -> Result<PredictionRecord, EvalError> {
    let tracks = pair_tracks(scenario)?;
    let extrapolate = |t: &crate::scenario::Track| -> Vec<[f64; 2]> {
        let (p, v) = (
            t.position(CURRENT_STEP),
            [f64::from(t.vx[CURRENT_STEP]), f64::from(t.vy[CURRENT_STEP])],
        );
        (1..=FUTURE_STEPS)
            .map(|k| {
                [
                    p[0] + v[0] * k as f64 / STEP_HZ,
                    p[1] + v[1] * k as f64 / STEP_HZ,
                ]
            })
            .collect()
    };
    Ok(PredictionRecord {
        scenario_id: scenario.scenario_id.clone(),
        agent_ids: scenario.interactive_pair,
        pairs: vec![ScoredPair {
            score: 1.0,
            trajectories: [extrapolate(tracks[0]), extrapolate(tracks[1])],
        }],
        candidates: None,
        decisions: None,
    })
}

/// The group of `scenario` with `record`'s predictions, checked.
pub fn group_of(
    method: &str,
    scenario: &Scenario,
    record: &PredictionRecord,
) -> Result<Group, EvalError> {
    let id = &scenario.scenario_id;
    if !scenario.has_future {
        return Err(EvalError::NoFuture {
            scenario_id: id.clone(),
        });
    }
    let want = scenario.interactive_pair;
    let got = record.agent_ids;
    if got != want && got != [want[1], want[0]] {
        return Err(EvalError::WrongAgents {
            method: method.into(),
            scenario_id: id.clone(),
            got,
            want,
        });
    }
    if record.pairs.is_empty() {
        return Err(EvalError::NoPairs {
            method: method.into(),
            scenario_id: id.clone(),
        });
    }
    let tracks = pair_tracks(scenario)?;
    let mut predictions = Vec::with_capacity(record.pairs.len());
    for (pair, p) in record.pairs.iter().enumerate() {
        for (agent, t) in p.trajectories.iter().enumerate() {
            if t.len() != FUTURE_STEPS {
                return Err(EvalError::WrongLength {
                    method: method.into(),
                    scenario_id: id.clone(),
                    pair,
                    agent,
                    found: t.len(),
                });
            }
        }
        let finite = p.score.is_finite()
            && p.trajectories
                .iter()
                .flatten()
                .flatten()
                .all(|v| v.is_finite());
        if !finite {
            return Err(EvalError::NonFinite {
                method: method.into(),
                scenario_id: id.clone(),
                pair,
            });
        }
        predictions.push(JointPrediction {
            score: p.score,
            trajectories: p.trajectories.to_vec(),
        });
    }
    // In the order of the record's agent_ids (A, B or B, A).
    let agents = if got == want {
        [tracks[0], tracks[1]]
    } else {
        [tracks[1], tracks[0]]
    };
    Ok(Group {
        agents: agents.iter().map(|t| TruthTrack::from_track(t)).collect(),
        others: scenario
            .tracks
            .iter()
            .filter(|t| !got.contains(&t.id))
            .map(TruthTrack::from_track)
            .collect(),
        predictions,
    })
}

/// Scores of one method on every group, with each group's breakdown type.
#[derive(Debug, Clone)]
pub struct MethodScores {
    pub groups: Vec<(ObjectType, GroupScore)>,
}

impl MethodScores {
    pub fn score(groups: &[Group], config: &MetricsConfig) -> MethodScores {
        MethodScores {
            groups: groups
                .iter()
                .map(|g| (group_type(&g.agents), score_group(g, config)))
                .collect(),
        }
    }

    /// Metrics of the groups at `indices` (all types, then per breakdown type).
    fn report_of(
        &self,
        indices: &mut dyn Iterator<Item = usize>,
        steps: usize,
    ) -> (Vec<Metrics>, Vec<Vec<Metrics>>) {
        let mut all = Aggregate::new(steps);
        let mut by_type: Vec<Aggregate> = BREAKDOWN_TYPES
            .iter()
            .map(|_| Aggregate::new(steps))
            .collect();
        for i in indices {
            let (ty, score) = &self.groups[i];
            all.add(score);
            if let Some(t) = BREAKDOWN_TYPES.iter().position(|b| b == ty) {
                by_type[t].add(score);
            }
        }
        (
            all.metrics(),
            by_type.iter().map(Aggregate::metrics).collect(),
        )
    }
}

/// Metric values as the JSON report writes them.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct MetricValues {
    #[serde(rename = "minADE")]
    pub min_ade: f64,
    #[serde(rename = "minFDE")]
    pub min_fde: f64,
    pub miss_rate: f64,
    pub overlap_rate: f64,
    #[serde(rename = "mAP")]
    pub map: f64,
}

impl MetricValues {
    fn of(m: &Metrics) -> Option<MetricValues> {
        Some(MetricValues {
            min_ade: m.min_ade?,
            min_fde: m.min_fde?,
            miss_rate: m.miss_rate?,
            overlap_rate: m.overlap_rate?,
            map: m.map?,
        })
    }

    fn mean(values: &[MetricValues]) -> MetricValues {
        let n = values.len().max(1) as f64;
        let sum = |f: fn(&MetricValues) -> f64| values.iter().map(f).sum::<f64>() / n;
        MetricValues {
            min_ade: sum(|v| v.min_ade),
            min_fde: sum(|v| v.min_fde),
            miss_rate: sum(|v| v.miss_rate),
            overlap_rate: sum(|v| v.overlap_rate),
            map: sum(|v| v.map),
        }
    }

    pub fn get(&self, name: &str) -> f64 {
        match name {
            "minADE" => self.min_ade,
            "minFDE" => self.min_fde,
            "miss_rate" => self.miss_rate,
            "overlap_rate" => self.overlap_rate,
            _ => self.map,
        }
    }
}

pub const METRIC_NAMES: [&str; 5] = ["minADE", "minFDE", "miss_rate", "overlap_rate", "mAP"];

/// One method's report: per step (keys "3", "5", "8"), their mean, and per type.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MethodReport {
    #[serde(flatten)]
    pub steps: BTreeMap<String, MetricValues>,
    pub mean: MetricValues,
    pub by_type: BTreeMap<String, BTreeMap<String, MetricValues>>,
}

fn step_key(config: &MetricsConfig, i: usize) -> String {
    let s = config.steps[i].seconds();
    if s.fract() == 0.0 {
        format!("{s:.0}")
    } else {
        format!("{s}")
    }
}

impl MethodScores {
    pub fn report(&self, config: &MetricsConfig) -> MethodReport {
        let (all, by_type) = self.report_of(&mut (0..self.groups.len()), config.steps.len());
        let steps: BTreeMap<String, MetricValues> = all
            .iter()
            .enumerate()
            .filter_map(|(i, m)| MetricValues::of(m).map(|v| (step_key(config, i), v)))
            .collect();
        let mean = MetricValues::mean(&steps.values().copied().collect::<Vec<_>>());
        let by_type = BREAKDOWN_TYPES
            .iter()
            .zip(by_type)
            .filter_map(|(ty, metrics)| {
                let per_step: BTreeMap<String, MetricValues> = metrics
                    .iter()
                    .enumerate()
                    .filter_map(|(i, m)| MetricValues::of(m).map(|v| (step_key(config, i), v)))
                    .collect();
                (!per_step.is_empty()).then(|| (ty.name().to_uppercase(), per_step))
            })
            .collect();
        MethodReport {
            steps,
            mean,
            by_type,
        }
    }
}

/// Paired-bootstrap 95 % intervals of (A − B) per step and metric, over the same groups.
pub fn paired_bootstrap(
    a: &MethodScores,
    b: &MethodScores,
    config: &MetricsConfig,
    resamples: usize,
    seed: u64,
) -> BTreeMap<String, BTreeMap<String, [f64; 2]>> {
    let n = a.groups.len();
    assert_eq!(n, b.groups.len(), "paired bootstrap needs the same groups");
    let steps = config.steps.len();
    let mut state = seed ^ 0xB007_5742_u64;
    let mut next = move || {
        // SplitMix64: a fixed generator, so intervals are reproducible.
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    };
    // diffs[step][metric] = samples of A − B
    let mut diffs = vec![vec![Vec::with_capacity(resamples); METRIC_NAMES.len()]; steps + 1];
    for _ in 0..resamples {
        let picks: Vec<usize> = (0..n)
            .map(|_| (next() % n.max(1) as u64) as usize)
            .collect();
        let (ma, _) = a.report_of(&mut picks.iter().copied(), steps);
        let (mb, _) = b.report_of(&mut picks.iter().copied(), steps);
        let mut mean_diff = [0.0; 5];
        for s in 0..steps {
            if let (Some(va), Some(vb)) = (MetricValues::of(&ma[s]), MetricValues::of(&mb[s])) {
                for (m, name) in METRIC_NAMES.iter().enumerate() {
                    let d = va.get(name) - vb.get(name);
                    diffs[s][m].push(d);
                    mean_diff[m] += d / steps as f64;
                }
            }
        }
        for m in 0..METRIC_NAMES.len() {
            diffs[steps][m].push(mean_diff[m]);
        }
    }
    let mut out = BTreeMap::new();
    for (s, per_metric) in diffs.iter_mut().enumerate() {
        let key = if s == steps {
            "mean".to_string()
        } else {
            step_key(config, s)
        };
        let mut metrics = BTreeMap::new();
        for (m, samples) in per_metric.iter_mut().enumerate() {
            if samples.is_empty() {
                continue;
            }
            samples.sort_by(f64::total_cmp);
            let at = |q: f64| {
                samples[((q * (samples.len() - 1) as f64).round() as usize).min(samples.len() - 1)]
            };
            metrics.insert(METRIC_NAMES[m].to_string(), [at(0.025), at(0.975)]);
        }
        out.insert(key, metrics);
    }
    out
}
