//! The CPU backend: [`Backend`] over host `Vec<f32>`s, single-threaded, no
//! dependencies (it builds for `wasm32-unknown-unknown`).
//!
//! It skips what is padding: only real vectors, polylines and targets reach a layer.
//! Layers whose input is `[agent ; row]` (the heads, the later subgraph layers with
//! `[vector ; pool]`, ψ with `[A's candidate ; B's]`) split their first weight matrix
//! by rows, so the shared part is computed once instead of once per row. Both change
//! only the order of float additions, not what is computed.

use std::future::{Future, ready};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::cpu::ops::{self, GruGate, ShapeError, check, layer_norm, matmul_acc};
use crate::features::VECTOR_FEATURES;
use crate::model::backend::{AgentTensors, Backend, CandidateSet, PairRuleTensors, SubgraphInput, SubgraphOutput, TopM};
use crate::model::candidates::{FrameMove, select_candidates_kept};
use crate::model::config::ModelConfig;
use crate::model::input::{END_FEATURES, PAIR_RULE_FEATURES, STATE_FEATURES, pair_rule_flags, point_features};
use crate::model::motion;
use crate::model::params::{AttentionParams, GateParams, LinearParams, MlpParams, ModelParams, PAIR_SIDE};
use crate::model::selection::top_k;
use crate::scenario::FUTURE_STEPS;

/// A host tensor: row-major data and its shape.
#[derive(Debug, Clone, PartialEq)]
pub struct CpuTensor {
    pub data: Vec<f32>,
    pub shape: Vec<usize>,
}

impl CpuTensor {
    pub fn new(data: Vec<f32>, shape: &[usize]) -> CpuTensor {
        CpuTensor {
            data,
            shape: shape.to_vec(),
        }
    }

    fn zeros(shape: &[usize]) -> CpuTensor {
        CpuTensor::new(vec![0.0; shape.iter().product()], shape)
    }

    /// Batch rows.
    pub fn batch(&self) -> usize {
        self.shape.first().copied().unwrap_or(0)
    }

    /// Values per batch row.
    fn stride(&self) -> usize {
        self.shape.iter().skip(1).product()
    }

    /// Batch row `b`.
    pub fn row(&self, b: usize) -> &[f32] {
        let s = self.stride();
        &self.data[b * s..(b + 1) * s]
    }

    fn row_mut(&mut self, b: usize) -> &mut [f32] {
        let s = self.stride();
        &mut self.data[b * s..(b + 1) * s]
    }

