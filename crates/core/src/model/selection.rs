//! Final selection of K joint predictions from N² scored pairs (paper §III-D): sort by
//! score; keep the next pair whose distance to every kept pair exceeds a threshold; if
//! fewer than min(K, N²) pairs were kept, decay the threshold and go on.

/// The distance between two pairs: the max over the two agents of the max-over-time
/// distance between their trajectories.
pub fn pair_distance(a: [&[[f32; 2]]; 2], b: [&[[f32; 2]]; 2]) -> f32 {
    trajectory_distance(a[0], b[0]).max(trajectory_distance(a[1], b[1]))
}

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SelectionConfig {
    pub k: usize,
    /// Initial separation threshold, metres.
    pub threshold_m: f32,
    /// The threshold is multiplied by this after a pass that kept too few pairs.
    pub decay: f32,
    /// `Some(d)`: a pair whose two agents' boxes overlap by more than `d` metres
    /// (`candidates::pair_clearance` below −d) at one of the 2 Hz steps is chosen only
    /// after every pair that does not; `None` (`null`): every pair by its score alone.
    /// Nothing is trained with it, so files written before it get the default rule.
    #[serde(default = "default_avoid_overlap_m")]
    pub avoid_overlap_m: Option<f32>,
    /// What each kept pair's score (its confidence, which mAP ranks by across
    /// scenarios) is. Nothing is trained with it either, so files written before it
    /// get the default rule.
    #[serde(default = "Confidence::default_rule")]
    pub confidence: Confidence,
    /// Whether a pair that breaks the junction's rule is chosen only after every pair
    /// that does not (and that `avoid_overlap_m` does not demote): a pair whose
    /// candidate that gives way — its target's link gives way to the other candidate's
    /// (`input::PairRule`) — is first where the two trajectories meet (their nearest
    /// approach, within `geometry::PATHS_MEET_M`). Where the map does not say (WOMD)
    /// it changes nothing. Nothing is trained with it: files written before it read
    /// `false`.
    #[serde(default)]
    pub respect_right_of_way: bool,
}

/// The confidence of a kept pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Confidence {
    /// Its probability among the pairs it was chosen from.
    Probability,
    /// The chance that a future drawn from the pairs' probabilities is a hit for it by
    /// the WOMD miss rule, the mean over 3, 5 and 8 s (`candidates::hit_probabilities`):
    /// a pair among many alike is likelier right than one alone, and an agent whose
    /// candidates spread over a wide area is likelier missed.
    Hit,
    /// The chance that it is the first of the K pairs, in the selection's order, that
    /// such a future is a hit for: what mAP counts as the group's one true positive
    /// (every later hit of a group is a false positive). The K chances sum to at most 1.
    FirstHit,
}

impl Confidence {
    /// The rule of a file that does not name one: chosen on the validation split, the
    /// held-out places and the held-out signalised places (docs/training.md, "The
    /// confidence of a kept pair").
    pub fn default_rule() -> Confidence {
        Confidence::FirstHit
    }
}

/// Chosen on the validation split and the held-out places (docs/training.md,
/// "Overlap-aware selection").
fn default_avoid_overlap_m() -> Option<f32> {
    Some(0.5)
}

impl Default for SelectionConfig {
    fn default() -> Self {
        SelectionConfig {
            k: 6,
            threshold_m: 8.0,
            decay: 0.5,
            avoid_overlap_m: default_avoid_overlap_m(),
            confidence: Confidence::default_rule(),
            respect_right_of_way: false,
        }
    }
}

/// The narrowest margins of the greedy decisions of a selection (or of a whole
/// forward): how far each score comparison and each distance-vs-threshold comparison
/// was from going the other way. Two backends that agree on their inputs within less
/// than these margins make the same decisions (the parity rules, docs/inference.md).
///
/// Scores are compared in log space (logits, log-probabilities): probabilities of
/// unlikely items are tiny and nearly equal, their logits are not. `INFINITY` means no
/// decision of that kind was made.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Margins {
    #[serde(with = "finite_or_null")]
    pub score: f32,
    /// Metres.
    #[serde(with = "finite_or_null")]
    pub distance: f32,
}

impl Margins {
    pub const NONE: Margins = Margins {
        score: f32::INFINITY,
        distance: f32::INFINITY,
    };

