//! One scenario → the model inputs of its two agents, each in its own frame and
//! normalised as the weights expect (docs/weights.md). Every backend (burn, the CPU
//! backend, the GPU kernels) packs these arrays and computes nothing else from the
//! scenario.

use crate::features::{self, VECTOR_FEATURES, vector};
use crate::geometry::{Frame, wrap_angle};
use crate::model::config::ModelConfig;
use crate::scenario::{CURRENT_STEP, FUTURE_STEPS, HISTORY_STEPS, STEP_HZ, Scenario, ScenarioError, Track};

/// Features of a candidate end point (a target, or a trajectory's end) at the target
/// and scoring heads: its position (scaled), its offset from the constant-velocity
/// endpoint (in [`TARGET_RELATIVE_UNIT_M`]), and the lengths of both with their
/// squares. A linear layer can then already peak at a distance ("about this far along
/// a lane"), which a function of the coordinates alone cannot.
pub const TARGET_FEATURES: usize = 8;
pub const TARGET_RELATIVE_UNIT_M: f32 = 10.0;

/// The agent's own state now (see [`agent_state`]).
pub const STATE_FEATURES: usize = 6;

/// Spacing of the fallback targets laid along the agent's heading (see [`AgentInput`]).
const FALLBACK_TARGET_SPACING_M: f32 = 2.0;

/// One agent's inputs in its own frame, ready for the layers.
///
/// Targets: the lane targets of `features::targets`; when the lanes give fewer than M,
/// the rest are laid along the agent's heading every 2 m from its position, so target
/// selection always has M real candidates (an agent off the map still moves). Real
/// targets and real vectors come first; padding is zero and masked.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentInput {
    pub track_id: i64,
    pub frame: Frame,
    /// `[P, V, VECTOR_FEATURES]`: start ÷ `coordinate_scale`, displacement (end − start)
    /// in metres, flags and time as they are.
    pub vectors: Vec<f32>,
    /// `[P, V]`.
    pub vector_mask: Vec<bool>,
    /// `[T, 2]`, ÷ `coordinate_scale`.
    pub targets: Vec<f32>,
    /// `[T, TARGET_FEATURES]` (see [`point_features`]).
    pub target_features: Vec<f32>,
    /// `[T]`.
    pub target_mask: Vec<bool>,
    /// Where constant velocity would put the agent at the last future step, metres.
    pub constant_velocity_end: [f32; 2],
    /// [`agent_state`].
    pub state: [f32; STATE_FEATURES],
    /// Ground truth, when the scenario has a future.
    pub truth: Option<Truth>,
}

/// An agent's future in its frame (training and evaluation).
#[derive(Debug, Clone, PartialEq)]
pub struct Truth {
    /// `[FUTURE_STEPS, 2]`, metres; zero where invalid.
    pub future: Vec<f32>,
    /// `[FUTURE_STEPS]`.
    pub valid: Vec<bool>,
    /// The last valid future position, metres.
    pub endpoint: [f32; 2],
    /// The target nearest to the endpoint (the target-classification label).
    pub label: usize,
}

/// Both agents of a scenario's interactive pair.
#[derive(Debug, Clone, PartialEq)]
pub struct PairInput {
    pub scenario_id: String,
    pub agents: [AgentInput; 2],
}

/// What can stop a scenario from becoming model inputs.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InputError {
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
}

impl PairInput {
    pub fn new(scenario: &Scenario, config: &ModelConfig) -> Result<PairInput, InputError> {
        let [a, b] = scenario.interactive_pair;
        Ok(PairInput {
            scenario_id: scenario.scenario_id.clone(),
            agents: [
                AgentInput::new(scenario, a, config)?,
                AgentInput::new(scenario, b, config)?,
            ],
        })
    }

    pub fn has_truth(&self) -> bool {
        self.agents.iter().all(|a| a.truth.is_some())
    }
}

impl AgentInput {
    pub fn new(scenario: &Scenario, agent: i64, config: &ModelConfig) -> Result<AgentInput, InputError> {
        let frame = features::agent_frame(scenario, agent)?;
        let track = scenario
            .track(agent)
            .ok_or(ScenarioError::PairTrackMissing { track_id: agent })?;
        let scale = config.coordinate_scale;
        let polylines = features::polylines(scenario, agent, &config.features)?;
        let mut vectors = polylines.features;
        for v in vectors.chunks_exact_mut(VECTOR_FEATURES) {
            let (dx, dy) = (v[vector::END_X] - v[vector::START_X], v[vector::END_Y] - v[vector::START_Y]);
            v[vector::START_X] /= scale;
            v[vector::START_Y] /= scale;
            v[vector::END_X] = dx;
            v[vector::END_Y] = dy;
        }

        let count = config.features.targets.count;
        let mut points = features::targets(scenario, agent, &config.features.targets)?;
        let mut k = 0;
        while points.len() < config.m.min(count) {
            points.push([k as f32 * FALLBACK_TARGET_SPACING_M, 0.0]);
            k += 1;
        }
        let mut targets = vec![0.0; count * 2];
        for (i, t) in points.iter().enumerate() {
            targets[2 * i] = t[0] / scale;
            targets[2 * i + 1] = t[1] / scale;
        }
        let mut target_mask = vec![false; count];
        target_mask[..points.len()].fill(true);

        let seconds = FUTURE_STEPS as f64 / STEP_HZ;
        let now = track.position(CURRENT_STEP);
        let end = frame.to_local([
            now[0] + f64::from(track.vx[CURRENT_STEP]) * seconds,
            now[1] + f64::from(track.vy[CURRENT_STEP]) * seconds,
        ]);
        let constant_velocity_end = [end[0] as f32, end[1] as f32];
        let mut target_features = point_features(&targets, constant_velocity_end, scale);
        for (f, &real) in target_features.chunks_exact_mut(TARGET_FEATURES).zip(&target_mask) {
            if !real {
                f.fill(0.0);
            }
        }
        let truth = if scenario.has_future { truth(track, &frame, &points) } else { None };
        Ok(AgentInput {
            track_id: agent,
            state: agent_state(track, &frame),
            frame,
            vectors,
            vector_mask: polylines.vector_mask,
            targets,
            target_features,
            target_mask,
            constant_velocity_end,
            truth,
        })
    }

