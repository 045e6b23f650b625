//! One scenario → the model inputs of its two agents, as flat arrays in each agent's
//! frame (the features of `prospect_core::features`), and batches of them as tensors.

use burn::tensor::{Device, Int, Tensor, TensorData};
use prospect_core::features::{self, VECTOR_FEATURES};
use prospect_core::geometry::Frame;
use prospect_core::model::config::ModelConfig;
use prospect_core::scenario::{CURRENT_STEP, FUTURE_STEPS, HISTORY_STEPS, Scenario};

use crate::error::ModelError;

/// Features of a target at the target head: its position (scaled), its offset from
/// the constant-velocity endpoint (in TARGET_RELATIVE_UNIT_M), and the lengths of both
/// with their squares. A linear layer can then already peak at a distance ("about
/// this far along a lane"), which a function of the coordinates alone cannot: it
/// would favour the corners of the target box until its ReLUs learn a bump.
pub const TARGET_FEATURES: usize = 8;
pub const TARGET_RELATIVE_UNIT_M: f32 = 10.0;

/// Unit of a vector's displacement at the model input, metres.
pub const DISPLACEMENT_UNIT_M: f32 = 1.0;

/// Spacing of the fallback targets laid along the agent's heading (see [`AgentSample`]).
const FALLBACK_TARGET_SPACING_M: f32 = 2.0;

/// One agent's inputs in its own frame.
///
/// Targets: the lane targets of `features::targets`; when the lanes give fewer than M,
/// the rest are laid along the agent's heading every 2 m from its position, so target
/// selection always has M real candidates (an agent off the map still moves).
#[derive(Debug, Clone)]
pub struct AgentSample {
    pub track_id: i64,
    pub frame: Frame,
    /// `[P, V, VECTOR_FEATURES]`.
    pub vectors: Vec<f32>,
    /// `[P, V]`, 1 for a real vector.
    pub vector_mask: Vec<f32>,
    /// `[T, 2]`, metres; padding is zero.
    pub targets: Vec<f32>,
    /// `[T]`.
    pub target_mask: Vec<f32>,
    /// Where constant velocity would put the agent at the last future step, metres in
    /// its frame: targets are also given to the target head relative to it.
    pub constant_velocity_end: [f32; 2],
    /// The agent's own state now (see [`STATE_FEATURES`]).
    pub state: [f32; STATE_FEATURES],
    /// Ground truth, when the scenario has a future.
    pub truth: Option<Truth>,
}

#[derive(Debug, Clone)]
pub struct Truth {
    /// `[FUTURE_STEPS, 2]` in the agent frame, metres; zero where invalid.
    pub future: Vec<f32>,
    /// `[FUTURE_STEPS]`.
    pub valid: Vec<f32>,
    /// The last valid future position.
    pub endpoint: [f32; 2],
    /// The target nearest to the endpoint (the target-classification label).
    pub label: usize,
}

/// Both agents of a scenario's interactive pair.
#[derive(Debug, Clone)]
pub struct PairSample {
    pub scenario_id: String,
    pub agents: [AgentSample; 2],
}

impl PairSample {
    pub fn new(scenario: &Scenario, config: &ModelConfig) -> Result<PairSample, ModelError> {
        let [a, b] = scenario.interactive_pair;
        Ok(PairSample {
            scenario_id: scenario.scenario_id.clone(),
            agents: [
                AgentSample::new(scenario, a, config)?,
                AgentSample::new(scenario, b, config)?,
            ],
        })
    }

    pub fn has_truth(&self) -> bool {
        self.agents.iter().all(|a| a.truth.is_some())
    }
}

