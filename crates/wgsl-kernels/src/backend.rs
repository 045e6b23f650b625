//! The GPU backend: core's [`Backend`] on WGSL kernels.
//!
//! One device, its pipelines compiled once ([`Kernels`]), the weights uploaded once
//! ([`GpuParams`]), every tensor from a pool ([`crate::tensor`]). Every op of a
//! forward is recorded into one command encoder — the selections (top-M, duplicate
//! rejection) are kernels too — and [`Backend::read`] submits it and reads everything
//! back in one mapping: one readback per forward (docs/gpu.md).

use std::future::{Future, ready};
use std::sync::{Arc, Mutex, MutexGuard};

use prospect_core::features::VECTOR_FEATURES;
use prospect_core::model::backend::{AgentTensors, Backend, CandidateSet, PairRuleTensors, SubgraphInput, SubgraphOutput, TopM};
use prospect_core::model::candidates::FrameMove;
use prospect_core::model::config::ModelConfig;
use prospect_core::model::input::STATE_FEATURES;
use prospect_core::model::params::{ModelParams, PAIR_SIDE};
use prospect_core::scenario::FUTURE_STEPS;

use crate::context::{GpuContext, GpuError};
use crate::ops::{Kernels, LinearOptions, NormOptions};
use crate::params::{GpuParams, pack};
use crate::tensor::{GpuTensor, Kind, PoolStats, PooledBuffer, SharedPool};

/// Largest hidden width the kernels hold in workgroup memory.
pub const MAX_HIDDEN: usize = 128;
/// Most trajectories per agent duplicate rejection takes (M).
pub const MAX_TRAJECTORIES: usize = 256;
/// Most targets per agent top-M takes (T).
pub const MAX_TARGETS: usize = 16384;
/// Most vectors per polyline a subgraph workgroup holds.
pub const MAX_VECTORS: usize = 16;

/// What is recorded and not yet submitted.
#[derive(Default)]
struct Recording {
    encoder: Option<wgpu::CommandEncoder>,
    /// Info blocks of the recorded dispatches: alive until their submit.
    uniforms: Vec<PooledBuffer>,
    dispatches: usize,
}

pub struct GpuBackend {
    ctx: Arc<GpuContext>,
    pub(crate) kernels: Kernels,
    pool: SharedPool,
    recording: Mutex<Recording>,
    /// Bound where a kernel's optional input is absent.
    pub(crate) dummy: GpuTensor,
}

impl GpuBackend {
    /// The backend on a device (its pipelines compiled once here).
    pub fn new(ctx: Arc<GpuContext>) -> Result<GpuBackend, GpuError> {
        ctx.check()?;
        let kernels = Kernels::new(&ctx);
        let pool = SharedPool::default();
        let dummy = GpuTensor {
            storage: Arc::new(pool.take(&ctx.device, 16, Kind::Storage)),
            len: 4,
            shape: vec![4],
        };
        ctx.queue.write_buffer(dummy.buffer(), 0, &[0u8; 16]);
        let backend = GpuBackend {
            ctx,
            kernels,
            pool,
            recording: Mutex::new(Recording::default()),
            dummy,
        };
        backend.ctx.check()?;
        Ok(backend)
    }