    pub fn min(self, other: Margins) -> Margins {
        Margins {
            score: nan_low_min(self.score, other.score),
            distance: nan_low_min(self.distance, other.distance),
        }
    }

    /// The margin of a score comparison between `a` and `b` folded in.
    pub fn with_score_gap(self, a: f32, b: f32) -> Margins {
        Margins {
            score: nan_low_min(self.score, (a - b).abs()),
            ..self
        }
    }
}

/// min, where NaN (e.g. −∞ − −∞: two impossible items) counts as a tie.
fn nan_low_min(a: f32, b: f32) -> f32 {
    if a.is_nan() || b.is_nan() { 0.0 } else { a.min(b) }
}

/// JSON has no infinity: "no decision" is written as null.
mod finite_or_null {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f32, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() { s.serialize_f32(*v) } else { s.serialize_none() }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
        Ok(Option::<f32>::deserialize(d)?.unwrap_or(f32::INFINITY))
    }
}

/// Items kept by a selection, best first, and the margins of its decisions.
#[derive(Debug, Clone, PartialEq)]
pub struct Selected {
    pub kept: Vec<usize>,
    pub margins: Margins,
}

/// Indices of the selected pairs, best first: min(K, number of pairs) distinct ones.
/// `rank[p]` orders the pairs (higher first; a log-score), `trajectories[p]` holds
/// pair p's two trajectories.
/// `demoted`: the pairs to choose only after all others ([`Demotion`]; empty: none).
pub fn select_pairs(
    rank: &[f32],
    trajectories: &[[&[[f32; 2]]; 2]],
    demoted: &Demotion,
    config: &SelectionConfig,
) -> Selected {
    debug_assert_eq!(rank.len(), trajectories.len(), "one rank per pair");
    select_distinct_demoting(rank, demoted, config, |p, q| {
        pair_distance(trajectories[p], trajectories[q])
    })
}

/// Items a selection takes only after every other one (pairs whose boxes overlap), and
/// for each item how far that call was from going the other way (metres of clearance).
/// Empty: no item is demoted.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Demotion {
    pub demoted: Vec<bool>,
    pub margin: Vec<f32>,
}

impl Demotion {
    pub fn of(&self, item: usize) -> bool {
        self.demoted.get(item).copied().unwrap_or(false)
    }

    /// Demoted by either: an item is demoted by `self` or by `other`, its margin the
    /// narrower of the two calls (either call going the other way could matter).
    pub fn or(&self, other: &Demotion) -> Demotion {
        let items = self.demoted.len().max(other.demoted.len());
        Demotion {
            demoted: (0..items).map(|k| self.of(k) || other.of(k)).collect(),
            margin: (0..items).map(|k| self.margin_of(k).min(other.margin_of(k))).collect(),
        }
    }

    /// How far item's call was from going the other way (no call: infinitely far).
    fn margin_of(&self, item: usize) -> f32 {
        self.margin.get(item).copied().unwrap_or(f32::INFINITY)
    }
}

/// The max-over-time distance between two trajectories (the largest squared distance,
/// then one square root: the same maximum, without a root per point).
pub fn trajectory_distance(a: &[[f32; 2]], b: &[[f32; 2]]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(p, q)| {
            let (dx, dy) = (p[0] - q[0], p[1] - q[1]);
            dx * dx + dy * dy
        })
        .fold(0.0, f32::max)
        .sqrt()
}

/// Indices ordered by `scores` descending, ties by index ascending: the tie-break
/// every selection of every backend uses.
pub fn rank_order(scores: &[f32]) -> Vec<usize> {
    rank_order_demoting(scores, &Demotion::default())
}

/// [`rank_order`] with the demoted items after all others (each part by score).
fn rank_order_demoting(scores: &[f32], demoted: &Demotion) -> Vec<usize> {
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_by(|&a, &b| {
        demoted
            .of(a)
            .cmp(&demoted.of(b))
            .then(scores[b].total_cmp(&scores[a]))
            .then(a.cmp(&b))
    });
    order
}

/// The best `k` of `scores` ([`rank_order`]) and the margin of the decision at the
/// boundary (the k-th against the next).
pub fn top_k(scores: &[f32], k: usize) -> Selected {
    let mut order = rank_order(scores);
    let mut margins = Margins::NONE;
    if k < order.len() && k > 0 {
        margins = margins.with_score_gap(scores[order[k - 1]], scores[order[k]]);
    }
    order.truncate(k);
    Selected { kept: order, margins }
}

