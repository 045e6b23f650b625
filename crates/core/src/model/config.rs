//! Every size of a ProspectNet model in one struct, serialized with its weights (the
//! safetensors metadata), so a weights file carries the shapes it was trained with.

use crate::features::{FeatureConfig, VECTOR_FEATURES};
use crate::model::input::{END_FEATURES, LANE_FEATURES, PAIR_RULE_FEATURES, RIGHT_OF_WAY_FEATURES};
use crate::model::params::PAIR_SIDE;
use crate::model::selection::{Confidence, SelectionConfig};
use crate::scenario::FUTURE_STEPS;

/// Version of the weights contract (tensor names, layouts, metadata keys) in
/// docs/weights.md. A file of another version is refused.
pub const WEIGHTS_FORMAT_VERSION: u32 = 3;

/// What a weights file holds: the marginal stage only, or the whole joint model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    Marginal,
    Joint,
}

impl Stage {
    pub fn name(self) -> &'static str {
        match self {
            Stage::Marginal => "marginal",
            Stage::Joint => "joint",
        }
    }
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    pub stage: Stage,
    /// Polyline caps, lane and object radii, target sampling.
    pub features: FeatureConfig,
    /// Width of every hidden layer and embedding.
    pub hidden: usize,
    /// Layers of the polyline subgraph (each: linear, layer norm, ReLU, masked max-pool).
    pub subgraph_layers: usize,
    /// Targets kept after target prediction (TNT's M): one trajectory each.
    pub m: usize,
    /// Candidates per agent after duplicate rejection (N).
    pub n: usize,
    /// Sine functions of the motion head's residual (`model::motion`): a trajectory is
    /// the ramp to its end point plus a sum of this many, so it cannot zig-zag faster
    /// than the highest one (8 → 0.5 Hz over 8 s).
    pub motion_basis: usize,
    /// true: the sine terms are relative to the distance to the end point,
    /// `x(t) = e · τ + |e| Σ_k c_k sin(k π τ)` with |e| in the layers' coordinates
    /// (metres / `coordinate_scale`; `model::motion::amplitude`), so an agent that
    /// barely moves cannot curl a loop around its start; false (the shipped weights;
    /// files without the field): absolute, `x(t) = e · τ + Σ_k c_k sin(k π τ)`.
    #[serde(default)]
    pub motion_relative: bool,
    /// true: the score head also reads the [`LANE_FEATURES`] of each trajectory's target
    /// (its lane's direction and whether the agent can reach it), which only the target
    /// head reads otherwise; false (the shipped weights; files without the field): it
    /// reads the trajectory, its end and the target's log-probability alone.
    #[serde(default)]
    pub score_lanes: bool,
    /// true: a target's lane features end with the time the way to it takes at the
    /// speed limits of the lanes it drives (`model::input::route_time`), which the
    /// target head reads, and with `score_lanes` the score head: how far an agent gets
    /// through a junction follows the limits of the lanes it drives, which the
    /// geometry alone does not tell. false (the shipped weights; files without the
    /// field): direction and reachability alone.
    #[serde(default)]
    pub route_time: bool,
    /// true: a target's lane features end with the junction's rule between the way to
    /// it and the other agent of the pair (`model::input::right_of_way`: whether its
    /// link gives way to a lane the other can reach, and whether one of those gives way
    /// to it), which the target head reads, and with `score_lanes` the score head: who
    /// of a pair goes first is the junction's pairwise rule (docs/training.md, "Who goes
    /// first through a turn"). false (the shipped weights; files without the field):
    /// not read.
    #[serde(default)]
    pub right_of_way: bool,
    /// true: ψ also reads, per candidate pair (i, j), the junction's rule between the
    /// links of the ways to their targets (`model::input::PairRule`: whether i's link
    /// gives way to j's, and whether j's gives way to i's), in rows of its first layer
    /// of their own: who of a pair goes first is a relation between the two ways, which
    /// neither agent's features alone can carry (docs/training.md, "The right of way
    /// between two candidates"). false (the shipped weights; files without the field):
    /// not read.
    #[serde(default)]
    pub pair_rule: bool,
    /// Duplicate rejection of the M trajectories down to N.
    pub duplicate: DuplicateConfig,
    /// Temperature of the trajectory-scoring target softmax(−D/α), metres.
    pub score_alpha: f32,
    /// Stacked joint layers (Q). Candidates are re-predicted after each.
    pub joint_layers: usize,
    /// The GRU sees every `gru_stride`-th future point of a candidate (5 → 2 Hz, 16 points).
    pub gru_stride: usize,
    /// false: the other agent's candidates are left out of K/V (the ablation of Table 1;
    /// the context rows and the pair scoring stay).
    pub attend_other_candidates: bool,
    /// Temperature α of the pair target D = softmax(−l∞/(2α)), metres.
    pub pair_alpha: f32,
    /// Nats taken off the pair target's logit of every candidate pair whose boxes
    /// overlap (`pairs::pair_target`; training only). 0 (the shipped weights; files
    /// without the field): the paper's D, which is separable.
    #[serde(default)]
    pub pair_overlap_penalty: f32,
    /// true: the pair logits are ψ plus the marginal product's log p_A,i + log p_B,j
    /// (`pairs::product_prior`), so ψ learns the correction to the product (files
    /// without the field: false, ψ alone).
    #[serde(default)]
    pub pair_prior: bool,
    /// Final selection of K pairs.
    pub selection: SelectionConfig,
    /// Coordinates are divided by this before they enter a layer, metres.
    pub coordinate_scale: f32,
}

