//! Batches of core's model inputs (`prospect_core::model::input`) as burn tensors:
//! packing only — every feature and normalisation is computed once, in core, for
//! every backend.

use burn::tensor::{Device, Int, Tensor, TensorData};
use prospect_core::features::VECTOR_FEATURES;
use prospect_core::model::config::ModelConfig;
use prospect_core::model::input::{AgentInput, STATE_FEATURES, Truth};
use prospect_core::scenario::FUTURE_STEPS;

/// A batch of agents as tensors (the layouts of `AgentInput`).
#[derive(Debug, Clone)]
pub struct AgentBatch {
    /// `[B, P, V, F]`.
    pub vectors: Tensor<4>,
    /// `[B, P, V]`.
    pub vector_mask: Tensor<3>,
    /// `[B, T, 2]`, scaled.
    pub targets: Tensor<3>,
    /// `[B, T, ModelConfig::target_features]`: what the target head reads of a target.
    pub target_features: Tensor<3>,
    /// `[B, T]`.
    pub target_mask: Tensor<2>,
    /// `[B, STATE_FEATURES]`.
    pub state: Tensor<2>,
    /// Per agent, metres (the score head's end features are computed on the host).
    pub constant_velocity_end: Vec<[f32; 2]>,
    pub truth: Option<TruthBatch>,
}

#[derive(Debug, Clone)]
pub struct TruthBatch {
    /// `[B, FUTURE_STEPS, 2]`, metres.
    pub future: Tensor<3>,
    /// `[B, FUTURE_STEPS]`.
    pub valid: Tensor<2>,
    /// `[B, 2]`, scaled.
    pub endpoint: Tensor<2>,
    /// `[B]`.
    pub label: Tensor<1, Int>,
}

fn floats<const D: usize>(data: Vec<f32>, shape: [usize; D], device: &Device) -> Tensor<D> {
    Tensor::from_data(TensorData::new(data, shape.to_vec()), device)
}

fn mask(m: &[bool]) -> impl Iterator<Item = f32> + '_ {
    m.iter().map(|&x| f32::from(u8::from(x)))
}

impl AgentBatch {
    pub fn new(agents: &[&AgentInput], config: &ModelConfig, device: &Device) -> AgentBatch {
        let b = agents.len();
        let (p, v) = (config.features.max_polylines, config.features.max_vectors);
        let t = config.features.targets.count;
        let scale = config.coordinate_scale;
        let cat = |f: &dyn Fn(&AgentInput) -> Vec<f32>| -> Vec<f32> { agents.iter().flat_map(|a| f(a)).collect() };
        let truth = agents.iter().all(|a| a.truth.is_some()).then(|| {
            let truths: Vec<&Truth> = agents.iter().filter_map(|a| a.truth.as_ref()).collect();
            let future: Vec<f32> = truths.iter().flat_map(|t| t.future.iter().copied()).collect();
            let valid: Vec<f32> = truths.iter().flat_map(|t| mask(&t.valid)).collect();
            let endpoint: Vec<f32> = truths
                .iter()
                .flat_map(|t| [t.endpoint[0] / scale, t.endpoint[1] / scale])
                .collect();
            let label: Vec<i64> = truths.iter().map(|t| t.label as i64).collect();
            TruthBatch {
                future: floats(future, [b, FUTURE_STEPS, 2], device),
                valid: floats(valid, [b, FUTURE_STEPS], device),
                endpoint: floats(endpoint, [b, 2], device),
                label: Tensor::from_data(TensorData::new(label, vec![b]), device),
            }
        });
        AgentBatch {
            vectors: floats(cat(&|a| a.vectors.clone()), [b, p, v, VECTOR_FEATURES], device),
            vector_mask: floats(cat(&|a| mask(&a.vector_mask).collect()), [b, p, v], device),
            targets: floats(cat(&|a| a.targets.clone()), [b, t, 2], device),
            target_features: floats(cat(&|a| a.target_features.clone()), [b, t, config.target_features()], device),
            target_mask: floats(cat(&|a| mask(&a.target_mask).collect()), [b, t], device),
            state: floats(cat(&|a| a.state.to_vec()), [b, STATE_FEATURES], device),
            constant_velocity_end: agents.iter().map(|a| a.constant_velocity_end).collect(),
            truth,
        }
    }
}