    fn check_shape(&self, op: &'static str, what: &'static str, shape: &[usize]) -> Result<(), CpuError> {
        if self.shape == shape && self.data.len() == shape.iter().product::<usize>() {
            Ok(())
        } else {
            Err(CpuError::Shape {
                op,
                what,
                found: self.shape.clone(),
                expected: shape.to_vec(),
            })
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CpuError {
    #[error("{op}: {what} has shape {found:?}, expected {expected:?}")]
    Shape {
        op: &'static str,
        what: &'static str,
        found: Vec<usize>,
        expected: Vec<usize>,
    },
    #[error(transparent)]
    Op(#[from] ShapeError),
    #[error("{op}: the model has no {what}")]
    Missing { op: &'static str, what: String },
}

/// The model on the CPU: its parameters and the config they were built for.
#[derive(Debug, Clone)]
pub struct CpuParams {
    pub params: ModelParams,
    pub config: ModelConfig,
}

/// The CPU backend. It counts the FLOPs of the matrix products it runs (2 per
/// multiply-add), so benchmarks can report what a forward actually executes.
#[derive(Debug, Default)]
pub struct CpuBackend {
    flops: AtomicU64,
}

impl CpuBackend {
    pub fn new() -> CpuBackend {
        CpuBackend::default()
    }

    /// FLOPs of the matrix products run so far.
    pub fn flops(&self) -> u64 {
        self.flops.load(Ordering::Relaxed)
    }

    /// `y += x · W`, counted.
    fn matmul(&self, x: &[f32], in_dim: usize, w: &[f32], out_dim: usize, y: &mut [f32]) {
        let rows = if in_dim == 0 { 0 } else { x.len() / in_dim };
        self.flops
            .fetch_add(2 * (rows * in_dim * out_dim) as u64, Ordering::Relaxed);
        matmul_acc(x, in_dim, w, out_dim, y);
    }

    /// `x · W + b` for the rows of `x`.
    fn affine(&self, x: &[f32], l: &LinearParams) -> Vec<f32> {
        let rows = if l.in_dim == 0 { 0 } else { x.len() / l.in_dim };
        let mut y = repeat(&l.bias, rows);
        self.matmul(x, l.in_dim, &l.weight, l.out_dim, &mut y);
        y
    }

    /// An MLP whose input is `[shared ; row]`: the shared part (rows `..split` of the
    /// first weight matrix) is computed once, then added to every row's part.
    fn split_mlp(&self, mlp: &MlpParams, shared: &[f32], rows: &[f32], width: usize) -> Vec<f32> {
        let (split, h) = (shared.len(), mlp.input.out_dim);
        let count = if width == 0 { 0 } else { rows.len() / width };
        let mut base = mlp.input.bias.clone();
        self.matmul(shared, split, &mlp.input.weight[..split * h], h, &mut base);
        let mut pre = repeat(&base, count);
        self.matmul(rows, width, &mlp.input.weight[split * h..], h, &mut pre);
        layer_norm(&mut pre, &mlp.norm.gamma, &mlp.norm.beta, true);
        self.affine(&pre, &mlp.output)
    }

    fn mlp(&self, mlp: &MlpParams, x: &[f32]) -> Vec<f32> {
        let mut pre = self.affine(x, &mlp.input);
        layer_norm(&mut pre, &mlp.norm.gamma, &mlp.norm.beta, true);
        self.affine(&pre, &mlp.output)
    }

    /// ψ in its naive form: the `[N², 2·(1 + 2F + h)]` input materialised and the MLP
    /// run over it. The split form ([`Backend::pair_scorer`]) is tested against this.
    pub fn pair_scorer_naive(
        &self,
        params: &CpuParams,
        a: &CandidateSet<CpuTensor>,
        b_in_a: &CandidateSet<CpuTensor>,
        agents: [&CpuTensor; 2],
        rule: Option<&PairRuleTensors<CpuTensor>>,
    ) -> Result<CpuTensor, CpuError> {
        let setup = pair_setup(params, a, b_in_a, agents, rule)?;
        let PairSetup { mlp, n, batch, side, .. } = setup;
        let mut out = CpuTensor::zeros(&[batch, n * n]);
        for b in 0..batch {
            let (sa, sb) = setup.sides(b);
            let flags = setup.rule_flags(b);
            let mut x = Vec::with_capacity(n * n * params.config.pair_input_width());
            for i in 0..n {
                for j in 0..n {
                    x.extend_from_slice(&sa[i * side..(i + 1) * side]);
                    x.extend_from_slice(&sb[j * side..(j + 1) * side]);
                    if let Some(f) = &flags {
                        let at = (i * n + j) * PAIR_RULE_FEATURES;
                        x.extend_from_slice(&f[at..at + PAIR_RULE_FEATURES]);
                    }
                }
            }
            out.row_mut(b).copy_from_slice(&self.mlp(mlp, &x));
        }
        Ok(out)
    }

    fn attention_rows(&self, a: &AttentionParams, x: &[f32]) -> (Vec<f32>, Vec<f32>) {
        (self.affine(x, &a.key), self.affine(x, &a.value))
    }
}

/// `values` repeated `times` times.
fn repeat(values: &[f32], times: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(values.len() * times);
    for _ in 0..times {
        out.extend_from_slice(values);
    }
    out
}

fn real(mask: &[f32]) -> impl Iterator<Item = usize> + '_ {
    mask.iter().enumerate().filter(|(_, m)| **m > 0.5).map(|(i, _)| i)
}

fn gate(g: &GateParams) -> GruGate<'_> {
    GruGate {
        input: (&g.input.weight, &g.input.bias),
        hidden: (&g.hidden.weight, &g.hidden.bias),
    }
}

/// What both forms of ψ start from: its MLP, N, the batch, the width of one side, and
/// the candidates and embeddings the sides are built from.
struct PairSetup<'a> {
    params: &'a CpuParams,
    mlp: &'a MlpParams,
    n: usize,
    batch: usize,
    side: usize,
    sets: [&'a CandidateSet<CpuTensor>; 2],
    agents: [&'a CpuTensor; 2],
    /// With `pair_rule`, the pairs' rule tables.
    rule: Option<&'a PairRuleTensors<CpuTensor>>,
}

impl PairSetup<'_> {
    /// A's and B's sides `[N, side]` for pair `b` of the batch.
    fn sides(&self, b: usize) -> (Vec<f32>, Vec<f32>) {
        (
            pair_sides(self.params, self.sets[0], self.agents[0], b, self.n),
            pair_sides(self.params, self.sets[1], self.agents[1], b, self.n),
        )
    }

    /// With `pair_rule`, the rule's flags `[N, N, PAIR_RULE_FEATURES]` of pair `b`.
    fn rule_flags(&self, b: usize) -> Option<Vec<f32>> {
        self.rule.map(|r| {
            pair_rule_flags(
                [self.sets[0].targets.row(b), self.sets[1].targets.row(b)],
                [r.target_links[0].row(b), r.target_links[1].row(b)],
                r.flags.row(b),
                r.links,
            )
        })
    }
}

fn pair_setup<'a>(
    params: &'a CpuParams,
    a: &'a CandidateSet<CpuTensor>,
    b_in_a: &'a CandidateSet<CpuTensor>,
    agents: [&'a CpuTensor; 2],
    rule: Option<&'a PairRuleTensors<CpuTensor>>,
) -> Result<PairSetup<'a>, CpuError> {
    let mlp = params.params.pair.as_ref().ok_or(CpuError::Missing {
        op: "pair_scorer",
        what: "pair scorer (a marginal-stage file)".into(),
    })?;
    let (n, batch) = (params.config.n, a.probs.batch());
    for (what, t) in [("A's candidates", &a.trajectories), ("B's candidates", &b_in_a.trajectories)] {
        t.check_shape("pair_scorer", what, &[batch, n, FUTURE_STEPS, 2])?;
    }
    b_in_a.probs.check_shape("pair_scorer", "B's probabilities", &[batch, n])?;
    for (what, t) in [("A's embedding", agents[0]), ("B's embedding", agents[1])] {
        t.check_shape("pair_scorer", what, &[batch, params.config.hidden])?;
    }
    let rule = if params.config.pair_rule {
        let r = rule.ok_or(CpuError::Missing {
            op: "pair_scorer",
            what: "junction's rule between the pairs' ways (the config's pair_rule)".into(),
        })?;
        for (what, t) in [("A's candidate targets", &a.targets), ("B's candidate targets", &b_in_a.targets)] {
            t.check_shape("pair_scorer", what, &[batch, n])?;
        }
        let count = params.config.features.targets.count;
        for (what, t) in [("A's target links", &r.target_links[0]), ("B's target links", &r.target_links[1])] {
            t.check_shape("pair_scorer", what, &[batch, count])?;
        }
        r.flags.check_shape("pair_scorer", "rule flags", &[batch, r.links[0], r.links[1], PAIR_RULE_FEATURES])?;
        Some(r)
    } else {
        None
    };
    Ok(PairSetup {
        params,
        mlp,
        n,
        batch,
        side: PAIR_SIDE + params.config.hidden,
        sets: [a, b_in_a],
        agents,
        rule,
    })
}

/// One agent's side of ψ's input for every candidate: `[N, 1 + 2F + h]`
/// (probability, trajectory ÷ scale, the agent's embedding).
fn pair_sides(params: &CpuParams, c: &CandidateSet<CpuTensor>, agent: &CpuTensor, b: usize, n: usize) -> Vec<f32> {
    let scale = params.config.coordinate_scale;
    let (traj, probs) = (c.trajectories.row(b), c.probs.row(b));
    let mut out = Vec::with_capacity(n * (PAIR_SIDE + params.config.hidden));
    for i in 0..n {
        out.push(probs[i]);
        out.extend(traj[i * 2 * FUTURE_STEPS..(i + 1) * 2 * FUTURE_STEPS].iter().map(|v| v / scale));
        out.extend_from_slice(agent.row(b));
    }
    out
}

impl Backend for CpuBackend {
    type Tensor = CpuTensor;
    type Params = CpuParams;
    type Error = CpuError;

    fn name(&self) -> &'static str {
        "cpu"
    }

    fn prepare(&self, params: &ModelParams, config: &ModelConfig) -> Result<CpuParams, CpuError> {
        Ok(CpuParams {
            params: params.clone(),
            config: config.clone(),
        })
    }

    fn upload(&self, data: &[f32], shape: &[usize]) -> Result<CpuTensor, CpuError> {
        check("upload", "data", data.len(), shape.iter().product())?;
        Ok(CpuTensor::new(data.to_vec(), shape))
    }

    fn read(&self, tensors: &[&CpuTensor]) -> impl Future<Output = Result<Vec<Vec<f32>>, CpuError>> {
        ready(Ok(tensors.iter().map(|t| t.data.clone()).collect()))
    }

    fn subgraph_layer(
        &self,
        params: &CpuParams,
        layer: usize,
        input: SubgraphInput<'_, CpuTensor>,
        vector_mask: &CpuTensor,
    ) -> Result<SubgraphOutput<CpuTensor>, CpuError> {
        let c = &params.config;
        let (p_max, v_max, h) = (c.features.max_polylines, c.features.max_vectors, c.hidden);
        let batch = vector_mask.batch();
        vector_mask.check_shape("subgraph_layer", "vector mask", &[batch, p_max, v_max])?;
        let sub = params.params.encoder.subgraph.get(layer).ok_or(CpuError::Missing {
            op: "subgraph_layer",
            what: format!("subgraph layer {layer}"),
        })?;
        let mut vectors = CpuTensor::zeros(&[batch, p_max, v_max, h]);
        let mut pool = CpuTensor::zeros(&[batch, p_max, h]);
        for b in 0..batch {
            let mask = vector_mask.row(b);
            // Every real vector of this agent: (polyline, vector).
            let rows: Vec<(usize, usize)> = real(mask).map(|i| (i / v_max, i % v_max)).collect();
            let mut pre = match &input {
                SubgraphInput::Vectors(x) => {
                    x.check_shape("subgraph_layer", "vectors", &[batch, p_max, v_max, VECTOR_FEATURES])?;
                    let x = x.row(b);
                    let mut gathered = Vec::with_capacity(rows.len() * VECTOR_FEATURES);
                    for &(p, v) in &rows {
                        let at = (p * v_max + v) * VECTOR_FEATURES;
                        gathered.extend_from_slice(&x[at..at + VECTOR_FEATURES]);
                    }
                    self.affine(&gathered, &sub.linear)
                }
                SubgraphInput::Previous(prev) => {
                    prev.vectors.check_shape("subgraph_layer", "previous vectors", &[batch, p_max, v_max, h])?;
                    let (x, pooled) = (prev.vectors.row(b), prev.pool.row(b));
                    // [x ; pool]·W = x·W_top + (pool·W_bottom + b): the pool part once per polyline.
                    let mut per_polyline = vec![0.0; p_max * h];
                    for p in 0..p_max {
                        if mask[p * v_max..(p + 1) * v_max].iter().any(|&m| m > 0.5) {
                            let out = &mut per_polyline[p * h..(p + 1) * h];
                            out.copy_from_slice(&sub.linear.bias);
                            self.matmul(&pooled[p * h..(p + 1) * h], h, &sub.linear.weight[h * h..], h, out);
                        }
                    }
                    let mut gathered = Vec::with_capacity(rows.len() * h);
                    let mut pre = Vec::with_capacity(rows.len() * h);
                    for &(p, v) in &rows {
                        let at = (p * v_max + v) * h;
                        gathered.extend_from_slice(&x[at..at + h]);
                        pre.extend_from_slice(&per_polyline[p * h..(p + 1) * h]);
                    }
                    self.matmul(&gathered, h, &sub.linear.weight[..h * h], h, &mut pre);
                    pre
                }
            };
            layer_norm(&mut pre, &sub.norm.gamma, &sub.norm.beta, true);
            let (out, pooled) = (vectors.row_mut(b), pool.row_mut(b));
            for (&(p, v), y) in rows.iter().zip(pre.chunks_exact(h)) {
                out[(p * v_max + v) * h..(p * v_max + v + 1) * h].copy_from_slice(y);
                // Values after the ReLU are ≥ 0, so the pool of a real polyline starts at 0.
                for (m, &value) in pooled[p * h..(p + 1) * h].iter_mut().zip(y) {
                    *m = m.max(value);
                }
            }
        }
        Ok(SubgraphOutput { vectors, pool })
    }

    fn self_attention(&self, params: &CpuParams, polylines: &CpuTensor, polyline_mask: &CpuTensor) -> Result<CpuTensor, CpuError> {
        let c = &params.config;
        let (p_max, h) = (c.features.max_polylines, c.hidden);
        let batch = polyline_mask.batch();
        polylines.check_shape("self_attention", "polylines", &[batch, p_max, h])?;
        polyline_mask.check_shape("self_attention", "polyline mask", &[batch, p_max])?;
        let a = &params.params.encoder.attention;
        let mut context = CpuTensor::zeros(&[batch, p_max, h]);
        let scale = 1.0 / (h as f32).sqrt();
        for b in 0..batch {
            let rows: Vec<usize> = real(polyline_mask.row(b)).collect();
            let nodes = polylines.row(b);
            let mut x = Vec::with_capacity(rows.len() * h);
            for &p in &rows {
                x.extend_from_slice(&nodes[p * h..(p + 1) * h]);
            }
            let q = self.affine(&x, &a.query);
            let (k, v) = self.attention_rows(a, &x);
            let count = rows.len();
            let mut attended = vec![0.0; count * h];
            for i in 0..count {
                let qi = &q[i * h..(i + 1) * h];
                let logits: Vec<f32> = (0..count)
                    .map(|j| qi.iter().zip(&k[j * h..(j + 1) * h]).map(|(a, b)| a * b).sum::<f32>() * scale)
                    .collect();
                let weights = ops::softmax(&logits);
                let out = &mut attended[i * h..(i + 1) * h];
                for (j, w) in weights.iter().enumerate() {
                    for (o, &vv) in out.iter_mut().zip(&v[j * h..(j + 1) * h]) {
                        *o += w * vv;
                    }
                }
            }
            self.flops.fetch_add(4 * (count * count * h) as u64, Ordering::Relaxed);
            let mut y = self.affine(&attended, &a.output);
            for (yv, xv) in y.iter_mut().zip(&x) {
                *yv += xv;
            }
            layer_norm(&mut y, &a.norm.gamma, &a.norm.beta, false);
            let out = context.row_mut(b);
            for (&p, row) in rows.iter().zip(y.chunks_exact(h)) {
                out[p * h..(p + 1) * h].copy_from_slice(row);
            }
        }
        Ok(context)
    }

    fn agent_embedding(&self, params: &CpuParams, context: &CpuTensor, state: &CpuTensor) -> Result<CpuTensor, CpuError> {
        let h = params.config.hidden;
        let batch = state.batch();
        state.check_shape("agent_embedding", "state", &[batch, STATE_FEATURES])?;
        context.check_shape("agent_embedding", "context", &[batch, params.config.features.max_polylines, h])?;
        let mut agent = self.mlp(&params.params.encoder.state, &state.data);
        for b in 0..batch {
            for (a, c) in agent[b * h..(b + 1) * h].iter_mut().zip(&context.row(b)[..h]) {
                *a += c;
            }
        }
        Ok(CpuTensor::new(agent, &[batch, h]))
    }

    fn target_head(&self, params: &CpuParams, agent: &CpuTensor, inputs: &AgentTensors<CpuTensor>) -> Result<(CpuTensor, CpuTensor), CpuError> {
        let (h, t, width) = (params.config.hidden, params.config.features.targets.count, params.config.target_features());
        let batch = agent.batch();
        agent.check_shape("target_head", "agent", &[batch, h])?;
        inputs.target_features.check_shape("target_head", "target features", &[batch, t, width])?;
        inputs.target_mask.check_shape("target_head", "target mask", &[batch, t])?;
        let mut log_probs = CpuTensor::zeros(&[batch, t]);
        let mut offsets = CpuTensor::zeros(&[batch, t, 2]);
        for b in 0..batch {
            let mask = inputs.target_mask.row(b);
            let rows: Vec<usize> = real(mask).collect();
            let features = inputs.target_features.row(b);
            let mut x = Vec::with_capacity(rows.len() * width);
            for &i in &rows {
                x.extend_from_slice(&features[i * width..(i + 1) * width]);
            }
            let out = self.split_mlp(&params.params.heads.target, agent.row(b), &x, width);
            let mut logits = vec![0.0; t];
            let offs = offsets.row_mut(b);
            for (&i, o) in rows.iter().zip(out.chunks_exact(3)) {
                logits[i] = o[0];
                offs[2 * i] = o[1];
                offs[2 * i + 1] = o[2];
            }
            let real_mask: Vec<bool> = mask.iter().map(|&m| m > 0.5).collect();
            log_probs.row_mut(b).copy_from_slice(&ops::masked_log_softmax(&logits, &real_mask));
        }
        Ok((log_probs, offsets))
    }

    fn top_m(
        &self,
        log_probs: &CpuTensor,
        offsets: &CpuTensor,
        inputs: &AgentTensors<CpuTensor>,
        m: usize,
    ) -> impl Future<Output = Result<TopM<CpuTensor>, CpuError>> {
        ready((|| {
            let batch = log_probs.batch();
            let t = log_probs.stride();
            offsets.check_shape("top_m", "offsets", &[batch, t, 2])?;
            inputs.targets.check_shape("top_m", "targets", &[batch, t, 2])?;
            let mut endpoints = CpuTensor::zeros(&[batch, m, 2]);
            let mut top_log_probs = CpuTensor::zeros(&[batch, m]);
            let mut top_targets = CpuTensor::zeros(&[batch, m]);
            let mut margins = CpuTensor::zeros(&[batch, 2]);
            for b in 0..batch {
                let lp = log_probs.row(b);
                let top = top_k(lp, m);
                let (targets, offs) = (inputs.targets.row(b), offsets.row(b));
                let (e, l) = (endpoints.row_mut(b), &mut top_log_probs.data[b * m..(b + 1) * m]);
                let chosen = &mut top_targets.data[b * m..(b + 1) * m];
                for (k, &i) in top.kept.iter().enumerate() {
                    e[2 * k] = targets[2 * i] + offs[2 * i];
                    e[2 * k + 1] = targets[2 * i + 1] + offs[2 * i + 1];
                    l[k] = lp[i];
                    chosen[k] = i as f32;
                }
                margins.row_mut(b).copy_from_slice(&[top.margins.score, top.margins.distance]);
            }
            Ok(TopM {
                endpoints,
                log_probs: top_log_probs,
                targets: top_targets,
                margins,
            })
        })())
    }

    fn motion_head(&self, params: &CpuParams, agent: &CpuTensor, top: &TopM<CpuTensor>) -> Result<CpuTensor, CpuError> {
        let batch = agent.batch();
        let m = top.log_probs.stride();
        top.endpoints.check_shape("motion_head", "endpoints", &[batch, m, 2])?;
        let functions = params.config.motion_basis;
        let basis = motion::basis(functions);
        let mut trajectories = CpuTensor::zeros(&[batch, m, FUTURE_STEPS, 2]);
        for b in 0..batch {
            let ends = top.endpoints.row(b);
            let coefficients = self.split_mlp(&params.params.heads.motion, agent.row(b), ends, 2);
            let out = trajectories.row_mut(b);
            for k in 0..m {
                let c = &coefficients[k * 2 * functions..(k + 1) * 2 * functions];
                let t = &mut out[k * 2 * FUTURE_STEPS..(k + 1) * 2 * FUTURE_STEPS];
                let end = [ends[2 * k], ends[2 * k + 1]];
                motion::decode(end, c, &basis, motion::amplitude(end, params.config.motion_relative), t);
            }
        }
        Ok(trajectories)
    }

    fn score_head(
        &self,
        params: &CpuParams,
        agent: &CpuTensor,
        trajectories: &CpuTensor,
        top: &TopM<CpuTensor>,
        inputs: &AgentTensors<CpuTensor>,
    ) -> Result<CpuTensor, CpuError> {
        let batch = agent.batch();
        let m = top.log_probs.stride();
        trajectories.check_shape("score_head", "trajectories", &[batch, m, FUTURE_STEPS, 2])?;
        let (width, lane_width) = (params.config.score_row_width(), params.config.lane_features());
        let features_width = END_FEATURES + lane_width;
        let t = inputs.target_mask.stride();
        if params.config.score_lanes {
            top.targets.check_shape("score_head", "targets", &[batch, m])?;
            inputs.target_features.check_shape("score_head", "target features", &[batch, t, features_width])?;
        }
        let mut logits = CpuTensor::zeros(&[batch, m]);
        for b in 0..batch {
            let traj = trajectories.row(b);
            let ends: Vec<f32> = (0..m)
                .flat_map(|k| {
                    let at = (k * FUTURE_STEPS + FUTURE_STEPS - 1) * 2;
                    [traj[at], traj[at + 1]]
                })
                .collect();
            let cv = inputs.constant_velocity_end.row(b);
            let end_features = point_features(&ends, [cv[0], cv[1]], params.config.coordinate_scale);
            let mut rows = Vec::with_capacity(m * width);
            for k in 0..m {
                rows.extend_from_slice(&traj[k * 2 * FUTURE_STEPS..(k + 1) * 2 * FUTURE_STEPS]);
                rows.extend_from_slice(&end_features[k * END_FEATURES..(k + 1) * END_FEATURES]);
                rows.push(top.log_probs.row(b)[k]);
                if params.config.score_lanes {
                    // A target's lane features are all of its features after its END_FEATURES.
                    let i = top.targets.row(b)[k] as usize;
                    let features = inputs.target_features.row(b);
                    let lane = features.get(i * features_width + END_FEATURES..(i + 1) * features_width).ok_or(CpuError::Shape {
                        op: "score_head",
                        what: "a trajectory's target index",
                        found: vec![i],
                        expected: vec![t],
                    })?;
                    rows.extend_from_slice(lane);
                }
            }
            let out = self.split_mlp(&params.params.heads.score, agent.row(b), &rows, width);
            logits.row_mut(b).copy_from_slice(&out);
        }
        Ok(logits)
    }

    fn select_candidates(
        &self,
        trajectories: &CpuTensor,
        score_logits: &CpuTensor,
        targets: &CpuTensor,
        config: &ModelConfig,
    ) -> impl Future<Output = Result<CandidateSet<CpuTensor>, CpuError>> {
        ready((|| {
            let (batch, n) = (score_logits.batch(), config.n);
            let m = score_logits.stride();
            trajectories.check_shape("select_candidates", "trajectories", &[batch, m, FUTURE_STEPS, 2])?;
            targets.check_shape("select_candidates", "targets", &[batch, m])?;
            let mut set = CandidateSet {
                trajectories: CpuTensor::zeros(&[batch, n, FUTURE_STEPS, 2]),
                probs: CpuTensor::zeros(&[batch, n]),
                targets: CpuTensor::zeros(&[batch, n]),
                margins: CpuTensor::zeros(&[batch, 2]),
            };
            for b in 0..batch {
                let (candidates, kept, margins) = select_candidates_kept(trajectories.row(b), score_logits.row(b), config);
                let flat: Vec<f32> = candidates.trajectories.iter().flatten().flatten().copied().collect();
                check("select_candidates", "candidates", flat.len(), n * FUTURE_STEPS * 2)?;
                set.trajectories.row_mut(b).copy_from_slice(&flat);
                set.probs.row_mut(b).copy_from_slice(&candidates.probs);
                let top = targets.row(b);
                for (out, &k) in set.targets.row_mut(b).iter_mut().zip(&kept) {
                    *out = top[k];
                }
                set.margins.row_mut(b).copy_from_slice(&[margins.score, margins.distance]);
            }
            Ok(set)
        })())
    }

    fn move_candidates(&self, candidates: &CandidateSet<CpuTensor>, moves: &[FrameMove]) -> Result<CandidateSet<CpuTensor>, CpuError> {
        let batch = candidates.probs.batch();
        check("move_candidates", "moves", moves.len(), batch)?;
        let mut trajectories = candidates.trajectories.clone();
        for (b, m) in moves.iter().enumerate() {
            for p in trajectories.row_mut(b).chunks_exact_mut(2) {
                let q = m.apply([p[0], p[1]]);
                p.copy_from_slice(&q);
            }
        }
        Ok(CandidateSet {
            trajectories,
            probs: candidates.probs.clone(),
            targets: candidates.targets.clone(),
            margins: candidates.margins.clone(),
        })
    }

    fn candidate_gru(&self, params: &CpuParams, candidates: &CandidateSet<CpuTensor>) -> Result<CpuTensor, CpuError> {
        let c = &params.config;
        let joint = params.params.joint.as_ref().ok_or(CpuError::Missing {
            op: "candidate_gru",
            what: "joint block (a marginal-stage file)".into(),
        })?;
        let (batch, n, h, stride) = (candidates.probs.batch(), c.n, c.hidden, c.gru_stride);
        candidates.trajectories.check_shape("candidate_gru", "candidates", &[batch, n, FUTURE_STEPS, 2])?;
        let rows = batch * n;
        let traj = &candidates.trajectories.data;
        let mut state = vec![0.0; rows * h];
        let g = &joint.gru;
        for k in 0..c.gru_steps() {
            let t = (k + 1) * stride - 1;
            let x: Vec<f32> = (0..rows)
                .flat_map(|r| {
                    let at = (r * FUTURE_STEPS + t) * 2;
                    [traj[at] / c.coordinate_scale, traj[at + 1] / c.coordinate_scale]
                })
                .collect();
            self.flops
                .fetch_add(2 * 3 * (rows * (2 * h + h * h)) as u64, Ordering::Relaxed);
            ops::gru_step(&x, 2, &mut state, h, [gate(&g.update), gate(&g.reset), gate(&g.new)]);
        }
        Ok(CpuTensor::new(state, &[batch, n, h]))
    }

    fn weighted_attention(
        &self,
        params: &CpuParams,
        layer: usize,
        agent: &CpuTensor,
        candidates: Option<(&CpuTensor, &CpuTensor)>,
        context: &CpuTensor,
        polyline_mask: &CpuTensor,
    ) -> Result<CpuTensor, CpuError> {
        let c = &params.config;
        let (batch, h, n, p_max) = (agent.batch(), c.hidden, c.n, c.features.max_polylines);
        let a = params
            .params
            .joint
            .as_ref()
            .and_then(|j| j.layers.get(layer))
            .ok_or(CpuError::Missing {
                op: "weighted_attention",
                what: format!("joint layer {layer}"),
            })?;
        agent.check_shape("weighted_attention", "agent", &[batch, h])?;
        context.check_shape("weighted_attention", "context", &[batch, p_max, h])?;
        if let Some((embedded, probs)) = candidates {
            embedded.check_shape("weighted_attention", "embedded candidates", &[batch, n, h])?;
            probs.check_shape("weighted_attention", "candidate probabilities", &[batch, n])?;
        }
        let mut out = vec![0.0; batch * h];
        for b in 0..batch {
            let x = agent.row(b);
            let q = self.affine(x, &a.query);
            let context_rows: Vec<usize> = real(polyline_mask.row(b)).collect();
            let mut rows = Vec::new();
            let mut bias = Vec::new();
            if let Some((embedded, probs)) = candidates {
                rows.extend_from_slice(embedded.row(b));
                bias.extend_from_slice(probs.row(b));
            }
            let ctx = context.row(b);
            let per_row = 1.0 / (context_rows.len().max(1) as f32);
            for &p in &context_rows {
                rows.extend_from_slice(&ctx[p * h..(p + 1) * h]);
                bias.push(per_row);
            }
            let (k, v) = self.attention_rows(a, &rows);
            let attended = ops::weighted_attention(&q, &k, &v, &bias, &vec![true; bias.len()], h)?;
            let mut y = self.affine(&attended, &a.output);
            for (yv, xv) in y.iter_mut().zip(x) {
                *yv += xv;
            }
            layer_norm(&mut y, &a.norm.gamma, &a.norm.beta, false);
            out[b * h..(b + 1) * h].copy_from_slice(&y);
        }
        Ok(CpuTensor::new(out, &[batch, h]))
    }

    fn pair_scorer(
        &self,
        params: &CpuParams,
        a: &CandidateSet<CpuTensor>,
        b_in_a: &CandidateSet<CpuTensor>,
        agents: [&CpuTensor; 2],
        rule: Option<&PairRuleTensors<CpuTensor>>,
    ) -> Result<CpuTensor, CpuError> {
        let setup = pair_setup(params, a, b_in_a, agents, rule)?;
        let PairSetup { mlp, n, batch, side, .. } = setup;
        let h = mlp.input.out_dim;
        let w = &mlp.input.weight;
        // With `pair_rule`, the rows of the rule's flags follow both sides' rows.
        let rule_rows = &w[2 * side * h..];
        let mut out = CpuTensor::zeros(&[batch, n * n]);
        for b in 0..batch {
            // ψ's first layer split by rows: U_i for A's candidate i, V_j (+ bias) for B's j.
            let (sa, sb) = setup.sides(b);
            let mut u = vec![0.0; n * h];
            self.matmul(&sa, side, &w[..side * h], h, &mut u);
            let mut v = repeat(&mlp.input.bias, n);
            self.matmul(&sb, side, &w[side * h..2 * side * h], h, &mut v);
            let flags = setup.rule_flags(b);
            let mut pre = Vec::with_capacity(n * n * h);
            for i in 0..n {
                for j in 0..n {
                    let at = pre.len();
                    pre.extend(u[i * h..(i + 1) * h].iter().zip(&v[j * h..(j + 1) * h]).map(|(x, y)| x + y));
                    if let Some(f) = &flags {
                        let f = &f[(i * n + j) * PAIR_RULE_FEATURES..(i * n + j + 1) * PAIR_RULE_FEATURES];
                        matmul_acc(f, PAIR_RULE_FEATURES, rule_rows, h, &mut pre[at..at + h]);
                    }
                }
            }
            layer_norm(&mut pre, &mlp.norm.gamma, &mlp.norm.beta, true);
            out.row_mut(b).copy_from_slice(&self.affine(&pre, &mlp.output));
        }
        Ok(out)
    }
}