impl Default for ModelConfig {
    fn default() -> Self {
        ModelConfig {
            stage: Stage::Joint,
            features: FeatureConfig::default(),
            hidden: 64,
            subgraph_layers: 3,
            m: 50,
            n: 16,
            motion_basis: 8,
            motion_relative: false,
            score_lanes: false,
            route_time: false,
            right_of_way: false,
            pair_rule: false,
            duplicate: DuplicateConfig {
                threshold_m: 2.0,
                decay: 0.5,
            },
            score_alpha: 2.0,
            joint_layers: 1,
            gru_stride: 5,
            attend_other_candidates: true,
            pair_alpha: 0.5,
            pair_overlap_penalty: 0.0,
            pair_prior: true,
            selection: SelectionConfig::default(),
            coordinate_scale: 50.0,
        }
    }
}

/// The separation rule of duplicate rejection (M trajectories → N); how many are kept
/// is `ModelConfig::n`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DuplicateConfig {
    /// Initial separation threshold, metres.
    pub threshold_m: f32,
    /// The threshold is multiplied by this after a pass that kept fewer than N.
    pub decay: f32,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("model config: {field} must be at least {min}, got {got}")]
    TooSmall {
        field: &'static str,
        min: usize,
        got: usize,
    },
    #[error("model config: {field} must be at most {max}, got {got}")]
    TooLarge {
        field: &'static str,
        max: usize,
        got: usize,
    },
    #[error("model config: {field} must be within {min} … {max}, got {got}")]
    OutOfRange {
        field: &'static str,
        min: f64,
        max: f64,
        got: f64,
    },
    #[error("model config: n ({n}) must not exceed m ({m}) nor the target count ({targets})")]
    Candidates { n: usize, m: usize, targets: usize },
    #[error("model config: gru_stride {stride} must divide the {steps} future steps")]
    Stride { stride: usize, steps: usize },
    #[error("model config: {field} must be finite and positive, got {got}")]
    NotPositive { field: &'static str, got: f32 },
}

/// Multiply-adds counted as 2 FLOPs; only the matrix products (the rest is a few %).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FlopCount {
    pub encoder: u64,
    pub marginal_heads: u64,
    pub joint_block: u64,
    pub pair_scoring: u64,
}

impl FlopCount {
    pub fn total(&self) -> u64 {
        self.encoder + self.marginal_heads + self.joint_block + self.pair_scoring
    }
}

