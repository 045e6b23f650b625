//! The model's parameters in one storage buffer, uploaded once: every kernel reads its
//! weights at offsets it gets in its info block, so no op needs more than one binding
//! for them (WebGPU guarantees 8 storage buffers per stage).

use prospect_core::model::config::ModelConfig;
use prospect_core::model::params::{AttentionParams, GateParams, LinearParams, MlpParams, ModelParams, NormParams};

use crate::tensor::GpuTensor;

/// A linear layer's place in the buffer: `W` `[in, out]` at `w`, `b` `[out]` at `b`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LinearAt {
    pub w: u32,
    pub b: u32,
    pub in_dim: u32,
    pub out_dim: u32,
}

impl LinearAt {
    /// The layer restricted to input rows `from..to` of its weight (a part of an input
    /// `[a ; b]`).
    pub fn rows(self, from: u32, to: u32) -> LinearAt {
        LinearAt {
            w: self.w + from * self.out_dim,
            in_dim: to - from,
            ..self
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NormAt {
    pub gamma: u32,
    pub beta: u32,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MlpAt {
    pub input: LinearAt,
    pub norm: NormAt,
    pub output: LinearAt,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct AttentionAt {
    pub query: LinearAt,
    pub key: LinearAt,
    pub value: LinearAt,
    pub output: LinearAt,
    pub norm: NormAt,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct GateAt {
    pub input: LinearAt,
    pub hidden: LinearAt,
}

/// A model on the GPU: its one parameter buffer and where each layer sits in it.
pub struct GpuParams {
    pub(crate) buffer: GpuTensor,
    pub(crate) config: ModelConfig,
    pub(crate) subgraph: Vec<(LinearAt, NormAt)>,
    pub(crate) attention: AttentionAt,
    pub(crate) state: MlpAt,
    pub(crate) target: MlpAt,
    pub(crate) motion: MlpAt,
    pub(crate) score: MlpAt,
    /// Update, reset, new.
    pub(crate) gru: Option<[GateAt; 3]>,
    pub(crate) joint: Vec<AttentionAt>,
    pub(crate) pair: Option<MlpAt>,
}

impl GpuParams {
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }
}

/// Lays tensors end to end and remembers where each went.
#[derive(Default)]
pub(crate) struct Packer {
    pub data: Vec<f32>,
}

impl Packer {
    fn put(&mut self, values: &[f32]) -> u32 {
        let at = self.data.len() as u32;
        self.data.extend_from_slice(values);
        at
    }

    fn linear(&mut self, l: &LinearParams) -> LinearAt {
        LinearAt {
            w: self.put(&l.weight),
            b: self.put(&l.bias),
            in_dim: l.in_dim as u32,
            out_dim: l.out_dim as u32,
        }
    }

    fn norm(&mut self, n: &NormParams) -> NormAt {
        NormAt {
            gamma: self.put(&n.gamma),
            beta: self.put(&n.beta),
        }
    }

    fn mlp(&mut self, m: &MlpParams) -> MlpAt {
        MlpAt {
            input: self.linear(&m.input),
            norm: self.norm(&m.norm),
            output: self.linear(&m.output),
        }
    }

    fn attention(&mut self, a: &AttentionParams) -> AttentionAt {
        AttentionAt {
            query: self.linear(&a.query),
            key: self.linear(&a.key),
            value: self.linear(&a.value),
            output: self.linear(&a.output),
            norm: self.norm(&a.norm),
        }
    }

    fn gate(&mut self, g: &GateParams) -> GateAt {
        GateAt {
            input: self.linear(&g.input),
            hidden: self.linear(&g.hidden),
        }
    }
}

/// Where every layer of `params` goes, and the packed values.
#[allow(clippy::type_complexity)]
pub(crate) fn pack(
    params: &ModelParams,
) -> (
    Packer,
    impl FnOnce(GpuTensor, ModelConfig) -> GpuParams,
) {
    let mut p = Packer::default();
    let subgraph: Vec<(LinearAt, NormAt)> = params
        .encoder
        .subgraph
        .iter()
        .map(|s| (p.linear(&s.linear), p.norm(&s.norm)))
        .collect();
    let attention = p.attention(&params.encoder.attention);
    let state = p.mlp(&params.encoder.state);
    let target = p.mlp(&params.heads.target);
    let motion = p.mlp(&params.heads.motion);
    let score = p.mlp(&params.heads.score);
    let gru = params
        .joint
        .as_ref()
        .map(|j| [p.gate(&j.gru.update), p.gate(&j.gru.reset), p.gate(&j.gru.new)]);
    let joint: Vec<AttentionAt> = params
        .joint
        .iter()
        .flat_map(|j| j.layers.iter())
        .map(|a| p.attention(a))
        .collect();
    let pair = params.pair.as_ref().map(|m| p.mlp(m));
    let finish = move |buffer: GpuTensor, config: ModelConfig| GpuParams {
        buffer,
        config,
        subgraph,
        attention,
        state,
        target,
        motion,
        score,
        gru,
        joint,
        pair,
    };
    (p, finish)
}
