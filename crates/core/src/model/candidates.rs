//! What the greedy, host-side steps of the forward do with the layers' outputs, for
//! every backend alike: duplicate rejection of an agent's M trajectories to its N
//! candidates, the moves of candidates between the agents' frames, and the final K
//! pairs (joint scores, or the marginal product) as a world-frame `PredictionRecord`.

use crate::cpu::ops::softmax;
use crate::geometry::Frame;
use crate::metrics::eval::{AgentCandidates, PredictionRecord, ScoredPair};
use crate::model::config::ModelConfig;
use crate::model::selection::SelectionConfig;
use crate::model::selection::{Margins, Selected, select_distinct, select_pairs, top_k, trajectory_distance};

/// One agent's N candidates after duplicate rejection.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidates {
    /// N trajectories of FUTURE_STEPS points, metres, in the agent's frame.
    pub trajectories: Vec<Vec<[f32; 2]>>,
    /// Their probabilities (softmax of the scores over the M, renormalised over the N).
    pub probs: Vec<f32>,
}

/// A rigid move of points from one agent's frame into another's, exact in `f64`
/// through the world frame and rounded to `f32` once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameMove {
    pub from: Frame,
    pub to: Frame,
}

impl FrameMove {
    pub fn apply(&self, p: [f32; 2]) -> [f32; 2] {
        let q = self.to.to_local(self.from.to_world([f64::from(p[0]), f64::from(p[1])]));
        [q[0] as f32, q[1] as f32]
    }

    /// The same move as `[cos, sin, tx, ty]` in `f32`: `q = R p + t` (for GPUs, which
    /// have no `f64`; the error is far below the parity tolerance at agent distances).
    pub fn relative(&self) -> [f32; 4] {
        let dh = self.from.heading - self.to.heading;
        let t = self.to.to_local(self.from.origin);
        [dh.cos() as f32, dh.sin() as f32, t[0] as f32, t[1] as f32]
    }
}

impl Candidates {
    /// The same candidates with their trajectories moved from frame `from` into `to`.
    pub fn in_frame(&self, from: &Frame, to: &Frame) -> Candidates {
        let moved = FrameMove { from: *from, to: *to };
        Candidates {
            trajectories: self
                .trajectories
                .iter()
                .map(|t| t.iter().map(|&p| moved.apply(p)).collect())
                .collect(),
            probs: self.probs.clone(),
        }
    }
}

/// Duplicate rejection of one agent: `trajectories` `[M, FUTURE_STEPS, 2]` ÷ `scale`,
/// `score_logits` `[M]` → the N best separated ones (`config.duplicate`), their
/// probabilities renormalised over the N, and the margins of the decisions.
pub fn select_candidates(trajectories: &[f32], score_logits: &[f32], config: &ModelConfig) -> (Candidates, Margins) {
    let m = score_logits.len();
    let steps = if m == 0 { 0 } else { trajectories.len() / (2 * m) };
    let scale = config.coordinate_scale;
    let all: Vec<Vec<[f32; 2]>> = trajectories
        .chunks_exact(2 * steps.max(1))
        .take(m)
        .map(|t| t.chunks_exact(2).map(|p| [p[0] * scale, p[1] * scale]).collect())
        .collect();
    let probs = softmax(score_logits);
    let Selected { kept, margins } = select_distinct(score_logits, &config.duplicate_selection(), |p, q| {
        trajectory_distance(&all[p], &all[q])
    });
    let total: f32 = kept.iter().map(|&k| probs[k]).sum::<f32>().max(f32::MIN_POSITIVE);
    let candidates = Candidates {
        probs: kept.iter().map(|&k| probs[k] / total).collect(),
        trajectories: kept.iter().map(|&k| all[k].clone()).collect(),
    };
    (candidates, margins)
}

/// One scenario's pair as the selection sees it: both agents' frames and candidates.
pub struct PairCandidates<'a> {
    pub scenario_id: &'a str,
    pub track_ids: [i64; 2],
    pub frames: [Frame; 2],
    pub candidates: [&'a Candidates; 2],
}

/// K pairs from the N × N joint scores: `logits` `[N·N]`, pair (i, j) at i·N + j.
pub fn joint_selection(pair: &PairCandidates, logits: &[f32], config: &ModelConfig) -> (PredictionRecord, Margins) {
    let n = pair.candidates[0].probs.len();
    let pairs: Vec<(usize, usize)> = (0..n).flat_map(|i| (0..n).map(move |j| (i, j))).collect();
    let probs = softmax(logits);
    select_and_record(pair, &pairs, logits, &probs, &config.selection)
}

/// K pairs from the product of each agent's top K, scored by the product of their
/// probabilities (Table 1's "Marginal").
pub fn marginal_selection(pair: &PairCandidates, config: &ModelConfig) -> (PredictionRecord, Margins) {
    product_selection(pair, config, config.selection.k)
}

/// K pairs from all N × N products of the agents' candidates, scored by the product of
/// their probabilities, by the joint mode's selection rule (`Mode::MarginalPool`).
pub fn marginal_pool_selection(pair: &PairCandidates, config: &ModelConfig) -> (PredictionRecord, Margins) {
    product_selection(pair, config, pair.candidates[0].probs.len().max(pair.candidates[1].probs.len()))
}