impl ModelConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        let at_least = |field, min, got| {
            if got < min {
                Err(ConfigError::TooSmall { field, min, got })
            } else {
                Ok(())
            }
        };
        at_least("hidden", 1, self.hidden)?;
        at_least("subgraph_layers", 1, self.subgraph_layers)?;
        at_least("features.max_polylines", 1, self.features.max_polylines)?;
        at_least("features.max_vectors", 1, self.features.max_vectors)?;
        at_least("n", 1, self.n)?;
        at_least("motion_basis", 1, self.motion_basis)?;
        at_least("selection.k", 1, self.selection.k)?;
        // Bounds well above any sensible model, so a config read from a file can never
        // ask for an allocation or a loop beyond reason.
        for (field, max, got) in [
            ("hidden", 4096, self.hidden),
            ("subgraph_layers", 64, self.subgraph_layers),
            ("features.max_polylines", 4096, self.features.max_polylines),
            ("features.max_vectors", 1024, self.features.max_vectors),
            ("features.targets.count", 100_000, self.features.targets.count),
            ("m", 10_000, self.m),
            ("n", 1024, self.n),
            ("joint_layers", 64, self.joint_layers),
            ("motion_basis", FUTURE_STEPS, self.motion_basis),
            ("selection.k", 1024, self.selection.k),
        ] {
            if got > max {
                return Err(ConfigError::TooLarge { field, max, got });
            }
        }
        for (field, got) in [
            ("features.lane_spacing_m", self.features.lane_spacing_m),
            ("features.lane_radius_m", self.features.lane_radius_m),
            ("features.object_radius_m", self.features.object_radius_m),
            ("features.targets.lane_radius_m", self.features.targets.lane_radius_m),
            ("features.targets.min_spacing_m", self.features.targets.min_spacing_m),
        ] {
            // Resampling at a spacing below 1 cm would make every lane millions of points.
            if !(got.is_finite() && (0.01..=10_000.0).contains(&got)) {
                return Err(ConfigError::OutOfRange { field, min: 0.01, max: 10_000.0, got });
            }
        }
        if self.stage == Stage::Joint {
            at_least("joint_layers", 1, self.joint_layers)?;
        }
        if self.n > self.m || self.m > self.features.targets.count {
            return Err(ConfigError::Candidates {
                n: self.n,
                m: self.m,
                targets: self.features.targets.count,
            });
        }
        if self.gru_stride == 0 || FUTURE_STEPS % self.gru_stride != 0 {
            return Err(ConfigError::Stride {
                stride: self.gru_stride,
                steps: FUTURE_STEPS,
            });
        }
        for (field, got) in [
            ("score_alpha", self.score_alpha),
            ("pair_alpha", self.pair_alpha),
            ("coordinate_scale", self.coordinate_scale),
            ("duplicate.threshold_m", self.duplicate.threshold_m),
            ("selection.threshold_m", self.selection.threshold_m),
        ] {
            if !(got.is_finite() && got > 0.0) {
                return Err(ConfigError::NotPositive { field, got });
            }
        }
        // Beyond 100 nats a colliding pair's weight is below f32's smallest number.
        let penalty = self.pair_overlap_penalty;
        if !(penalty.is_finite() && (0.0..=100.0).contains(&penalty)) {
            return Err(ConfigError::OutOfRange {
                field: "pair_overlap_penalty",
                min: 0.0,
                max: 100.0,
                got: f64::from(penalty),
            });
        }
        // An overlap deeper than 100 m is none: the rule would demote nothing.
        if let Some(got) = self.selection.avoid_overlap_m
            && !(got.is_finite() && (0.0..=100.0).contains(&got))
        {
            return Err(ConfigError::OutOfRange {
                field: "selection.avoid_overlap_m",
                min: 0.0,
                max: 100.0,
                got: f64::from(got),
            });
        }
        Ok(())
    }

    /// Duplicate rejection as a selection of N.
    pub fn duplicate_selection(&self) -> SelectionConfig {
        SelectionConfig {
            k: self.n,
            threshold_m: self.duplicate.threshold_m,
            decay: self.duplicate.decay,
            avoid_overlap_m: None,
            confidence: Confidence::Probability,
            respect_right_of_way: false,
        }
    }

    /// Points per candidate the GRU sees.
    pub fn gru_steps(&self) -> usize {
        FUTURE_STEPS / self.gru_stride
    }

    /// Features of a target's lane: its direction and reachability ([`LANE_FEATURES`]),
    /// then with `route_time` the time of the way to it, with `right_of_way` the
    /// junction's rule ([`RIGHT_OF_WAY_FEATURES`]).
    pub fn lane_features(&self) -> usize {
        LANE_FEATURES + usize::from(self.route_time) + if self.right_of_way { RIGHT_OF_WAY_FEATURES } else { 0 }
    }

    /// Features of a target at the target head: its [`END_FEATURES`], then its lane's
    /// [`ModelConfig::lane_features`].
    pub fn target_features(&self) -> usize {
        END_FEATURES + self.lane_features()
    }

    /// Width of a score-head row after the agent: the trajectory, its end's
    /// [`END_FEATURES`], its target's log-probability, then with `score_lanes` the
    /// target's [`ModelConfig::lane_features`].
    pub fn score_row_width(&self) -> usize {
        2 * FUTURE_STEPS + END_FEATURES + 1 + if self.score_lanes { self.lane_features() } else { 0 }
    }

    /// Width of ψ's input: each agent's side (probability, trajectory, embedding), then
    /// with `pair_rule` the pair's [`PAIR_RULE_FEATURES`].
    pub fn pair_input_width(&self) -> usize {
        2 * (PAIR_SIDE + self.hidden) + if self.pair_rule { PAIR_RULE_FEATURES } else { 0 }
    }

    /// FLOPs of one forward of one pair, both agents included: the marginal stage on
    /// both agents, and for a joint config the Q joint layers (each re-predicting both
    /// agents' candidates) and the pair scoring of N² pairs.
    pub fn flops(&self) -> FlopCount {
        let h = self.hidden as u64;
        let (p, v) = (
            self.features.max_polylines as u64,
            self.features.max_vectors as u64,
        );
        let t = self.features.targets.count as u64;
        let (m, n) = (self.m as u64, self.n as u64);
        let out = 2 * FUTURE_STEPS as u64;
        let (target_in, score_in) = (self.target_features() as u64, self.score_row_width() as u64);
        let mlp = |rows: u64, input: u64, output: u64| 2 * rows * (input * h + h * output);
        // Subgraph: the first layer reads the vector features, the others [x; pool].
        let subgraph = 2 * p * v * h * (VECTOR_FEATURES as u64 + (self.subgraph_layers as u64 - 1) * 2 * h);
        // Global graph: Q, K, V, output projections and the two attention products.
        let global = 2 * p * h * h * 4 + 2 * 2 * p * p * h;
        // The state MLP (6 → h → h) is a rounding error beside these.
        let encoder = 2 * (subgraph + global + 2 * (6 * h + h * h));
        // Target prediction over all targets, motion over M (sine coefficients, then the
        // basis: F × K per coordinate), scoring over M.
        let basis = self.motion_basis as u64;
        let heads_one = mlp(t, h + target_in, 3) + mlp(m, h + 2, 2 * basis) + 2 * m * out * basis + mlp(m, h + score_in, 1);
        let mut count = FlopCount {
            encoder,
            marginal_heads: 2 * heads_one,
            ..FlopCount::default()
        };
        if self.stage == Stage::Joint {
            let q = self.joint_layers as u64;
            let steps = self.gru_steps() as u64;
            // GRU: three gates, each an input (2 → h) and a hidden (h → h) product.
            let gru = 2 * n * steps * 3 * (2 * h + h * h);
            let rows = if self.attend_other_candidates { n + p } else { p };
            let attention = 2 * (h * h + 2 * rows * h * h + 2 * rows * h + h * h);
            count.joint_block = q * 2 * (gru + attention);
            count.marginal_heads += q * 2 * heads_one;
            // ψ over [s ; ĥ] of both agents.
            count.pair_scoring = mlp(n * n, self.pair_input_width() as u64, 1);
        }
        count
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_config_is_valid_and_within_the_browser_budget() {
        let config = ModelConfig::default();
        config.validate().unwrap();
        let flops = config.flops();
        // The browser budget: 200 MFLOP per pair (docs/model.md).
        assert!(flops.total() <= 200_000_000, "{flops:?}");
        assert!(flops.joint_block > 0 && flops.pair_scoring > 0);
        let marginal = ModelConfig {
            stage: Stage::Marginal,
            ..config.clone()
        };
        assert_eq!(marginal.flops().joint_block, 0);
        assert!(marginal.flops().total() < flops.total());
    }

    #[test]
    fn json_round_trip_and_bad_configs() {
        let config = ModelConfig::default();
        let json = serde_json::to_string(&config).unwrap();
        assert_eq!(serde_json::from_str::<ModelConfig>(&json).unwrap(), config);
        let bad = ModelConfig {
            n: 60,
            ..config.clone()
        };
        assert!(matches!(bad.validate(), Err(ConfigError::Candidates { .. })));
        let bad = ModelConfig {
            gru_stride: 3,
            ..config.clone()
        };
        assert!(matches!(bad.validate(), Err(ConfigError::Stride { .. })));
        let bad = ModelConfig {
            pair_alpha: 0.0,
            ..config.clone()
        };
        assert!(matches!(bad.validate(), Err(ConfigError::NotPositive { .. })));
        let bad = ModelConfig {
            hidden: 1 << 30,
            ..config.clone()
        };
        assert!(matches!(bad.validate(), Err(ConfigError::TooLarge { field: "hidden", .. })));
        let mut bad = config.clone();
        bad.features.lane_spacing_m = 1e-9;
        assert!(matches!(bad.validate(), Err(ConfigError::OutOfRange { .. })));
        for penalty in [-1.0, f32::NAN, 101.0] {
            let bad = ModelConfig { pair_overlap_penalty: penalty, ..config.clone() };
            assert!(matches!(bad.validate(), Err(ConfigError::OutOfRange { field: "pair_overlap_penalty", .. })));
        }
        // A file written before the penalty trains with the paper's D.
        let old = json.replace(r#","pair_overlap_penalty":0.0"#, "");
        assert_ne!(old, json);
        assert_eq!(serde_json::from_str::<ModelConfig>(&old).unwrap(), ModelConfig::default());
        let mut bad = config;
        bad.selection.avoid_overlap_m = Some(-0.5);
        assert!(matches!(bad.validate(), Err(ConfigError::OutOfRange { field: "selection.avoid_overlap_m", .. })));
        // A file written before the rule gets it; `null` turns it off.
        let old = json.replace(r#","avoid_overlap_m":0.5"#, "");
        assert_ne!(old, json);
        assert_eq!(serde_json::from_str::<ModelConfig>(&old).unwrap(), ModelConfig::default());
        let off = json.replace(r#""avoid_overlap_m":0.5"#, r#""avoid_overlap_m":null"#);
        assert_eq!(serde_json::from_str::<ModelConfig>(&off).unwrap().selection.avoid_overlap_m, None);
        // A file written before the confidence rule gets the default; names are checked.
        let default = format!(r#","confidence":"{}""#, serde_json::to_value(Confidence::default_rule()).unwrap().as_str().unwrap());
        let old = json.replace(&default, "");
        assert_ne!(old, json);
        assert_eq!(serde_json::from_str::<ModelConfig>(&old).unwrap(), ModelConfig::default());
        let hit = json.replace(&default, r#","confidence":"hit""#);
        assert_eq!(serde_json::from_str::<ModelConfig>(&hit).unwrap().selection.confidence, Confidence::Hit);
        let probability = json.replace(&default, r#","confidence":"probability""#);
        assert_eq!(serde_json::from_str::<ModelConfig>(&probability).unwrap().selection.confidence, Confidence::Probability);
        assert!(serde_json::from_str::<ModelConfig>(&json.replace(&default, r#","confidence":"likely""#)).is_err());
    }
}
