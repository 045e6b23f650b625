//! The parity rules every backend is held to (docs/inference.md), as one comparator:
//! two backends' predictions of the same scenarios agree when every pair and every
//! candidate matches — trajectories within 1e-3 m, scores within 1e-4 — wherever each
//! greedy decision was decided by more than its tolerance (a score comparison by
//! 1e-4 in log space, a distance against its threshold by 4e-3 m). A scenario whose
//! outputs differ while one of its decisions was closer than that is a near-tie:
//! counted and reported, never hidden, never a failure.

use std::collections::BTreeMap;

use crate::metrics::eval::PredictionRecord;
use crate::model::selection::Margins;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerances {
    /// Largest distance between corresponding trajectory points, metres.
    pub trajectory_m: f64,
    /// Largest difference of a score or a candidate probability.
    pub score: f64,
    /// A score comparison closer than this (log space) is a near-tie.
    pub score_margin: f32,
    /// A distance closer than this to its threshold is a near-tie, metres.
    pub distance_margin: f32,
}

impl Default for Tolerances {
    fn default() -> Self {
        Tolerances {
            trajectory_m: 1e-3,
            score: 1e-4,
            score_margin: 1e-4,
            distance_margin: 4e-3,
        }
    }
}

/// What a comparison found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Comparison {
    pub scenarios: usize,
    /// Scenarios whose outputs match within the tolerances.
    pub agreed: usize,
    /// Scenarios with at least one near-tie decision (in either run).
    pub near_tie_scenarios: usize,
    /// Scenarios whose outputs differ where a near-tie explains it.
    pub differ_at_near_tie: usize,
    /// Disagreements no near-tie explains, one line each.
    pub failures: Vec<String>,
    /// Over the agreeing scenarios.
    pub max_trajectory_m: f64,
    pub max_score: f64,
}

impl Comparison {
    pub fn passed(&self) -> bool {
        self.failures.is_empty()
    }

    /// One paragraph for a terminal or a test log.
    pub fn summary(&self) -> String {
        let mut s = format!(
            "{} scenarios: {} agree, {} differ at a near-tie, {} disagree; {} hold a near-tie decision; \
             largest trajectory difference {:.2e} m, largest score difference {:.2e}",
            self.scenarios,
            self.agreed,
            self.differ_at_near_tie,
            self.failures.len(),
            self.near_tie_scenarios,
            self.max_trajectory_m,
            self.max_score
        );
        for f in self.failures.iter().take(10) {
            s.push_str("\n  ");
            s.push_str(f);
        }
        s
    }
}

/// Compares two runs over the same scenarios (by scenario id).
pub fn compare(reference: &[PredictionRecord], other: &[PredictionRecord], tol: &Tolerances) -> Comparison {
    let others: BTreeMap<&str, &PredictionRecord> = other.iter().map(|r| (r.scenario_id.as_str(), r)).collect();
    let mut out = Comparison {
        scenarios: reference.len(),
        ..Comparison::default()
    };
    if other.len() != reference.len() {
        out.failures
            .push(format!("{} records against {}", reference.len(), other.len()));
    }
    for a in reference {
        let Some(b) = others.get(a.scenario_id.as_str()) else {
            out.failures.push(format!("{}: missing from the second run", a.scenario_id));
            continue;
        };
        let near_tie = match (a.decisions, b.decisions) {
            (Some(x), Some(y)) => {
                let m: Margins = x.min(y);
                m.score <= tol.score_margin || m.distance <= tol.distance_margin
            }
            _ => false,
        };
        out.near_tie_scenarios += usize::from(near_tie);
        match difference(a, b, tol) {
            Ok((traj, score)) => {
                out.agreed += 1;
                out.max_trajectory_m = out.max_trajectory_m.max(traj);
                out.max_score = out.max_score.max(score);
            }
            Err(_) if near_tie => out.differ_at_near_tie += 1,
            Err(why) => out.failures.push(format!("{}: {why}", a.scenario_id)),
        }
    }
    out
}