    /// A device of its own (natively: blocking).
    pub async fn create() -> Result<GpuBackend, GpuError> {
        GpuBackend::new(Arc::new(GpuContext::new().await?))
    }

    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }

    /// What the buffer pool has created so far.
    pub fn pool_stats(&self) -> PoolStats {
        self.pool.stats()
    }

    /// Dispatches recorded since the last readback.
    pub fn pending_dispatches(&self) -> usize {
        self.lock().dispatches
    }

    fn lock(&self) -> MutexGuard<'_, Recording> {
        self.recording.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// A tensor of `shape` from the pool; its contents are whatever a kernel writes.
    pub(crate) fn empty(&self, shape: &[usize]) -> Result<GpuTensor, GpuError> {
        let len: usize = shape.iter().product();
        let bytes = (len.max(1) * 4) as u64;
        if bytes > u64::from(self.ctx.limits.max_storage_buffer_binding_size) {
            return Err(GpuError::Shape {
                op: "allocate",
                message: format!(
                    "a tensor of shape {shape:?} needs {bytes} bytes, above the {} a storage binding may hold: use smaller batches",
                    self.ctx.limits.max_storage_buffer_binding_size
                ),
            });
        }
        Ok(GpuTensor {
            storage: Arc::new(self.pool.take(&self.ctx.device, bytes, Kind::Storage)),
            len,
            shape: shape.to_vec(),
        })
    }

    /// Records one dispatch of `kernel` with `info` as its uniform block and `buffers`
    /// at bindings 1, 2, …; `groups` workgroups in all, wrapped across the x and y
    /// dispatch dimensions (65,535 each).
    pub(crate) fn dispatch(&self, kernel: &crate::ops::Kernel, info: &[u32], buffers: &[&GpuTensor], groups: u64) -> Result<(), GpuError> {
        self.ctx.check()?;
        if groups == 0 {
            return Ok(());
        }
        let [x, y] = wrap(groups)?;
        self.dispatch_grid(kernel, info, buffers, [x, y, 1])
    }

    pub(crate) fn dispatch_grid(&self, kernel: &crate::ops::Kernel, info: &[u32], buffers: &[&GpuTensor], grid: [u32; 3]) -> Result<(), GpuError> {
        self.ctx.check()?;
        let device = &self.ctx.device;
        let mut words = info.to_vec();
        words.resize(info.len().div_ceil(4).max(1) * 4, 0);
        let uniform = self.pool.take(device, (words.len() * 4) as u64, Kind::Uniform);
        self.ctx.queue.write_buffer(uniform.buffer(), 0, bytemuck::cast_slice(&words));
        let mut entries = vec![wgpu::BindGroupEntry {
            binding: 0,
            resource: uniform.buffer().as_entire_binding(),
        }];
        for (i, t) in buffers.iter().enumerate() {
            entries.push(wgpu::BindGroupEntry {
                binding: i as u32 + 1,
                resource: t.buffer().as_entire_binding(),
            });
        }
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(kernel.name),
            layout: &kernel.layout,
            entries: &entries,
        });
        let mut rec = self.lock();
        let encoder = rec
            .encoder
            .get_or_insert_with(|| device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("forward") }));
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some(kernel.name),
                timestamp_writes: None,
            });
            pass.set_pipeline(&kernel.pipeline);
            pass.set_bind_group(0, &bind_group, &[]);
            pass.dispatch_workgroups(grid[0], grid[1], grid[2]);
        }
        rec.uniforms.push(uniform);
        rec.dispatches += 1;
        Ok(())
    }

    /// Submits what is recorded (if anything) and returns the pool's released buffers.
    pub fn submit(&self) {
        let mut rec = self.lock();
        if let Some(encoder) = rec.encoder.take() {
            self.ctx.queue.submit([encoder.finish()]);
        }
        rec.uniforms.clear();
        rec.dispatches = 0;
        drop(rec);
        self.pool.submitted();
    }

    /// Submits, then copies `tensors` into one staging buffer and maps it.
    pub async fn read_tensors(&self, tensors: &[&GpuTensor]) -> Result<Vec<Vec<f32>>, GpuError> {
        self.ctx.check()?;
        let device = &self.ctx.device;
        let total: u64 = tensors.iter().map(|t| (t.len * 4) as u64).sum();
        let staging = self.pool.take(device, total.max(4), Kind::Staging);
        {
            let mut rec = self.lock();
            let mut encoder = rec
                .encoder
                .take()
                .unwrap_or_else(|| device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("readback") }));
            let mut at = 0;
            for t in tensors {
                let bytes = (t.len * 4) as u64;
                if bytes > 0 {
                    encoder.copy_buffer_to_buffer(t.buffer(), 0, staging.buffer(), at, bytes);
                }
                at += bytes;
            }
            self.ctx.queue.submit([encoder.finish()]);
            rec.uniforms.clear();
            rec.dispatches = 0;
        }
        self.pool.submitted();
        let data = map_read(&self.ctx, &staging, total).await;
        self.ctx.check()?;
        let data = data?;
        let mut out = Vec::with_capacity(tensors.len());
        let mut at = 0;
        for t in tensors {
            out.push(data[at..at + t.len].to_vec());
            at += t.len;
        }
        Ok(out)
    }

    /// The model's parameters on this device.
    pub fn upload_params(&self, params: &ModelParams, config: &ModelConfig) -> Result<GpuParams, GpuError> {
        check_supported(config)?;
        let (packer, finish) = pack(params);
        let buffer = self.upload_tensor(&packer.data, &[packer.data.len()])?;
        Ok(finish(buffer, config.clone()))
    }

    /// `data` as a pooled tensor of `shape`.
    pub fn upload_tensor(&self, data: &[f32], shape: &[usize]) -> Result<GpuTensor, GpuError> {
        let expected: usize = shape.iter().product();
        if data.len() != expected {
            return Err(GpuError::Shape {
                op: "upload",
                message: format!("{} values for shape {shape:?}", data.len()),
            });
        }
        let t = self.empty(shape)?;
        if !data.is_empty() {
            self.ctx.queue.write_buffer(t.buffer(), 0, bytemuck::cast_slice(data));
        }
        Ok(t)
    }

    /// Pairs per forward that keep every tensor within one storage binding.
    pub fn max_batch_for(&self, config: &ModelConfig) -> usize {
        let f = &config.features;
        let h = config.hidden;
        let per_row = [
            f.max_polylines * f.max_vectors * h.max(VECTOR_FEATURES),
            f.targets.count * h.max(config.target_features()),
            config.m * config.score_row_width().max(h),
            config.n * config.n * (2 * PAIR_SIDE).max(h),
        ]
        .into_iter()
        .max()
        .unwrap_or(1)
            * 4;
        (self.ctx.limits.max_storage_buffer_binding_size as usize / per_row.max(1)).max(1)
    }
}

