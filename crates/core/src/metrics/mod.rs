//! WOMD interactive motion metrics: minADE, minFDE, MissRate, OverlapRate and mAP of
//! joint predictions, as the official `motion_metrics` op computes them (challenge
//! config: 2 Hz evaluation, speed-scaled miss thresholds, a joint hit only when every
//! agent matches).
//!
//! Deliberate departures from the official op, all documented in docs/metrics.md:
//! arithmetic is f64 (the op works in f32, which on UTM-scale coordinates rounds
//! positions to centimetres), and the 2022 trajectory-type bucketing the paper used is
//! available as [`Bucketing::Release2022`].

mod buckets;
pub mod ceiling;
pub mod kinematic;
pub mod smoothness;
pub mod eval;
pub mod group;

pub use buckets::{Bucketing, TrajectoryType, classify_track};
pub use group::{GroupScore, StepScore, score_group};

use crate::scenario::ObjectType;

/// Track states per group member, as WOMD holds them.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthTrack {
    pub object_type: ObjectType,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub length: Vec<f64>,
    pub width: Vec<f64>,
    pub heading: Vec<f64>,
    pub vx: Vec<f64>,
    pub vy: Vec<f64>,
    pub valid: Vec<bool>,
}

impl TruthTrack {
    pub fn from_track(t: &crate::scenario::Track) -> TruthTrack {
        let wide = |v: &[f32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<f64>>();
        TruthTrack {
            object_type: t.object_type,
            x: t.x.clone(),
            y: t.y.clone(),
            length: wide(&t.length),
            width: wide(&t.width),
            heading: wide(&t.heading),
            vx: wide(&t.vx),
            vy: wide(&t.vy),
            valid: t.valid.clone(),
        }
    }

    pub fn speed(&self, k: usize) -> f64 {
        self.vx[k].hypot(self.vy[k])
    }
}

/// One joint prediction: a trajectory per predicted agent and a confidence.
#[derive(Debug, Clone, PartialEq)]
pub struct JointPrediction {
    pub score: f64,
    /// Per agent, 16 points at 2 Hz (track steps 15, 20, …, 90) or 80 points at 10 Hz
    /// (steps 11..=90; subsampled).
    pub trajectories: Vec<Vec<[f64; 2]>>,
}

/// A group to evaluate: its predicted agents, every other track, and the predictions
/// in submission order.
#[derive(Debug, Clone)]
pub struct Group {
    pub agents: Vec<TruthTrack>,
    pub others: Vec<TruthTrack>,
    pub predictions: Vec<JointPrediction>,
}

/// One measurement step of the config.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepConfig {
    /// Index into the 16 prediction steps (5 = 3 s, 9 = 5 s, 15 = 8 s).
    pub measurement_step: usize,
    pub lateral_miss_threshold: f64,
    pub longitudinal_miss_threshold: f64,
}

