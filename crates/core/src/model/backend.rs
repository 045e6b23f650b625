//! The ops a backend implements so that [`crate::model::forward`] can run ProspectNet
//! on it: coarse enough for a GPU to fuse each into one or two kernels, fine enough
//! that the forward itself — the order of the stages, the joint layers, what crosses
//! between the agents — is written once.
//!
//! Every tensor has a leading batch dimension B (agents of B pairs; one agent per row).
//! Shapes come from the [`ModelConfig`] the parameters were prepared with:
//! P polylines × V vectors, T targets, M trajectories, N candidates, F = 80 future
//! steps, h the hidden width.
//!
//! The selections (top-M, duplicate rejection) are `async`: a backend that runs them on
//! the host must wait for a readback, which in a browser can only be awaited. Their
//! results stay backend tensors, so a backend that runs them as kernels never waits
//! mid-forward; [`Backend::read`] brings the final values home in one go.

use std::future::Future;

use crate::model::candidates::FrameMove;
use crate::model::config::ModelConfig;
use crate::model::params::ModelParams;

/// One agent of each of B pairs, as backend tensors ([`crate::model::input::AgentInput`]
/// stacked).
pub struct AgentTensors<T> {
    /// `[B, P, V, VECTOR_FEATURES]`.
    pub vectors: T,
    /// `[B, P, V]`, 1 for a real vector.
    pub vector_mask: T,
    /// `[B, P]`, 1 for a polyline with a vector.
    pub polyline_mask: T,
    /// `[B, T, 2]`, scaled.
    pub targets: T,
    /// `[B, T, ModelConfig::target_features]`.
    pub target_features: T,
    /// `[B, T]`.
    pub target_mask: T,
    /// `[B, STATE_FEATURES]`.
    pub state: T,
    /// `[B, 2]`, metres.
    pub constant_velocity_end: T,
}