/// The backend's limits on a model's sizes.
fn check_supported(config: &ModelConfig) -> Result<(), GpuError> {
    let limits = [
        ("hidden", config.hidden, MAX_HIDDEN),
        ("m", config.m, MAX_TRAJECTORIES),
        ("features.targets.count", config.features.targets.count, MAX_TARGETS),
        ("features.max_vectors", config.features.max_vectors, MAX_VECTORS),
    ];
    for (field, got, max) in limits {
        if got > max {
            return Err(GpuError::Unsupported(format!("{field} = {got}, the kernels take at most {max}")));
        }
    }
    Ok(())
}

/// `groups` as an (x, y) grid within WebGPU's 65,535 per dimension.
pub(crate) fn wrap(groups: u64) -> Result<[u32; 2], GpuError> {
    const MAX: u64 = 65_535;
    let x = groups.min(MAX);
    let y = groups.div_ceil(x);
    if y > MAX {
        return Err(GpuError::Shape {
            op: "dispatch",
            message: format!("{groups} workgroups exceed one dispatch: use smaller batches"),
        });
    }
    Ok([x as u32, y as u32])
}

async fn map_read(ctx: &GpuContext, staging: &PooledBuffer, total: u64) -> Result<Vec<f32>, GpuError> {
    if total == 0 {
        return Ok(Vec::new());
    }
    let slice = staging.buffer().slice(0..total);
    let (sender, receiver) = futures_channel::oneshot::channel();
    slice.map_async(wgpu::MapMode::Read, move |result| {
        let _ = sender.send(result);
    });
    #[cfg(not(target_arch = "wasm32"))]
    ctx.device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| GpuError::Readback(e.to_string()))?;
    receiver
        .await
        .map_err(|_| GpuError::Readback("the device dropped the mapping request".into()))?
        .map_err(|e| GpuError::Readback(e.to_string()))?;
    let data = {
        let view = slice.get_mapped_range().map_err(|e| GpuError::Readback(e.to_string()))?;
        bytemuck::cast_slice::<u8, f32>(&view).to_vec()
    };
    staging.buffer().unmap();
    let _ = ctx;
    Ok(data)
}

