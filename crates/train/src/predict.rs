//! Inference: scenarios → K scored joint predictions per pair, in world coordinates.
//!
//! `Mode::Joint` runs the joint stage and the pair scoring, then the final selection;
//! `Mode::Marginal` is Table 1's "Marginal": the Cartesian product of each agent's top
//! K candidates, scored by the product of their probabilities, then the same selection.

use std::path::Path;

use burn::module::Module;
use burn::tensor::Device;
use prospect_core::metrics::eval::PredictionRecord;
pub use prospect_core::model::Mode;
use prospect_core::model::candidates::{PairCandidates, joint_selection, marginal_pool_selection, marginal_selection};
use prospect_core::model::config::{ModelConfig, Stage};
use prospect_core::model::input::PairInput;
use prospect_core::model::selection::Margins;
use prospect_core::scenario::Scenario;

use crate::error::ModelError;
use crate::forward::{self, to_vec};
use crate::model::ProspectNet;
use crate::sample::AgentBatch;

/// Pairs per forward batch at inference.
pub const INFERENCE_BATCH: usize = 32;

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
            .map(|s| PairInput::new(s, &self.config))
            .collect::<Result<Vec<_>, _>>()?;
        let refs: Vec<&PairInput> = samples.iter().collect();
        let mut out = Vec::with_capacity(samples.len());
        for chunk in refs.chunks(INFERENCE_BATCH) {
            out.extend(self.predict_samples(chunk, mode));
        }
        Ok(out)
    }

    pub fn predict_samples(&self, pairs: &[&PairInput], mode: Mode) -> Vec<PredictionRecord> {
        let (config, device) = (&self.config, &self.device);
        let batches = [0, 1].map(|x| {
            let agents: Vec<_> = pairs.iter().map(|p| &p.agents[x]).collect();
            AgentBatch::new(&agents, config, device)
        });
        let (candidates, targets, margins, logits) = match mode {
            Mode::Marginal | Mode::MarginalPool => {
                let [a, b] = [0, 1].map(|x| {
                    let encoded = self.model.encoder.forward(&batches[x]);
                    forward::candidates(&forward::heads(&self.model, encoded.agent, &batches[x], config), config)
                });
                let margins: Vec<Margins> = a.margins.iter().zip(&b.margins).map(|(x, y)| x.min(*y)).collect();
                ([a.candidates, b.candidates], [a.targets, b.targets], margins, None)
            }
            Mode::Joint => {
                let output = forward::joint(&self.model, pairs, &batches, config, false, device);
                let logits = to_vec(output.pair_logits.clone());
                (output.candidates, output.targets, output.margins, Some(logits))
            }
        };
        let nn = config.n * config.n;
        pairs
            .iter()
            .enumerate()
            .map(|(i, pair)| {
                let view = PairCandidates::new(pair, [&candidates[0][i], &candidates[1][i]]).drawn_to([&targets[0][i], &targets[1][i]]);
                let (mut record, selection) = match (&logits, mode) {
                    (Some(l), _) => joint_selection(&view, &l[i * nn..(i + 1) * nn], config),
                    (None, Mode::MarginalPool) => marginal_pool_selection(&view, config),
                    (None, _) => marginal_selection(&view, config),
                };
                record.decisions = Some(margins[i].min(selection));
                record
            })
            .collect()
    }
}