impl AgentSample {
    pub fn new(
        scenario: &Scenario,
        agent: i64,
        config: &ModelConfig,
    ) -> Result<AgentSample, ModelError> {
        let frame = features::agent_frame(scenario, agent)?;
        let polylines = features::polylines(scenario, agent, &config.features)?;
        let count = config.features.targets.count;
        let mut targets = features::targets(scenario, agent, &config.features.targets)?;
        let mut k = 0;
        while targets.len() < config.m.min(count) {
            targets.push([k as f32 * FALLBACK_TARGET_SPACING_M, 0.0]);
            k += 1;
        }
        let mut target_mask = vec![0.0; count];
        target_mask[..targets.len()].fill(1.0);
        let mut flat = vec![0.0; count * 2];
        for (i, t) in targets.iter().enumerate() {
            flat[2 * i..2 * i + 2].copy_from_slice(t);
        }
        let track = scenario
            .track(agent)
            .expect("agent_frame checked the track exists");
        let truth = scenario.has_future.then(|| {
            let mut future = vec![0.0; FUTURE_STEPS * 2];
            let mut valid = vec![0.0; FUTURE_STEPS];
            let mut endpoint = None;
            for t in 0..FUTURE_STEPS {
                let step = HISTORY_STEPS + t;
                if track.is_valid_at(step) {
                    let p = frame.to_local(track.position(step));
                    let p = [p[0] as f32, p[1] as f32];
                    future[2 * t..2 * t + 2].copy_from_slice(&p);
                    valid[t] = 1.0;
                    endpoint = Some(p);
                }
            }
            (future, valid, endpoint)
        });
        let truth = match truth {
            Some((future, valid, Some(endpoint))) => {
                let label = nearest(&targets, endpoint);
                Some(Truth {
                    future,
                    valid,
                    endpoint,
                    label,
                })
            }
            // A future without one valid step of this agent teaches nothing.
            Some((_, _, None)) => {
                return Err(ModelError::NoValidFuture {
                    scenario_id: scenario.scenario_id.clone(),
                    track_id: agent,
                });
            }
            None => None,
        };
        let seconds = FUTURE_STEPS as f64 / prospect_core::scenario::STEP_HZ;
        let now = track.position(CURRENT_STEP);
        let end = frame.to_local([
            now[0] + f64::from(track.vx[CURRENT_STEP]) * seconds,
            now[1] + f64::from(track.vy[CURRENT_STEP]) * seconds,
        ]);
        let state = agent_state(track, &frame);
        Ok(AgentSample {
            track_id: agent,
            state,
            frame,
            vectors: polylines.features,
            vector_mask: polylines
                .vector_mask
                .iter()
                .map(|&m| if m { 1.0 } else { 0.0 })
                .collect(),
            targets: flat,
            target_mask,
            constant_velocity_end: [end[0] as f32, end[1] as f32],
            truth,
        })
    }
}

/// The agent's state now, in its frame, each feature near unit scale: velocity (x, y)
/// in 10 m/s, the change of speed over the last second in 10 m/s, the change of
/// heading over it in radians, length / 5 m, width / 2 m. The history vectors carry
/// the same information; this gives it to the heads directly.
pub const STATE_FEATURES: usize = 6;

fn agent_state(track: &prospect_core::scenario::Track, frame: &Frame) -> [f32; STATE_FEATURES] {
    let now = CURRENT_STEP;
    let velocity = |k: usize| [f64::from(track.vx[k]), f64::from(track.vy[k])];
    let local = |v: [f64; 2]| {
        let o = frame.origin;
        let p = frame.to_local([o[0] + v[0], o[1] + v[1]]);
        [p[0] as f32, p[1] as f32]
    };
    let v = local(velocity(now));
    let earliest = (0..now).find(|&k| track.is_valid_at(k)).unwrap_or(now);
    let speed = |k: usize| (track.vx[k]).hypot(track.vy[k]);
    let dt = (now - earliest) as f32 / prospect_core::scenario::STEP_HZ as f32;
    let (dv, dh) = if dt > 0.0 {
        (
            speed(now) - speed(earliest),
            prospect_core::geometry::wrap_angle(f64::from(track.heading[now] - track.heading[earliest])) as f32,
        )
    } else {
        (0.0, 0.0)
    };
    [
        v[0] / 10.0,
        v[1] / 10.0,
        dv / 10.0,
        dh,
        track.length[now] / 5.0,
        track.width[now] / 2.0,
    ]
}

fn nearest(targets: &[[f32; 2]], p: [f32; 2]) -> usize {
    let d = |t: &[f32; 2]| (t[0] - p[0]).powi(2) + (t[1] - p[1]).powi(2);
    (0..targets.len())
        .min_by(|&i, &j| d(&targets[i]).total_cmp(&d(&targets[j])))
        .unwrap_or(0)
}

