//! Quality figures of interactive datasets, computed from the scenarios themselves:
//! the interaction kinds, how often one agent yields, how smooth the motion is, and
//! whether the scene shows what decides the agents' future (signals, stop signs, a map
//! that reaches where they go).

use crate::sumo::mining::yields_before_conflict;
use crate::sumo::tracks::{DT, Sample};
use prospect_core::geometry::point_segment;
use prospect_core::scenario::{CURRENT_STEP, InteractionKind, Scenario, Track};
use std::collections::{BTreeMap, HashMap};

/// Below this speed an agent stands, m/s (the mining's yield speed).
pub const STANDING_MPS: f64 = 0.5;
/// An agent "starts" once it is faster than this, m/s.
pub const STARTED_MPS: f64 = 1.0;
/// An endpoint is inside the mapped area within this distance of a lane centerline, m.
pub const MAPPED_M: f64 = 2.0;
/// Windows of one vehicle count as separate agent samples this far apart, steps (3 s).
pub const SAMPLE_SPACING_STEPS: f64 = 30.0;

/// What the scenes show of what decides the future: counts over the pairs' agents
/// (two per scene) and over scenes.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Visibility {
    pub scenes: usize,
    /// Scenes with a signal state at the current step / with a stop sign.
    pub with_signals: usize,
    pub with_stop_signs: usize,
    /// Agents with a full window.
    pub agents: usize,
    pub standing_now: usize,
    /// Of the standing ones, those that start within the future.
    pub starting: usize,
    /// Agents below the standing speed at some future step.
    pub stopping: usize,
    /// Agents whose last position lies within [`MAPPED_M`] of a lane of the map.
    pub endpoint_mapped: usize,
}

impl Visibility {
    pub fn add(&mut self, scenario: &Scenario) {
        self.scenes += 1;
        self.with_signals += usize::from(
            scenario
                .map
                .traffic_lights
                .get(CURRENT_STEP)
                .is_some_and(|s| !s.is_empty()),
        );
        self.with_stop_signs += usize::from(!scenario.map.stop_lines.is_empty());
        let Ok(pair) = scenario.pair_tracks() else {
            return;
        };
        for t in pair {
            if !(scenario.has_future && t.valid.iter().all(|&v| v)) {
                continue;
            }
            let speed = |k: usize| t.speed(k);
            let future = CURRENT_STEP + 1..t.valid.len();
            self.agents += 1;
            if speed(CURRENT_STEP) < STANDING_MPS {
                self.standing_now += 1;
                self.starting += usize::from(future.clone().any(|k| speed(k) > STARTED_MPS));
            }
            self.stopping += usize::from(future.clone().any(|k| speed(k) < STANDING_MPS));
            let end = t.position(t.valid.len() - 1);
            let mapped = scenario.map.lanes.iter().any(|lane| {
                lane.points
                    .windows(2)
                    .any(|w| point_segment(end, w[0], w[1]) <= MAPPED_M)
            });
            self.endpoint_mapped += usize::from(mapped);
        }
    }
}

/// Marginal-stage agent samples: the tracks to predict, each vehicle counted once per
/// simulation and per run of windows closer than [`SAMPLE_SPACING_STEPS`] (a vehicle
/// seen in scenes 1 s apart is one sample, in scenes 3 s apart two).
pub fn agent_samples<'a>(scenarios: impl IntoIterator<Item = &'a Scenario>) -> usize {
    let mut starts: HashMap<(&str, Option<u64>, i64), Vec<f64>> = HashMap::new();
    for s in scenarios {
        for &id in &s.tracks_to_predict {
            starts
                .entry((s.source.network.as_str(), s.source.seed, id))
                .or_default()
                .push(s.source.window_s[0] / DT);
        }
    }
    starts
        .into_values()
        .map(|mut t| {
            t.sort_by(f64::total_cmp);
            let mut last = f64::NEG_INFINITY;
            t.into_iter()
                .filter(|&w| {
                    let new = w - last >= SAMPLE_SPACING_STEPS - 1e-6;
                    if new {
                        last = w;
                    }
                    new
                })
                .count()
        })
        .sum()
}

/// Figures of a set of scenarios (one network, say).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Quality {
    pub pairs: usize,
    pub kinds: BTreeMap<String, usize>,
    /// Pairs in which one agent drops below 0.5 m/s before the point where the two
    /// future paths meet (pairs whose paths do not meet are not counted).
    pub yielding: usize,
    /// Pairs whose future paths meet within 1 m.
    pub with_conflict: usize,
    /// |jerk| samples of both agents, m/s³.
    jerks: Vec<f64>,
}

/// The agent's samples (box centre, heading, speed) at every step.
fn samples(track: &Track) -> Vec<Sample> {
    (0..track.valid.len())
        .map(|k| Sample {
            step: k as u32,
            center: track.position(k),
            heading: f64::from(track.heading[k]),
            speed: track.speed(k),
            lane: None,
        })
        .collect()
}

/// Longitudinal jerk on a 0.5 s base: speed → acceleration → jerk by differences over
/// five steps, which keeps SUMO's 0.01 m/s output rounding from dominating.
fn jerks(s: &[Sample]) -> impl Iterator<Item = f64> + '_ {
    const BASE: usize = 5;
    let h = BASE as f64 * DT;
    (0..s.len().saturating_sub(2 * BASE)).map(move |k| {
        let a0 = (s[k + BASE].speed - s[k].speed) / h;
        let a1 = (s[k + 2 * BASE].speed - s[k + BASE].speed) / h;
        ((a1 - a0) / h).abs()
    })
}

