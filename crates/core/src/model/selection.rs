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
}

impl Default for SelectionConfig {
    fn default() -> Self {
        SelectionConfig {
            k: 6,
            threshold_m: 8.0,
            decay: 0.5,
        }
    }
}

/// Indices of the selected pairs, best first: min(K, number of pairs) distinct ones.
/// `trajectories[p]` holds pair p's two trajectories.
pub fn select_pairs(
    scores: &[f32],
    trajectories: &[[&[[f32; 2]]; 2]],
    config: &SelectionConfig,
) -> Vec<usize> {
    assert_eq!(scores.len(), trajectories.len(), "one score per pair");
    select_distinct(scores, config, |p, q| {
        pair_distance(trajectories[p], trajectories[q])
    })
}

/// The max-over-time distance between two trajectories.
pub fn trajectory_distance(a: &[[f32; 2]], b: &[[f32; 2]]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1]))
        .fold(0.0, f32::max)
}

/// Greedy selection with a decaying threshold, shared by the marginal duplicate
/// rejection (M trajectories → N) and the final pair selection (N² pairs → K).
///
/// Items sorted by score; the next item is kept if its `distance` to every kept item
/// exceeds the threshold; a pass that keeps fewer than min(k, items) multiplies the
/// threshold by `decay` and goes on. Returns exactly min(k, items) distinct indices.
pub fn select_distinct(
    scores: &[f32],
    config: &SelectionConfig,
    distance: impl Fn(usize, usize) -> f32,
) -> Vec<usize> {
    let want = config.k.min(scores.len());
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]).then(a.cmp(&b)));
    let mut kept: Vec<usize> = Vec::with_capacity(want);
    let mut threshold = config.threshold_m;
    // A threshold below a millimetre separates nothing real: fill by score from there,
    // so identical candidates still give `want` distinct items.
    while kept.len() < want && threshold >= 1e-3 {
        for &p in &order {
            if kept.len() == want {
                break;
            }
            if !kept.contains(&p) && kept.iter().all(|&q| distance(p, q) > threshold) {
                kept.push(p);
            }
        }
        threshold *= config.decay.clamp(0.0, 0.99);
    }
    for &p in &order {
        if kept.len() == want {
            break;
        }
        if !kept.contains(&p) {
            kept.push(p);
        }
    }
    kept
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
            let picked = select_pairs(&scores, &trajectories, &SelectionConfig::default());
            assert_eq!(picked.len(), 6.min(n * n));
            let mut unique = picked.clone();
            unique.sort();
            unique.dedup();
            assert_eq!(unique.len(), picked.len(), "distinct pairs");
            assert_eq!(picked[0], n * n - 1, "the best pair first");
        }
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
            &SelectionConfig {
                k: 2,
                threshold_m: 2.0,
                decay: 0.5,
            },
        );
        assert_eq!(picked, vec![0, 2]);
        // With room for all three, the near duplicate comes last, once the threshold decayed.
        let picked = select_pairs(
            &[0.9, 0.8, 0.1],
            &trajectories,
            &SelectionConfig {
                k: 3,
                threshold_m: 2.0,
                decay: 0.5,
            },
        );
        assert_eq!(picked, vec![0, 2, 1]);
    }
}
