//! Quality figures of interactive datasets, computed from the scenarios themselves:
//! the interaction kinds, how often one agent yields, and how smooth the motion is.

use crate::sumo::mining::yields_before_conflict;
use crate::sumo::tracks::{DT, Sample};
use prospect_core::scenario::{InteractionKind, Scenario, Track};
use std::collections::BTreeMap;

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
            speed: f64::from(track.vx[k]).hypot(f64::from(track.vy[k])),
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
    let mut out: BTreeMap<String, Quality> = BTreeMap::new();
    for s in scenarios {
        out.entry(s.source.network.clone()).or_default().add(s);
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