impl Quality {
    pub fn add(&mut self, scenario: &Scenario) {
        let Ok([a, b]) = scenario.pair_tracks() else {
            return;
        };
        self.pairs += 1;
        let kind = scenario
            .interaction
            .map(|k| k.name().to_string())
            .unwrap_or_else(|| "unlabelled".into());
        *self.kinds.entry(kind).or_default() += 1;
        let full = |t: &Track| t.valid.iter().all(|&v| v);
        if !(scenario.has_future && full(a) && full(b)) {
            return;
        }
        let (sa, sb) = (samples(a), samples(b));
        // The same thresholds as the mining rules.
        let mining = crate::sumo::mining::MiningConfig::default();
        self.jerks.extend(jerks(&sa).chain(jerks(&sb)));
        if scenario.interaction == Some(InteractionKind::Following) {
            return;
        }
        if let Some(yielded) =
            yields_before_conflict(&sa, &sb, mining.path_conflict_m, mining.yield_speed)
        {
            self.with_conflict += 1;
            self.yielding += usize::from(yielded);
        }
    }

    pub fn share(&self, kind: &str) -> f64 {
        self.kinds.get(kind).copied().unwrap_or(0) as f64 / self.pairs.max(1) as f64
    }

    pub fn yield_share(&self) -> f64 {
        self.yielding as f64 / self.with_conflict.max(1) as f64
    }

    /// The 95th percentile of |jerk| (nearest rank), m/s³.
    pub fn jerk_p95(&self) -> f64 {
        if self.jerks.is_empty() {
            return 0.0;
        }
        let mut j = self.jerks.clone();
        j.sort_by(f64::total_cmp);
        j[((0.95 * j.len() as f64).ceil() as usize).clamp(1, j.len()) - 1]
    }
}

/// Figures per source network.
pub fn by_network<'a>(
    scenarios: impl IntoIterator<Item = &'a Scenario>,
) -> BTreeMap<String, Quality> {
    per_network(scenarios, Quality::add)
}

/// [`Visibility`] per source network.
pub fn visibility_by_network<'a>(
    scenarios: impl IntoIterator<Item = &'a Scenario>,
) -> BTreeMap<String, Visibility> {
    per_network(scenarios, Visibility::add)
}

fn per_network<'a, T: Default>(
    scenarios: impl IntoIterator<Item = &'a Scenario>,
    add: fn(&mut T, &Scenario),
) -> BTreeMap<String, T> {
    let mut out: BTreeMap<String, T> = BTreeMap::new();
    for s in scenarios {
        add(out.entry(s.source.network.clone()).or_default(), s);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use prospect_core::synthetic::{SyntheticConfig, junction_scenario};

    #[test]
    fn synthetic_yields_are_counted_and_jerk_is_bounded() {
        let scenes: Vec<Scenario> = (0..40)
            .map(|s| junction_scenario(s, &SyntheticConfig::default()))
            .collect();
        let q = &by_network(&scenes)["synthetic-four-way-junction"];
        assert_eq!(q.pairs, 40);
        assert!((q.share("crossing") + q.share("turn_vs_oncoming") - 1.0).abs() < 1e-12);
        assert!(
            q.with_conflict >= 10,
            "paths of the synthetic agents meet: {}",
            q.with_conflict
        );
        assert!(
            q.yield_share() > 0.3 && q.yield_share() <= 1.0,
            "{}",
            q.yield_share()
        );
        assert!(
            q.jerk_p95() > 0.0 && q.jerk_p95() < 50.0,
            "{}",
            q.jerk_p95()
        );
    }

    #[test]
    fn visibility_and_agent_samples() {
        let mut scene = junction_scenario(3, &SyntheticConfig::default());
        let mut v = Visibility::default();
        v.add(&scene);
        assert_eq!((v.scenes, v.agents, v.with_signals), (1, 2, 0));
        assert_eq!(
            v.endpoint_mapped, 2,
            "synthetic agents drive on their lanes"
        );
        // A standing agent that starts, then one that stops.
        let a = &mut scene.tracks[0];
        for k in 0..a.vx.len() {
            let v = if k <= CURRENT_STEP { 0.0 } else { 3.0 };
            a.vx[k] = v;
            a.vy[k] = 0.0;
        }
        let mut v = Visibility::default();
        v.add(&scene);
        assert_eq!((v.standing_now, v.starting), (1, 1));
        // Samples: the same vehicle in windows 1 s, 2 s and 4 s later is two samples.
        let at = |start: f64| {
            let mut s = scene.clone();
            s.tracks_to_predict = vec![s.interactive_pair[0]];
            s.source.window_s[0] = start;
            s
        };
        let scenes = [at(10.0), at(11.0), at(12.0), at(14.0)];
        assert_eq!(agent_samples(&scenes), 2);
        let mut other_seed = at(10.0);
        other_seed.source.seed = Some(99);
        assert_eq!(agent_samples(scenes.iter().chain([&other_seed])), 3);
    }

    #[test]
    fn jerk_of_constant_acceleration_is_zero() {
        let s: Vec<Sample> = (0..40)
            .map(|k| Sample {
                step: k,
                center: [0.0, 0.0],
                heading: 0.0,
                speed: 2.0 + 1.5 * k as f64 * DT,
                lane: None,
            })
            .collect();
        assert!(jerks(&s).all(|j| j < 1e-9));
    }
}