/// Greedy selection with a decaying threshold, shared by the marginal duplicate
/// rejection (M trajectories → N) and the final pair selection (N² pairs → K).
///
/// Items sorted by score ([`rank_order`]); the next item is kept if its `distance` to
/// every kept item exceeds the threshold; a pass that keeps fewer than min(k, items)
/// multiplies the threshold by `decay` and goes on. Returns exactly min(k, items)
/// distinct indices, with the margins of every comparison the passes made (the score
/// order among the items they reached, each distance against its threshold).
pub fn select_distinct(
    scores: &[f32],
    config: &SelectionConfig,
    distance: impl Fn(usize, usize) -> f32,
) -> Selected {
    select_distinct_demoting(scores, &Demotion::default(), config, distance)
}

/// [`select_distinct`] over the order of [`Demotion`]: the demoted items after all
/// others. Its margins add each demotion call that could change the outcome — of every
/// item reached, and of every demoted item that, not demoted, would have been reached.
pub fn select_distinct_demoting(
    scores: &[f32],
    demoted: &Demotion,
    config: &SelectionConfig,
    distance: impl Fn(usize, usize) -> f32,
) -> Selected {
    let want = config.k.min(scores.len());
    let order = rank_order_demoting(scores, demoted);
    let mut kept: Vec<usize> = Vec::with_capacity(want);
    let mut reached = 0;
    let mut margins = Margins::NONE;
    let mut threshold = config.threshold_m;
    // A threshold below a millimetre separates nothing real: fill by score from there,
    // so identical candidates still give `want` distinct items.
    while kept.len() < want && threshold >= 1e-3 {
        for (position, &p) in order.iter().enumerate() {
            if kept.len() == want {
                break;
            }
            reached = reached.max(position + 1);
            if kept.contains(&p) {
                continue;
            }
            let mut separated = true;
            for &q in &kept {
                let d = distance(p, q);
                margins.distance = nan_low_min(margins.distance, (d - threshold).abs());
                if !(d > threshold) {
                    separated = false;
                    break;
                }
            }
            if separated {
                kept.push(p);
            }
        }
        threshold *= config.decay.clamp(0.0, 0.99);
    }
    for (position, &p) in order.iter().enumerate() {
        if kept.len() == want {
            break;
        }
        reached = reached.max(position + 1);
        if !kept.contains(&p) {
            kept.push(p);
        }
    }
    // The order decided among the items reached, and which items were reached (across
    // the boundary of the demoted ones the demotion decides, not the scores).
    for pair in order[..(reached + 1).min(order.len())].windows(2) {
        if demoted.of(pair[0]) == demoted.of(pair[1]) {
            margins = margins.with_score_gap(scores[pair[0]], scores[pair[1]]);
        }
    }
    if !demoted.demoted.is_empty() {
        // A demoted item not reached would have been, undemoted, if it outranks the
        // first item that was not reached among the others.
        let first_unreached = order[reached.min(order.len())..].iter().find(|&&p| !demoted.of(p));
        for (position, &p) in order.iter().enumerate() {
            let decides = position < reached
                || (demoted.of(p) && first_unreached.is_none_or(|&q| scores[p] >= scores[q]));
            if decides {
                margins.distance = nan_low_min(margins.distance, demoted.margin_of(p));
            }
        }
    }
    Selected { kept, margins }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(y: f32) -> Vec<[f32; 2]> {
        (0..16).map(|t| [t as f32, y]).collect()
    }

    #[test]
    fn returns_min_k_n2_distinct_pairs_even_when_candidates_coincide() {
        for n in [1usize, 2, 3, 4] {
            // All candidates identical: distance 0 between every pair.
            let same = line(0.0);
            let trajectories: Vec<[&[[f32; 2]]; 2]> = (0..n * n)
                .map(|_| [same.as_slice(), same.as_slice()])
                .collect();
            let scores: Vec<f32> = (0..n * n).map(|i| i as f32).collect();
            let picked = select_pairs(&scores, &trajectories, &Demotion::default(), &SelectionConfig::default()).kept;
            assert_eq!(picked.len(), 6.min(n * n));
            let mut unique = picked.clone();
            unique.sort();
            unique.dedup();
            assert_eq!(unique.len(), picked.len(), "distinct pairs");
            assert_eq!(picked[0], n * n - 1, "the best pair first");
        }
    }

    #[test]
    fn top_k_breaks_ties_by_index_and_reports_the_boundary() {
        let s = top_k(&[0.5, 2.0, 0.5, 1.0, 0.25], 3);
        assert_eq!(s.kept, vec![1, 3, 0]);
        assert_eq!(s.margins.score, 0.0, "index 0 and 2 tie at the boundary");
        let s = top_k(&[3.0, 1.0], 2);
        assert_eq!(s.margins, Margins::NONE, "nothing left out, nothing decided");
        let json = serde_json::to_string(&Margins::NONE).unwrap();
        assert_eq!(json, r#"{"score":null,"distance":null}"#);
        assert_eq!(serde_json::from_str::<Margins>(&json).unwrap(), Margins::NONE);
    }

    #[test]
    fn near_duplicates_give_way_to_separated_pairs() {
        // Pairs 0 and 1 nearly identical (0.5 m apart), pair 2 10 m away, lower score.
        let (a, b, c) = (line(0.0), line(0.5), line(10.0));
        let trajectories = vec![
            [a.as_slice(), a.as_slice()],
            [b.as_slice(), b.as_slice()],
            [c.as_slice(), c.as_slice()],
        ];
        let picked = select_pairs(
            &[0.9, 0.8, 0.1],
            &trajectories,
            &Demotion::default(),
            &SelectionConfig {
                k: 2,
                threshold_m: 2.0,
                decay: 0.5,
                avoid_overlap_m: None,
                confidence: Confidence::Probability,
                respect_right_of_way: false,
            },
        );
        assert_eq!(picked.kept, vec![0, 2]);
        // Decisions: 0.5 m against 2 m, 10 m against 2 m; the order 0.9 > 0.8 > 0.1.
        assert!((picked.margins.distance - 1.5).abs() < 1e-6, "{:?}", picked.margins);
        assert!((picked.margins.score - 0.1).abs() < 1e-6, "{:?}", picked.margins);
        // With room for all three, the near duplicate comes last, once the threshold decayed.
        let picked = select_pairs(
            &[0.9, 0.8, 0.1],
            &trajectories,
            &Demotion::default(),
            &SelectionConfig {
                k: 3,
                threshold_m: 2.0,
                decay: 0.5,
                avoid_overlap_m: None,
                confidence: Confidence::Probability,
                respect_right_of_way: false,
            },
        )
        .kept;
        assert_eq!(picked, vec![0, 2, 1]);
    }

    #[test]
    fn demoted_pairs_come_after_every_other_one() {
        // Four well separated pairs; the best (0) and the third (2) are demoted.
        let lines: Vec<Vec<[f32; 2]>> = (0..4).map(|i| line(20.0 * i as f32)).collect();
        let trajectories: Vec<[&[[f32; 2]]; 2]> = lines.iter().map(|l| [l.as_slice(), l.as_slice()]).collect();
        let scores = [0.9, 0.8, 0.7, 0.1];
        let demoted = Demotion {
            demoted: vec![true, false, true, false],
            margin: vec![0.25, 3.0, 0.5, 2.0],
        };
        let config = |k| SelectionConfig {
            k,
            threshold_m: 2.0,
            decay: 0.5,
            avoid_overlap_m: Some(0.0),
            confidence: Confidence::Probability,
            respect_right_of_way: false,
        };
        let picked = select_pairs(&scores, &trajectories, &demoted, &config(2));
        assert_eq!(picked.kept, vec![1, 3]);
        // Every demotion call that decides: pairs 1 and 3 (reached), 0 and 2 (they
        // outrank pair 3 and would have been reached undemoted); the narrowest is 0.25 m.
        assert_eq!(picked.margins.distance, 0.25);
        // The scores decided 0.8 > 0.1 only (across the demotion boundary they do not).
        assert!((picked.margins.score - 0.7).abs() < 1e-6, "{:?}", picked.margins);
        // Room for three: the best demoted pair comes after the others.
        assert_eq!(select_pairs(&scores, &trajectories, &demoted, &config(3)).kept, vec![1, 3, 0]);
        // Without a demotion, the scores alone.
        let plain = select_pairs(&scores, &trajectories, &Demotion::default(), &config(2));
        assert_eq!(plain.kept, vec![0, 1]);
    }
}