/// A batch of agents as tensors; coordinates divided by `coordinate_scale`.
#[derive(Debug, Clone)]
pub struct AgentBatch {
    /// `[B, P, V, F]`.
    pub vectors: Tensor<4>,
    /// `[B, P, V]`.
    pub vector_mask: Tensor<3>,
    /// `[B, T, 2]`, scaled.
    pub targets: Tensor<3>,
    /// `[B, T, TARGET_FEATURES]`: what the target head reads of a target.
    pub target_features: Tensor<3>,
    /// `[B, T]`.
    pub target_mask: Tensor<2>,
    /// `[B, STATE_FEATURES]`.
    pub state: Tensor<2>,
    /// `[B, 2]`, metres.
    pub constant_velocity_end: Tensor<2>,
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

impl AgentBatch {
    pub fn new(agents: &[&AgentSample], config: &ModelConfig, device: &Device) -> AgentBatch {
        let b = agents.len();
        let (p, v) = (config.features.max_polylines, config.features.max_vectors);
        let t = config.features.targets.count;
        let scale = config.coordinate_scale;
        let cat = |f: &dyn Fn(&AgentSample) -> &[f32]| -> Vec<f32> {
            agents.iter().flat_map(|a| f(a).iter().copied()).collect()
        };
        let floats = |data: Vec<f32>, shape: Vec<usize>| {
            TensorData::new(data, shape)
        };
        // A vector enters as its start (scaled) and its displacement in units of
        // DISPLACEMENT_UNIT_M: a 0.1 s history step is ~1 m, which the scale would
        // shrink to a few hundredths, out of the layers' reach. The flags stay.
        let mut vectors = cat(&|a| &a.vectors);
        for chunk in vectors.chunks_mut(VECTOR_FEATURES) {
            let (dx, dy) = (chunk[2] - chunk[0], chunk[3] - chunk[1]);
            chunk[0] /= scale;
            chunk[1] /= scale;
            chunk[2] = dx / DISPLACEMENT_UNIT_M;
            chunk[3] = dy / DISPLACEMENT_UNIT_M;
        }
        let targets: Vec<f32> = cat(&|a| &a.targets).iter().map(|x| x / scale).collect();
        let targets: Tensor<3> = Tensor::from_data(floats(targets, vec![b, t, 2]), device);
        let constant_velocity_end: Vec<f32> = agents.iter().flat_map(|a| a.constant_velocity_end).collect();
        let constant_velocity_end: Tensor<2> =
            Tensor::from_data(floats(constant_velocity_end, vec![b, 2]), device);
        let truth = agents.iter().all(|a| a.truth.is_some()).then(|| {
            let truths: Vec<&Truth> = agents.iter().map(|a| a.truth.as_ref().unwrap()).collect();
            let future: Vec<f32> = truths.iter().flat_map(|t| t.future.iter().copied()).collect();
            let valid: Vec<f32> = truths.iter().flat_map(|t| t.valid.iter().copied()).collect();
            let endpoint: Vec<f32> = truths
                .iter()
                .flat_map(|t| [t.endpoint[0] / scale, t.endpoint[1] / scale])
                .collect();
            let label: Vec<i64> = truths.iter().map(|t| t.label as i64).collect();
            TruthBatch {
                future: Tensor::from_data(floats(future, vec![b, FUTURE_STEPS, 2]), device),
                valid: Tensor::from_data(floats(valid, vec![b, FUTURE_STEPS]), device),
                endpoint: Tensor::from_data(floats(endpoint, vec![b, 2]), device),
                label: Tensor::from_data(TensorData::new(label, vec![b]), device),
            }
        });
        AgentBatch {
            vectors: Tensor::from_data(floats(vectors, vec![b, p, v, VECTOR_FEATURES]), device),
            vector_mask: Tensor::from_data(floats(cat(&|a| &a.vector_mask), vec![b, p, v]), device),
            target_features: point_features(targets.clone(), constant_velocity_end.clone(), scale),
            targets,
            constant_velocity_end,
            target_mask: Tensor::from_data(floats(cat(&|a| &a.target_mask), vec![b, t]), device),
            state: Tensor::from_data(floats(cat(&|a| &a.state), vec![b, STATE_FEATURES]), device),
            truth,
        }
    }
}

/// The features of candidate end points (targets, or the ends of trajectories) the
/// target and scoring heads read: `points [B, R, 2]` scaled, `constant_velocity_end
/// [B, 2]` metres → `[B, R, TARGET_FEATURES]` (see [`TARGET_FEATURES`]).
pub fn point_features(points: Tensor<3>, constant_velocity_end: Tensor<2>, scale: f32) -> Tensor<3> {
    let relative = (points.clone() * scale - constant_velocity_end.unsqueeze_dim::<3>(1)) / TARGET_RELATIVE_UNIT_M;
    let length = |v: Tensor<3>| v.square().sum_dim(2).sqrt(); // [B, R, 1]
    let (r, a) = (length(relative.clone()), length(points.clone()));
    Tensor::cat(vec![points, relative, r.clone(), r.square(), a.clone(), a.square()], 2)
}

/// Maps points of `from`'s frame into `to`'s frame (f64 through the world, then f32).
pub fn frame_to_frame(from: &Frame, to: &Frame, points: &[[f32; 2]]) -> Vec<[f32; 2]> {
    points
        .iter()
        .map(|p| {
            let q = to.to_local(from.to_world([f64::from(p[0]), f64::from(p[1])]));
            [q[0] as f32, q[1] as f32]
        })
        .collect()
}
