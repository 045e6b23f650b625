//! Inference: scenarios → K scored joint predictions per pair, in world coordinates.
//!
//! `Mode::Joint` runs the joint stage and the pair scoring, then the final selection;
//! `Mode::Marginal` is Table 1's "Marginal": the Cartesian product of each agent's top
//! K candidates, scored by the product of their probabilities, then the same selection.

use std::path::Path;

use burn::module::Module;
use burn::tensor::Device;
use burn::tensor::activation::softmax;
use prospect_core::metrics::eval::{PredictionRecord, ScoredPair};
use prospect_core::model::config::{ModelConfig, Stage};
use prospect_core::model::selection::select_pairs;
use prospect_core::scenario::Scenario;

use crate::error::ModelError;
use crate::forward::{self, Candidates, to_vec};
use crate::model::ProspectNet;
use crate::sample::{AgentBatch, PairSample};

/// Pairs per forward batch at inference.
pub const INFERENCE_BATCH: usize = 32;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    Marginal,
    Joint,
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::Marginal => "marginal",
            Mode::Joint => "joint",
        }
    }
}

/// A loaded model on a device, ready to predict.
pub struct Predictor {
    pub model: ProspectNet,
    pub config: ModelConfig,
    pub device: Device,
    pub source: String,
}

impl Predictor {
    pub fn load(path: &Path, device: &Device) -> Result<Predictor, ModelError> {
        let (model, config) = crate::export::load(path, device)?;
        Ok(Predictor {
            model: model.valid(),
            config,
            device: device.clone(),
            source: path.display().to_string(),
        })
    }

    pub fn new(model: ProspectNet, config: ModelConfig, device: &Device) -> Predictor {
        Predictor {
            model: model.valid(),
            config,
            device: device.clone(),
            source: "in memory".into(),
        }
    }

    /// The mode a `--mode` flag asks for, checked against what the weights hold.
    pub fn check_mode(&self, mode: Mode) -> Result<(), ModelError> {
        if mode == Mode::Joint && self.config.stage != Stage::Joint {
            return Err(ModelError::not_joint(&self.source, self.config.stage));
        }
        Ok(())
    }

    pub fn predict(&self, scenarios: &[Scenario], mode: Mode) -> Result<Vec<PredictionRecord>, ModelError> {
        self.check_mode(mode)?;
        let samples = scenarios
            .iter()
            .map(|s| PairSample::new(s, &self.config))
            .collect::<Result<Vec<_>, _>>()?;
        let refs: Vec<&PairSample> = samples.iter().collect();
        let mut out = Vec::with_capacity(samples.len());
        for chunk in refs.chunks(INFERENCE_BATCH) {
            out.extend(self.predict_samples(chunk, mode));
        }
        Ok(out)
    }

    pub fn predict_samples(&self, pairs: &[&PairSample], mode: Mode) -> Vec<PredictionRecord> {
        let (config, device) = (&self.config, &self.device);
        let batches = [0, 1].map(|x| {
            let agents: Vec<_> = pairs.iter().map(|p| &p.agents[x]).collect();
            AgentBatch::new(&agents, config, device)
        });
        match mode {
            Mode::Marginal => {
                let candidates = [0, 1].map(|x| {
                    let encoded = self.model.encoder.forward(&batches[x]);
                    forward::candidates(&forward::heads(&self.model, encoded.agent, &batches[x], config), config)
                });
                pairs
                    .iter()
                    .enumerate()
                    .map(|(i, pair)| marginal_product(pair, &candidates[0][i], &candidates[1][i], config))
                    .collect()
            }
            Mode::Joint => {
                let output = forward::joint(&self.model, pairs, &batches, config, false, device);
                let probs = to_vec(softmax(output.pair_logits.clone(), 1));
                let nn = config.n * config.n;
                pairs
                    .iter()
                    .enumerate()
                    .map(|(i, pair)| {
                        joint_selection(
                            pair,
                            &output.candidates[0][i],
                            &output.candidates[1][i],
                            &probs[i * nn..(i + 1) * nn],
                            config,
                        )
                    })
                    .collect()
            }
        }
    }
}

/// K pairs from the N × N joint scores.
fn joint_selection(
    pair: &PairSample,
    a: &Candidates,
    b: &Candidates,
    probs: &[f32],
    config: &ModelConfig,
) -> PredictionRecord {
    let n = a.trajectories.len();
    let pairs: Vec<(usize, usize)> = (0..n).flat_map(|i| (0..n).map(move |j| (i, j))).collect();
    select_and_record(pair, a, b, &pairs, probs, config)
}

/// K pairs from the product of each agent's top K.
fn marginal_product(pair: &PairSample, a: &Candidates, b: &Candidates, config: &ModelConfig) -> PredictionRecord {
    let top = |c: &Candidates| {
        let mut order: Vec<usize> = (0..c.probs.len()).collect();
        order.sort_by(|&i, &j| c.probs[j].total_cmp(&c.probs[i]).then(i.cmp(&j)));
        order.truncate(config.selection.k);
        order
    };
    let (ta, tb) = (top(a), top(b));
    let pairs: Vec<(usize, usize)> = ta.iter().flat_map(|&i| tb.iter().map(move |&j| (i, j))).collect();
    let scores: Vec<f32> = pairs.iter().map(|&(i, j)| a.probs[i] * b.probs[j]).collect();
    select_and_record(pair, a, b, &pairs, &scores, config)
}

fn select_and_record(
    pair: &PairSample,
    a: &Candidates,
    b: &Candidates,
    pairs: &[(usize, usize)],
    scores: &[f32],
    config: &ModelConfig,
) -> PredictionRecord {
    let [fa, fb] = [&pair.agents[0].frame, &pair.agents[1].frame];
    // Both agents in A's frame for the distances (they are rigid-invariant anyway).
    let b_in_a = b.in_frame(fb, fa);
    let trajectories: Vec<[&[[f32; 2]]; 2]> = pairs
        .iter()
        .map(|&(i, j)| [a.trajectories[i].as_slice(), b_in_a.trajectories[j].as_slice()])
        .collect();
    let kept = select_pairs(scores, &trajectories, &config.selection);
    let world = |frame: &prospect_core::geometry::Frame, t: &[[f32; 2]]| -> Vec<[f64; 2]> {
        t.iter()
            .map(|p| frame.to_world([f64::from(p[0]), f64::from(p[1])]))
            .collect()
    };
    PredictionRecord {
        scenario_id: pair.scenario_id.clone(),
        agent_ids: [pair.agents[0].track_id, pair.agents[1].track_id],
        pairs: kept
            .into_iter()
            .map(|k| {
                let (i, j) = pairs[k];
                ScoredPair {
                    score: f64::from(scores[k]),
                    trajectories: [world(fa, &a.trajectories[i]), world(fb, &b.trajectories[j])],
                }
            })
            .collect(),
    }
}