/// K pairs from the products of each agent's `per_agent` most likely candidates.
fn product_selection(pair: &PairCandidates, config: &ModelConfig, per_agent: usize) -> (PredictionRecord, Margins) {
    let [a, b] = pair.candidates;
    let log = |c: &Candidates| -> Vec<f32> { c.probs.iter().map(|p| p.ln()).collect() };
    let (la, lb) = (log(a), log(b));
    let (ta, tb) = (top_k(&la, per_agent), top_k(&lb, per_agent));
    let pairs: Vec<(usize, usize)> = ta.kept.iter().flat_map(|&i| tb.kept.iter().map(move |&j| (i, j))).collect();
    let rank: Vec<f32> = pairs.iter().map(|&(i, j)| la[i] + lb[j]).collect();
    let scores: Vec<f32> = pairs.iter().map(|&(i, j)| a.probs[i] * b.probs[j]).collect();
    let (record, margins) = select_and_record(pair, &pairs, &rank, &scores, &config.selection);
    (record, margins.min(ta.margins).min(tb.margins))
}

fn select_and_record(
    pair: &PairCandidates,
    pairs: &[(usize, usize)],
    rank: &[f32],
    scores: &[f32],
    config: &SelectionConfig,
) -> (PredictionRecord, Margins) {
    let [fa, fb] = &pair.frames;
    let [a, b] = pair.candidates;
    // Both agents in A's frame for the distances (they are rigid-invariant anyway).
    let b_in_a = b.in_frame(fb, fa);
    let trajectories: Vec<[&[[f32; 2]]; 2]> = pairs
        .iter()
        .map(|&(i, j)| [a.trajectories[i].as_slice(), b_in_a.trajectories[j].as_slice()])
        .collect();
    let selected = select_pairs(rank, &trajectories, config);
    let record = PredictionRecord {
        scenario_id: pair.scenario_id.to_string(),
        agent_ids: pair.track_ids,
        pairs: selected
            .kept
            .iter()
            .map(|&k| {
                let (i, j) = pairs[k];
                ScoredPair {
                    score: f64::from(scores[k]),
                    trajectories: [world(fa, &a.trajectories[i]), world(fb, &b.trajectories[j])],
                }
            })
            .collect(),
        candidates: Some([0, 1].map(|x| AgentCandidates {
            probs: pair.candidates[x].probs.iter().map(|&p| f64::from(p)).collect(),
            trajectories: pair.candidates[x]
                .trajectories
                .iter()
                .map(|t| world(&pair.frames[x], t))
                .collect(),
        })),
        decisions: None,
    };
    (record, selected.margins)
}

/// A trajectory of an agent's frame in world coordinates (`f64`).
pub fn world(frame: &Frame, t: &[[f32; 2]]) -> Vec<[f64; 2]> {
    t.iter().map(|p| frame.to_world([f64::from(p[0]), f64::from(p[1])])).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::FUTURE_STEPS;

    /// N = 8 straight candidates; the six most likely all end at the same point.
    fn agent(direction: [f32; 2]) -> Candidates {
        let end = |i: usize| if i < 6 { 10.0 } else { 10.0 + 20.0 * (i - 5) as f32 };
        Candidates {
            trajectories: (0..8)
                .map(|i| {
                    (1..=FUTURE_STEPS)
                        .map(|k| {
                            let t = end(i) * k as f32 / FUTURE_STEPS as f32;
                            [t * direction[0], t * direction[1]]
                        })
                        .collect()
                })
                .collect(),
            probs: (0..8).map(|i| 0.2 - 0.02 * i as f32).collect(),
        }
    }

    fn distinct_ends(record: &PredictionRecord) -> usize {
        let mut ends: Vec<[f64; 2]> = Vec::new();
        for p in &record.pairs {
            let [a, b] = &p.trajectories;
            let end = [a[FUTURE_STEPS - 1][0] + b[FUTURE_STEPS - 1][0], a[FUTURE_STEPS - 1][1] + b[FUTURE_STEPS - 1][1]];
            if ends.iter().all(|e| (e[0] - end[0]).abs() + (e[1] - end[1]).abs() > 1.0) {
                ends.push(end);
            }
        }
        ends.len()
    }

    #[test]
    fn the_pool_reaches_candidates_beyond_each_agents_top_k() {
        let (a, b) = (agent([1.0, 0.0]), agent([0.0, 1.0]));
        let pair = PairCandidates {
            scenario_id: "s",
            track_ids: [1, 2],
            frames: [Frame::world(), Frame::world()],
            candidates: [&a, &b],
        };
        let config = ModelConfig::default();
        let (product, _) = marginal_selection(&pair, &config);
        let (pool, _) = marginal_pool_selection(&pair, &config);
        assert_eq!(product.pairs.len(), config.selection.k);
        assert_eq!(pool.pairs.len(), config.selection.k);
        assert_eq!(product.pairs[0], pool.pairs[0], "the most likely pair is the same");
        // The top 6 × 6 are one joint future; the pool finds distinct ones.
        assert_eq!(distinct_ends(&product), 1);
        assert!(distinct_ends(&pool) >= 4, "{}", distinct_ends(&pool));
    }
}