/// The first subgraph layer reads the vectors; later ones the previous layer's output.
pub enum SubgraphInput<'a, T> {
    Vectors(&'a T),
    Previous(&'a SubgraphOutput<T>),
}

/// A subgraph layer's output.
pub struct SubgraphOutput<T> {
    /// `[B, P, V, h]`, zero where a vector is padding.
    pub vectors: T,
    /// `[B, P, h]`: the masked max-pool over each polyline's vectors (zero for a
    /// polyline without vectors).
    pub pool: T,
}

/// The best M targets of each agent, moved by their offsets.
pub struct TopM<T> {
    /// `[B, M, 2]`, scaled.
    pub endpoints: T,
    /// `[B, M]`: the log-probabilities of their targets.
    pub log_probs: T,
    /// `[B, M]`: the index of each one's target among the agent's targets (as f32), by
    /// which the score head finds its lane features and a candidate its link.
    pub targets: T,
    /// `[B, 2]`: the decision margins (score, distance) of the selection.
    pub margins: T,
}

/// Each agent's N candidates after duplicate rejection.
pub struct CandidateSet<T> {
    /// `[B, N, F, 2]`, metres, in the frame of the agent they are expressed in.
    pub trajectories: T,
    /// `[B, N]`.
    pub probs: T,
    /// `[B, N]`: the index of the target each one was drawn to, among the agent's
    /// targets (as f32; −1 where it is not known).
    pub targets: T,
    /// `[B, 2]`: the decision margins (score, distance) of the selection.
    pub margins: T,
}

/// The junction's rule between the two agents of each of B pairs
/// ([`crate::model::input::PairRule`] stacked, its link tables padded to the batch's
/// most links, at least one), which ψ reads with `ModelConfig::pair_rule`.
pub struct PairRuleTensors<T> {
    /// Per agent `[B, T]`: each target's link, an index into the pair's table; −1 for
    /// none.
    pub target_links: [T; 2],
    /// `[B, L_A, L_B, PAIR_RULE_FEATURES]`.
    pub flags: T,
    /// `[L_A, L_B]`.
    pub links: [usize; 2],
}

pub trait Backend {
    /// An `f32` array on the backend's device.
    type Tensor;
    /// The model's parameters on the device.
    type Params;
    type Error: std::error::Error + Send + Sync + 'static;

    /// A short name for logs and reports ("cpu", "gpu").
    fn name(&self) -> &'static str;

    /// Brings the parameters onto the device (once per model).
    fn prepare(&self, params: &ModelParams, config: &ModelConfig) -> Result<Self::Params, Self::Error>;

    /// The most pairs one forward may take (the forward splits larger batches).
    fn max_batch(&self, _config: &ModelConfig) -> usize {
        usize::MAX
    }

    /// `data` as a tensor of `shape`.
    fn upload(&self, data: &[f32], shape: &[usize]) -> Result<Self::Tensor, Self::Error>;

    /// The values of `tensors`, in one readback.
    fn read(&self, tensors: &[&Self::Tensor]) -> impl Future<Output = Result<Vec<Vec<f32>>, Self::Error>>;

    /// Subgraph layer `layer`: per vector `relu(LN(linear([x ; pool])))` (the first
    /// layer reads the vector features alone), padded vectors zeroed, then the masked
    /// max-pool over each polyline.
    fn subgraph_layer(
        &self,
        params: &Self::Params,
        layer: usize,
        input: SubgraphInput<'_, Self::Tensor>,
        vector_mask: &Self::Tensor,
    ) -> Result<SubgraphOutput<Self::Tensor>, Self::Error>;

    /// The global interaction graph: masked self-attention over the polylines
    /// `[B, P, h]`, `LN(x + W_o · attention)`, padded polylines zeroed → context.
    fn self_attention(
        &self,
        params: &Self::Params,
        polylines: &Self::Tensor,
        polyline_mask: &Self::Tensor,
    ) -> Result<Self::Tensor, Self::Error>;

    /// The agent embedding `[B, h]`: its own polyline's context row (row 0) plus the
    /// state MLP of its current state.
    fn agent_embedding(
        &self,
        params: &Self::Params,
        context: &Self::Tensor,
        state: &Self::Tensor,
    ) -> Result<Self::Tensor, Self::Error>;

    /// The target head over every real target: `MLP([agent ; features])` →
    /// (log-softmax over the real targets `[B, T]`, −∞ for padding; offsets `[B, T, 2]`).
    fn target_head(
        &self,
        params: &Self::Params,
        agent: &Self::Tensor,
        inputs: &AgentTensors<Self::Tensor>,
    ) -> Result<(Self::Tensor, Self::Tensor), Self::Error>;

    /// The M best targets (log-probability descending, index ascending), moved by their
    /// offsets.
    fn top_m(
        &self,
        log_probs: &Self::Tensor,
        offsets: &Self::Tensor,
        inputs: &AgentTensors<Self::Tensor>,
        m: usize,
    ) -> impl Future<Output = Result<TopM<Self::Tensor>, Self::Error>>;

    /// The motion head: per end point the coefficients of the sine basis
    /// ([`crate::model::motion`]) added to the uniform ramp to it → trajectories
    /// `[B, M, F, 2]`, scaled.
    fn motion_head(
        &self,
        params: &Self::Params,
        agent: &Self::Tensor,
        top: &TopM<Self::Tensor>,
    ) -> Result<Self::Tensor, Self::Error>;

    /// The score head: `MLP([agent ; trajectory ; end features ; target log-prob])`,
    /// with `score_lanes` `[… ; the target's lane features]` → logits `[B, M]`.
    fn score_head(
        &self,
        params: &Self::Params,
        agent: &Self::Tensor,
        trajectories: &Self::Tensor,
        top: &TopM<Self::Tensor>,
        inputs: &AgentTensors<Self::Tensor>,
    ) -> Result<Self::Tensor, Self::Error>;

    /// Duplicate rejection M → N ([`crate::model::candidates::select_candidates`]);
    /// `targets` `[B, M]` the target of each trajectory ([`TopM::targets`]), which the
    /// kept ones carry on.
    fn select_candidates(
        &self,
        trajectories: &Self::Tensor,
        score_logits: &Self::Tensor,
        targets: &Self::Tensor,
        config: &ModelConfig,
    ) -> impl Future<Output = Result<CandidateSet<Self::Tensor>, Self::Error>>;

    /// The candidates of each batch row moved by `moves[row]`.
    fn move_candidates(
        &self,
        candidates: &CandidateSet<Self::Tensor>,
        moves: &[FrameMove],
    ) -> Result<CandidateSet<Self::Tensor>, Self::Error>;

    /// The GRU over every `gru_stride`-th point of each candidate (scaled) → its last
    /// hidden state `[B, N, h]`.
    fn candidate_gru(
        &self,
        params: &Self::Params,
        candidates: &CandidateSet<Self::Tensor>,
    ) -> Result<Self::Tensor, Self::Error>;

    /// Joint layer `layer` (Algorithm 1): weighted attention from the agent to
    /// `[embedded candidates ; context rows]` — `candidates` is (GRU embeddings
    /// `[B, N, h]`, probabilities `[B, N]`), left out in the ablation — keys biased by
    /// the candidate probabilities and 1/H for the H real context rows;
    /// `LN(agent + W_o · attention)` → the agent `[B, h]`.
    fn weighted_attention(
        &self,
        params: &Self::Params,
        layer: usize,
        agent: &Self::Tensor,
        candidates: Option<(&Self::Tensor, &Self::Tensor)>,
        context: &Self::Tensor,
        polyline_mask: &Self::Tensor,
    ) -> Result<Self::Tensor, Self::Error>;

    /// ψ(s_A, ĥ_A, s_B, ĥ_B) over all N × N pairs of A's candidates and B's (both in
    /// A's frame), with both agents' embeddings after the joint layers (`agents`:
    /// `[B, h]` each) → logits `[B, N·N]`, pair (i, j) at i·N + j. With
    /// `ModelConfig::pair_rule` ψ also reads each pair's flags of `rule` (required
    /// then) at the links of its two candidates' targets
    /// ([`crate::model::input::pair_rule_flags`]).
    fn pair_scorer(
        &self,
        params: &Self::Params,
        a: &CandidateSet<Self::Tensor>,
        b_in_a: &CandidateSet<Self::Tensor>,
        agents: [&Self::Tensor; 2],
        rule: Option<&PairRuleTensors<Self::Tensor>>,
    ) -> Result<Self::Tensor, Self::Error>;
}