/// The largest trajectory and score differences, or what does not match.
fn difference(a: &PredictionRecord, b: &PredictionRecord, tol: &Tolerances) -> Result<(f64, f64), String> {
    if a.agent_ids != b.agent_ids {
        return Err(format!("agent ids {:?} vs {:?}", a.agent_ids, b.agent_ids));
    }
    if a.pairs.len() != b.pairs.len() {
        return Err(format!("{} pairs vs {}", a.pairs.len(), b.pairs.len()));
    }
    let (mut traj, mut score) = (0.0f64, 0.0f64);
    let mut check_trajectory = |what: String, p: &[[f64; 2]], q: &[[f64; 2]]| -> Result<(), String> {
        if p.len() != q.len() {
            return Err(format!("{what}: {} points vs {}", p.len(), q.len()));
        }
        let d = p
            .iter()
            .zip(q)
            .map(|(x, y)| (x[0] - y[0]).hypot(x[1] - y[1]))
            .fold(0.0, f64::max);
        traj = traj.max(d);
        if d > tol.trajectory_m {
            return Err(format!("{what} differs by {d:.2e} m"));
        }
        Ok(())
    };
    let mut scores = Vec::new();
    for (k, (p, q)) in a.pairs.iter().zip(&b.pairs).enumerate() {
        for x in 0..2 {
            check_trajectory(format!("pair {k}, agent {x}"), &p.trajectories[x], &q.trajectories[x])?;
        }
        scores.push((format!("pair {k} score"), p.score, q.score));
    }
    if let (Some(ca), Some(cb)) = (&a.candidates, &b.candidates) {
        for x in 0..2 {
            if ca[x].probs.len() != cb[x].probs.len() {
                return Err(format!("agent {x}: {} candidates vs {}", ca[x].probs.len(), cb[x].probs.len()));
            }
            for (i, (p, q)) in ca[x].trajectories.iter().zip(&cb[x].trajectories).enumerate() {
                check_trajectory(format!("agent {x} candidate {i}"), p, q)?;
            }
            for (i, (&p, &q)) in ca[x].probs.iter().zip(&cb[x].probs).enumerate() {
                scores.push((format!("agent {x} candidate {i} probability"), p, q));
            }
        }
    }
    for (what, p, q) in scores {
        let d = (p - q).abs();
        score = score.max(d);
        if d > tol.score || d.is_nan() {
            return Err(format!("{what}: {p} vs {q}"));
        }
    }
    Ok((traj, score))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::eval::ScoredPair;

    fn record(id: &str, y: f64, score: f64, margins: Margins) -> PredictionRecord {
        PredictionRecord {
            scenario_id: id.into(),
            agent_ids: [1, 2],
            pairs: vec![ScoredPair {
                score,
                trajectories: [vec![[0.0, y]; 80], vec![[5.0, 0.0]; 80]],
            }],
            candidates: None,
            decisions: Some(margins),
        }
    }

    #[test]
    fn agreement_near_ties_and_failures() {
        let clear = Margins { score: 0.5, distance: 1.0 };
        let tie = Margins { score: 0.5, distance: 1e-3 };
        let a = [record("a", 0.0, 0.5, clear), record("b", 0.0, 0.5, tie), record("c", 0.0, 0.5, clear)];
        let b = [
            record("a", 4e-4, 0.50005, clear),
            record("b", 3.0, 0.5, tie),
            record("c", 0.0, 0.6, clear),
        ];
        let c = compare(&a, &b, &Tolerances::default());
        assert_eq!((c.agreed, c.differ_at_near_tie, c.near_tie_scenarios), (1, 1, 1), "{}", c.summary());
        assert_eq!(c.failures.len(), 1);
        assert!(c.failures[0].starts_with("c: pair 0 score"), "{}", c.summary());
        assert!((c.max_trajectory_m - 4e-4).abs() < 1e-9);
        assert!(!c.passed());
        assert!(compare(&a, &a, &Tolerances::default()).passed());
        assert!(!compare(&a, &a[..2], &Tolerances::default()).passed());
    }
}