fn expect(op: &'static str, what: &str, t: &GpuTensor, shape: &[usize]) -> Result<(), GpuError> {
    if t.shape == shape {
        Ok(())
    } else {
        Err(GpuError::Shape {
            op,
            message: format!("{what} has shape {:?}, expected {shape:?}", t.shape),
        })
    }
}

fn missing(op: &'static str, what: &str) -> GpuError {
    GpuError::Shape {
        op,
        message: format!("the model has no {what}"),
    }
}

impl Backend for GpuBackend {
    type Tensor = GpuTensor;
    type Params = GpuParams;
    type Error = GpuError;

    fn name(&self) -> &'static str {
        "gpu"
    }

    fn prepare(&self, params: &ModelParams, config: &ModelConfig) -> Result<GpuParams, GpuError> {
        self.upload_params(params, config)
    }

    fn max_batch(&self, config: &ModelConfig) -> usize {
        self.max_batch_for(config)
    }

    fn upload(&self, data: &[f32], shape: &[usize]) -> Result<GpuTensor, GpuError> {
        self.upload_tensor(data, shape)
    }

    fn read(&self, tensors: &[&GpuTensor]) -> impl Future<Output = Result<Vec<Vec<f32>>, GpuError>> {
        self.read_tensors(tensors)
    }

    fn subgraph_layer(
        &self,
        params: &GpuParams,
        layer: usize,
        input: SubgraphInput<'_, GpuTensor>,
        vector_mask: &GpuTensor,
    ) -> Result<SubgraphOutput<GpuTensor>, GpuError> {
        let c = &params.config;
        let (p, v, h) = (c.features.max_polylines, c.features.max_vectors, c.hidden);
        let b = vector_mask.batch();
        expect("subgraph_layer", "vector mask", vector_mask, &[b, p, v])?;
        let &(linear, norm) = params
            .subgraph
            .get(layer)
            .ok_or_else(|| missing("subgraph_layer", &format!("subgraph layer {layer}")))?;
        let (x, pool, first) = match input {
            SubgraphInput::Vectors(x) => {
                expect("subgraph_layer", "vectors", x, &[b, p, v, VECTOR_FEATURES])?;
                (x, &self.dummy, true)
            }
            SubgraphInput::Previous(prev) => {
                expect("subgraph_layer", "previous vectors", &prev.vectors, &[b, p, v, h])?;
                (&prev.vectors, &prev.pool, false)
            }
        };
        let out = SubgraphOutput {
            vectors: self.empty(&[b, p, v, h])?,
            pool: self.empty(&[b, p, h])?,
        };
        self.subgraph_kernel(params, x, pool, vector_mask, linear, norm, first, &out)?;
        Ok(out)
    }

    fn self_attention(&self, params: &GpuParams, polylines: &GpuTensor, polyline_mask: &GpuTensor) -> Result<GpuTensor, GpuError> {
        let c = &params.config;
        let (p, h) = (c.features.max_polylines, c.hidden);
        let b = polyline_mask.batch();
        expect("self_attention", "polylines", polylines, &[b, p, h])?;
        expect("self_attention", "polyline mask", polyline_mask, &[b, p])?;
        let a = &params.attention;
        let rows = b * p;
        let project = |l| self.linear(&params.buffer, polylines, l, &[rows, h], LinearOptions::default());
        let (q, k, v) = (project(a.query)?, project(a.key)?, project(a.value)?);
        let attended = self.attention(&q, &k, &v, None, polyline_mask, b, p, p)?;
        self.linear_norm(
            &params.buffer,
            &attended,
            a.output,
            a.norm,
            &[b, p, h],
            NormOptions {
                relu: false,
                add: Some((polylines, 1, h, 0)),
                mask: Some(polyline_mask),
                ..NormOptions::default()
            },
        )
    }

    fn agent_embedding(&self, params: &GpuParams, context: &GpuTensor, state: &GpuTensor) -> Result<GpuTensor, GpuError> {
        let c = &params.config;
        let (p, h) = (c.features.max_polylines, c.hidden);
        let b = state.batch();
        expect("agent_embedding", "state", state, &[b, STATE_FEATURES])?;
        expect("agent_embedding", "context", context, &[b, p, h])?;
        let mlp = &params.state;
        let hidden = self.linear_norm(&params.buffer, state, mlp.input, mlp.norm, &[b, h], NormOptions::default())?;
        // Plus the agent's own context row (row 0 of its polylines).
        self.linear(
            &params.buffer,
            &hidden,
            mlp.output,
            &[b, h],
            LinearOptions {
                add: Some((context, p * h, 0)),
                ..LinearOptions::default()
            },
        )
    }

    fn target_head(&self, params: &GpuParams, agent: &GpuTensor, inputs: &AgentTensors<GpuTensor>) -> Result<(GpuTensor, GpuTensor), GpuError> {
        let c = &params.config;
        let (t, h) = (c.features.targets.count, c.hidden);
        let b = agent.batch();
        expect("target_head", "agent", agent, &[b, h])?;
        expect("target_head", "target features", &inputs.target_features, &[b, t, c.target_features()])?;
        let head = self.split_mlp(&params.buffer, &params.target, agent, &inputs.target_features, t, c.target_features())?;
        self.target_outputs(&head, &inputs.target_mask, b, t)
    }

    fn top_m(
        &self,
        log_probs: &GpuTensor,
        offsets: &GpuTensor,
        inputs: &AgentTensors<GpuTensor>,
        m: usize,
    ) -> impl Future<Output = Result<TopM<GpuTensor>, GpuError>> {
        ready(self.top_m_kernel(log_probs, offsets, inputs, m))
    }

    fn motion_head(&self, params: &GpuParams, agent: &GpuTensor, top: &TopM<GpuTensor>) -> Result<GpuTensor, GpuError> {
        let b = agent.batch();
        let m = top.log_probs.shape.get(1).copied().unwrap_or(0);
        expect("motion_head", "endpoints", &top.endpoints, &[b, m, 2])?;
        let coefficients = self.split_mlp(&params.buffer, &params.motion, agent, &top.endpoints, m, 2)?;
        self.motion(&top.endpoints, &coefficients, params.config.motion_basis, params.config.motion_relative, b, m)
    }

    fn score_head(
        &self,
        params: &GpuParams,
        agent: &GpuTensor,
        trajectories: &GpuTensor,
        top: &TopM<GpuTensor>,
        inputs: &AgentTensors<GpuTensor>,
    ) -> Result<GpuTensor, GpuError> {
        let b = agent.batch();
        let m = top.log_probs.shape.get(1).copied().unwrap_or(0);
        expect("score_head", "trajectories", trajectories, &[b, m, FUTURE_STEPS, 2])?;
        let rows = self.score_rows(params, trajectories, top, inputs, b, m)?;
        let width = params.config.score_row_width();
        let logits = self.split_mlp(&params.buffer, &params.score, agent, &rows, m, width)?;
        Ok(GpuTensor {
            shape: vec![b, m],
            ..logits
        })
    }

    fn select_candidates(
        &self,
        trajectories: &GpuTensor,
        score_logits: &GpuTensor,
        targets: &GpuTensor,
        config: &ModelConfig,
    ) -> impl Future<Output = Result<CandidateSet<GpuTensor>, GpuError>> {
        ready(self.select_candidates_kernel(trajectories, score_logits, targets, config))
    }

    fn move_candidates(&self, candidates: &CandidateSet<GpuTensor>, moves: &[FrameMove]) -> Result<CandidateSet<GpuTensor>, GpuError> {
        let b = candidates.probs.batch();
        if moves.len() != b {
            return Err(GpuError::Shape {
                op: "move_candidates",
                message: format!("{} moves for {b} batch rows", moves.len()),
            });
        }
        let relative: Vec<f32> = moves.iter().flat_map(|m| m.relative()).collect();
        let relative = self.upload_tensor(&relative, &[b, 4])?;
        Ok(CandidateSet {
            trajectories: self.move_points(&candidates.trajectories, &relative)?,
            probs: candidates.probs.clone(),
            targets: candidates.targets.clone(),
            margins: candidates.margins.clone(),
        })
    }

    fn candidate_gru(&self, params: &GpuParams, candidates: &CandidateSet<GpuTensor>) -> Result<GpuTensor, GpuError> {
        let gates = params.gru.ok_or_else(|| missing("candidate_gru", "joint block (a marginal-stage file)"))?;
        self.gru(params, &candidates.trajectories, gates)
    }

    fn weighted_attention(
        &self,
        params: &GpuParams,
        layer: usize,
        agent: &GpuTensor,
        candidates: Option<(&GpuTensor, &GpuTensor)>,
        context: &GpuTensor,
        polyline_mask: &GpuTensor,
    ) -> Result<GpuTensor, GpuError> {
        let c = &params.config;
        let (p, h) = (c.features.max_polylines, c.hidden);
        let b = agent.batch();
        let a = *params
            .joint
            .get(layer)
            .ok_or_else(|| missing("weighted_attention", &format!("joint layer {layer}")))?;
        expect("weighted_attention", "agent", agent, &[b, h])?;
        expect("weighted_attention", "context", context, &[b, p, h])?;
        let n = candidates.map_or(0, |(e, _)| e.shape.get(1).copied().unwrap_or(0));
        let rows = n + p;
        let q = self.linear(&params.buffer, agent, a.query, &[b, h], LinearOptions::default())?;
        // K and V over [candidates ; context rows], each product writing its part.
        let project = |l| -> Result<GpuTensor, GpuError> {
            let out = self.empty(&[b, rows, h])?;
            if let Some((embedded, _)) = candidates {
                self.linear_into(&params.buffer, embedded, l, &out, n, rows, 0, LinearOptions::default())?;
            }
            self.linear_into(&params.buffer, context, l, &out, p, rows, n, LinearOptions::default())?;
            Ok(out)
        };
        let (k, v) = (project(a.key)?, project(a.value)?);
        let (bias, mask) = self.joint_keys(candidates.map(|(_, probs)| probs), polyline_mask, b, n, p)?;
        let attended = self.attention(&q, &k, &v, Some(&bias), &mask, b, 1, rows)?;
        self.linear_norm(
            &params.buffer,
            &attended,
            a.output,
            a.norm,
            &[b, h],
            NormOptions {
                relu: false,
                add: Some((agent, 1, h, 0)),
                ..NormOptions::default()
            },
        )
    }

    fn pair_scorer(
        &self,
        params: &GpuParams,
        a: &CandidateSet<GpuTensor>,
        b_in_a: &CandidateSet<GpuTensor>,
        agents: [&GpuTensor; 2],
        rule: Option<&PairRuleTensors<GpuTensor>>,
    ) -> Result<GpuTensor, GpuError> {
        self.pair_scores(params, a, b_in_a, agents, rule)
    }
}
