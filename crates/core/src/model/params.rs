//! The model's parameters as typed host arrays, and the one schema that names them.
//!
//! [`build`] walks the model in a fixed order and asks a [`TensorSource`] for each
//! tensor by its file name and shape: the same walk lists the expected tensors of a
//! config, draws random weights, and takes a checked file's tensors, so names and
//! shapes exist in one place (docs/weights.md describes them).

use crate::features::VECTOR_FEATURES;
use crate::model::config::{ModelConfig, Stage};
use crate::model::input::STATE_FEATURES;
use crate::scenario::FUTURE_STEPS;

/// Gives the schema walk its tensors.
pub trait TensorSource {
    fn take(&mut self, name: &str, shape: &[usize]) -> Vec<f32>;
}

/// `y = x · W + b`, `W` `[in, out]` row-major (burn's layout).
#[derive(Debug, Clone, PartialEq)]
pub struct LinearParams {
    pub weight: Vec<f32>,
    pub bias: Vec<f32>,
    pub in_dim: usize,
    pub out_dim: usize,
}

/// Layer norm over the last dimension, ε = 1e-5, biased variance.
#[derive(Debug, Clone, PartialEq)]
pub struct NormParams {
    pub gamma: Vec<f32>,
    pub beta: Vec<f32>,
}

/// `output(relu(norm(input(x))))`.
#[derive(Debug, Clone, PartialEq)]
pub struct MlpParams {
    pub input: LinearParams,
    pub norm: NormParams,
    pub output: LinearParams,
}

/// One subgraph layer: per-vector linear, layer norm, ReLU.
#[derive(Debug, Clone, PartialEq)]
pub struct SubgraphParams {
    pub linear: LinearParams,
    pub norm: NormParams,
}

/// Query, key, value and output projections and the layer norm of an attention layer
/// with a residual (the global graph and every joint layer).
#[derive(Debug, Clone, PartialEq)]
pub struct AttentionParams {
    pub query: LinearParams,
    pub key: LinearParams,
    pub value: LinearParams,
    pub output: LinearParams,
    pub norm: NormParams,
}

#[derive(Debug, Clone, PartialEq)]
pub struct EncoderParams {
    pub subgraph: Vec<SubgraphParams>,
    pub attention: AttentionParams,
    /// The agent's state MLP, added to its embedding.
    pub state: MlpParams,
}

#[derive(Debug, Clone, PartialEq)]
pub struct HeadsParams {
    pub target: MlpParams,
    pub motion: MlpParams,
    pub score: MlpParams,
}

/// A GRU gate: an input transform `[in, h]` and a hidden transform `[h, h]`.
#[derive(Debug, Clone, PartialEq)]
pub struct GateParams {
    pub input: LinearParams,
    pub hidden: LinearParams,
}

/// burn's `Gru` with `reset_after = true` (docs/weights.md).
#[derive(Debug, Clone, PartialEq)]
pub struct GruParams {
    pub update: GateParams,
    pub reset: GateParams,
    pub new: GateParams,
}

#[derive(Debug, Clone, PartialEq)]
pub struct JointParams {
    pub gru: GruParams,
    pub layers: Vec<AttentionParams>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ModelParams {
    pub encoder: EncoderParams,
    pub heads: HeadsParams,
    /// A joint model's block and pair scorer; `None` for a marginal-stage file.
    pub joint: Option<JointParams>,
    pub pair: Option<MlpParams>,
}

/// Input width of the pair scorer's side of one agent: probability and trajectory.
pub const PAIR_SIDE: usize = 1 + 2 * FUTURE_STEPS;

struct Walk<'a> {
    source: &'a mut dyn TensorSource,
}

impl Walk<'_> {
    fn linear(&mut self, name: &str, in_dim: usize, out_dim: usize) -> LinearParams {
        LinearParams {
            weight: self.source.take(&format!("{name}.weight"), &[in_dim, out_dim]),
            bias: self.source.take(&format!("{name}.bias"), &[out_dim]),
            in_dim,
            out_dim,
        }
    }

    fn norm(&mut self, name: &str, d: usize) -> NormParams {
        NormParams {
            gamma: self.source.take(&format!("{name}.gamma"), &[d]),
            beta: self.source.take(&format!("{name}.beta"), &[d]),
        }
    }

    fn mlp(&mut self, name: &str, d_in: usize, h: usize, d_out: usize) -> MlpParams {
        MlpParams {
            input: self.linear(&format!("{name}.input"), d_in, h),
            norm: self.norm(&format!("{name}.norm"), h),
            output: self.linear(&format!("{name}.output"), h, d_out),
        }
    }

    fn attention(&mut self, name: &str, h: usize) -> AttentionParams {
        AttentionParams {
            query: self.linear(&format!("{name}.query"), h, h),
            key: self.linear(&format!("{name}.key"), h, h),
            value: self.linear(&format!("{name}.value"), h, h),
            output: self.linear(&format!("{name}.output"), h, h),
            norm: self.norm(&format!("{name}.norm"), h),
        }
    }

    fn gate(&mut self, name: &str, d_in: usize, h: usize) -> GateParams {
        GateParams {
            input: self.linear(&format!("{name}.input_transform"), d_in, h),
            hidden: self.linear(&format!("{name}.hidden_transform"), h, h),
        }
    }
}

/// Walks every tensor of `config`'s model (see the module docs).
pub fn build(config: &ModelConfig, source: &mut dyn TensorSource) -> ModelParams {
    let h = config.hidden;
    let mut w = Walk { source };
    let subgraph = (0..config.subgraph_layers)
        .map(|i| SubgraphParams {
            linear: w.linear(
                &format!("encoder.subgraph.{i}.linear"),
                if i == 0 { VECTOR_FEATURES } else { 2 * h },
                h,
            ),
            norm: w.norm(&format!("encoder.subgraph.{i}.norm"), h),
        })
        .collect();
    let encoder = EncoderParams {
        subgraph,
        attention: w.attention("encoder", h),
        state: w.mlp("encoder.state", STATE_FEATURES, h, h),
    };
    let heads = HeadsParams {
        target: w.mlp("heads.target", h + config.target_features(), h, 3),
        motion: w.mlp("heads.motion", h + 2, h, 2 * config.motion_basis),
        score: w.mlp("heads.score", h + config.score_row_width(), h, 1),
    };
    let (joint, pair) = if config.stage == Stage::Joint {
        let gru = GruParams {
            update: w.gate("joint.gru.update_gate", 2, h),
            reset: w.gate("joint.gru.reset_gate", 2, h),
            new: w.gate("joint.gru.new_gate", 2, h),
        };
        let layers = (0..config.joint_layers)
            .map(|i| w.attention(&format!("joint.layers.{i}"), h))
            .collect();
        let pair = w.mlp("pair.mlp", config.pair_input_width(), h, 1);
        (Some(JointParams { gru, layers }), Some(pair))
    } else {
        (None, None)
    };
    ModelParams {
        encoder,
        heads,
        joint,
        pair,
    }
}