impl StepConfig {
    /// Seconds after the current step.
    pub fn seconds(&self) -> f64 {
        (self.measurement_step + 1) as f64 / 2.0
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct MetricsConfig {
    pub steps: Vec<StepConfig>,
    pub speed_lower_bound: f64,
    pub speed_upper_bound: f64,
    pub speed_scale_lower: f64,
    pub speed_scale_upper: f64,
    pub max_predictions: usize,
    pub bucketing: Bucketing,
}

impl Default for MetricsConfig {
    /// The WOMD challenge config.
    fn default() -> Self {
        let step = |measurement_step, lateral, longitudinal| StepConfig {
            measurement_step,
            lateral_miss_threshold: lateral,
            longitudinal_miss_threshold: longitudinal,
        };
        MetricsConfig {
            steps: vec![step(5, 1.0, 2.0), step(9, 1.8, 3.6), step(15, 3.0, 6.0)],
            // The op reads these from a float proto field: 1.4 is 1.39999997615814.
            speed_lower_bound: f64::from(1.4f32),
            speed_upper_bound: 11.0,
            speed_scale_lower: 0.5,
            speed_scale_upper: 1.0,
            max_predictions: 6,
            bucketing: Bucketing::Official,
        }
    }
}

/// Track index of prediction step `t` (2 Hz): 15, 20, …, 90.
pub fn track_index(t: usize) -> usize {
    crate::scenario::CURRENT_STEP + 5 * (t + 1)
}

/// The 2 Hz points of a trajectory given at 2 Hz (16) or 10 Hz (80 points).
pub fn at_2hz(trajectory: &[[f64; 2]]) -> Vec<[f64; 2]> {
    if trajectory.len() == 80 {
        (0..16).map(|t| trajectory[5 * t + 4]).collect()
    } else {
        trajectory.to_vec()
    }
}

/// Metric values of one breakdown: `None` where the breakdown has no group.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Metrics {
    pub min_ade: Option<f64>,
    pub min_fde: Option<f64>,
    pub miss_rate: Option<f64>,
    pub overlap_rate: Option<f64>,
    pub map: Option<f64>,
}

/// Breakdown types, in the official op's order.
pub const BREAKDOWN_TYPES: [ObjectType; 3] = [
    ObjectType::Vehicle,
    ObjectType::Pedestrian,
    ObjectType::Cyclist,
];

/// The group's type for the breakdown: the highest-priority member type
/// (cyclist > pedestrian > vehicle).
pub fn group_type(agents: &[TruthTrack]) -> ObjectType {
    let rank = |t: ObjectType| match t {
        ObjectType::Cyclist => 3,
        ObjectType::Pedestrian => 2,
        ObjectType::Vehicle => 1,
        ObjectType::Other => 0,
    };
    agents
        .iter()
        .map(|a| a.object_type)
        .max_by_key(|&t| rank(t))
        .unwrap_or(ObjectType::Other)
}

/// Aggregates scored groups into metrics per (type or all, step).
#[derive(Debug, Clone, Default)]
pub struct Aggregate {
    sums: Vec<StepSums>,
}

#[derive(Debug, Clone, Default)]
struct StepSums {
    groups: usize,
    ade: (f64, usize),
    fde: (f64, usize),
    miss: (f64, usize),
    overlap: (f64, usize),
    /// Per bucket: (confidence, true positive) samples and the number of positives.
    ap: Vec<(Vec<(f64, bool)>, usize)>,
}

impl StepSums {
    fn add(&mut self, s: &StepScore) {
        self.groups += 1;
        let push = |acc: &mut (f64, usize), v: Option<f64>| {
            if let Some(v) = v {
                acc.0 += v;
                acc.1 += 1;
            }
        };
        push(&mut self.ade, s.min_ade);
        push(&mut self.fde, s.min_fde);
        push(&mut self.miss, s.miss.map(|m| f64::from(u8::from(m))));
        push(&mut self.overlap, s.overlap.map(|o| f64::from(u8::from(o))));
        if let Some(bucket) = s.bucket {
            if self.ap.len() < buckets::NUM_BUCKETS {
                self.ap.resize(buckets::NUM_BUCKETS, (Vec::new(), 0));
            }
            let (samples, positives) = &mut self.ap[bucket];
            samples.extend(&s.ap_samples);
            *positives += usize::from(s.ap_positive);
        }
    }

    /// As the official op: a breakdown without groups has no value; one with groups but
    /// no valid measurement reports 0.
    fn metrics(&self) -> Metrics {
        if self.groups == 0 {
            return Metrics::default();
        }
        let mean = |acc: (f64, usize)| Some(if acc.1 > 0 { acc.0 / acc.1 as f64 } else { 0.0 });
        let aps: Vec<f64> = self
            .ap
            .iter()
            .filter(|(samples, positives)| !samples.is_empty() || *positives > 0)
            .map(|(samples, positives)| group::average_precision(samples, *positives))
            .collect();
        Metrics {
            min_ade: mean(self.ade),
            min_fde: mean(self.fde),
            miss_rate: mean(self.miss),
            overlap_rate: mean(self.overlap),
            map: Some(if aps.is_empty() {
                0.0
            } else {
                aps.iter().sum::<f64>() / aps.len() as f64
            }),
        }
    }
}

impl Aggregate {
    pub fn new(steps: usize) -> Aggregate {
        Aggregate {
            sums: vec![StepSums::default(); steps],
        }
    }

    pub fn add(&mut self, score: &GroupScore) {
        for (sums, step) in self.sums.iter_mut().zip(&score.steps) {
            sums.add(step);
        }
    }

    /// Metrics per measurement step, in config order.
    pub fn metrics(&self) -> Vec<Metrics> {
        self.sums.iter().map(StepSums::metrics).collect()
    }
}