    /// Number of real targets (they come first).
    pub fn target_count(&self) -> usize {
        self.target_mask.iter().take_while(|&&m| m).count()
    }
}

/// The agent's future, when it has a valid step (a replay near the end of a scene has
/// none: it is predicted, not trained on).
fn truth(track: &Track, frame: &Frame, targets: &[[f32; 2]]) -> Option<Truth> {
    let mut future = vec![0.0; FUTURE_STEPS * 2];
    let mut valid = vec![false; FUTURE_STEPS];
    let mut endpoint = None;
    for t in 0..FUTURE_STEPS {
        let step = HISTORY_STEPS + t;
        if track.is_valid_at(step) {
            let p = frame.to_local(track.position(step));
            let p = [p[0] as f32, p[1] as f32];
            future[2 * t..2 * t + 2].copy_from_slice(&p);
            valid[t] = true;
            endpoint = Some(p);
        }
    }
    let endpoint = endpoint?;
    Some(Truth {
        future,
        valid,
        endpoint,
        label: nearest(targets, endpoint),
    })
}

/// The agent's state now, in its frame, each feature near unit scale: velocity (x, y)
/// in 10 m/s, the change of speed over the last second in 10 m/s, the change of
/// heading over it in radians, length / 5 m, width / 2 m. The history vectors carry
/// the same information; this gives it to the heads directly.
pub fn agent_state(track: &Track, frame: &Frame) -> [f32; STATE_FEATURES] {
    let now = CURRENT_STEP;
    let o = frame.origin;
    let v = frame.to_local([o[0] + f64::from(track.vx[now]), o[1] + f64::from(track.vy[now])]);
    let earliest = (0..now).find(|&k| track.is_valid_at(k)).unwrap_or(now);
    let speed = |k: usize| track.vx[k].hypot(track.vy[k]);
    let (dv, dh) = if earliest < now {
        (
            speed(now) - speed(earliest),
            wrap_angle(f64::from(track.heading[now] - track.heading[earliest])) as f32,
        )
    } else {
        (0.0, 0.0)
    };
    [
        v[0] as f32 / 10.0,
        v[1] as f32 / 10.0,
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

/// The features of end points (targets, or the ends of trajectories) the target and
/// scoring heads read: `points` `[R, 2]` ÷ `scale`, the constant-velocity endpoint in
/// metres → `[R, TARGET_FEATURES]` (see [`TARGET_FEATURES`]).
pub fn point_features(points: &[f32], constant_velocity_end: [f32; 2], scale: f32) -> Vec<f32> {
    let mut out = Vec::with_capacity(points.len() / 2 * TARGET_FEATURES);
    for p in points.chunks_exact(2) {
        let rx = (p[0] * scale - constant_velocity_end[0]) / TARGET_RELATIVE_UNIT_M;
        let ry = (p[1] * scale - constant_velocity_end[1]) / TARGET_RELATIVE_UNIT_M;
        let r = (rx * rx + ry * ry).sqrt();
        let a = (p[0] * p[0] + p[1] * p[1]).sqrt();
        out.extend_from_slice(&[p[0], p[1], rx, ry, r, r * r, a, a * a]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{SyntheticConfig, junction_scenario};

    #[test]
    fn inputs_are_normalised_and_padding_is_zero() {
        let s = junction_scenario(3, &SyntheticConfig::default());
        let config = ModelConfig::default();
        let pair = PairInput::new(&s, &config).unwrap();
        let a = &pair.agents[0];
        assert!(pair.has_truth());
        let t = a.target_count();
        assert!(t >= config.m && t <= config.features.targets.count);
        assert!(a.target_mask[..t].iter().all(|&m| m) && a.target_mask[t..].iter().all(|&m| !m));
        assert!(a.targets[2 * t..].iter().all(|&x| x == 0.0));
        assert!(a.target_features[t * TARGET_FEATURES..].iter().all(|&x| x == 0.0));
        // The last history vector of the agent ends at the origin: start ≈ −displacement.
        let v = &a.vectors[(config.features.max_vectors - 1) * VECTOR_FEATURES..][..VECTOR_FEATURES];
        assert_eq!(v[vector::IS_AGENT], 1.0);
        let scale = config.coordinate_scale;
        assert!((v[0] * scale + v[2]).abs() < 1e-3 && (v[1] * scale + v[3]).abs() < 1e-3, "{v:?}");
    }

    #[test]
    fn point_features_by_hand() {
        // A point 3 m ahead and 4 m left (scale 10) with constant velocity ending at (3, 14).
        let f = point_features(&[0.3, 0.4], [3.0, 14.0], 10.0);
        let want = [0.3, 0.4, 0.0, -1.0, 1.0, 1.0, 0.5, 0.25];
        for (g, w) in f.iter().zip(want) {
            assert!((g - w).abs() < 1e-6, "{f:?}");
        }
    }
}
