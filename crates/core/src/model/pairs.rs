//! Pair scoring's training target (paper eq. for 𝒟) and loss.
//!
//! For candidate pair (i, j) of N × N, l∞ is the mean over the two agents of the
//! max-over-time distance to the ground truth; the target distribution over all N²
//! pairs is D = softmax(−l∞ / (2α)), and the loss is the cross-entropy of the predicted
//! pair distribution (softmax of the logits) against D.
//!
//! That D is separable: exp(−(l∞_A,i + l∞_B,j)/(4α)) is the product of one factor per
//! agent, so alone it asks the pair scorer for nothing the two marginal scores cannot
//! say. The pairs whose two boxes overlap (`candidates::colliding_pairs`) can have
//! their logit lowered by `ModelConfig::pair_overlap_penalty` nats: real pairs never
//! overlap, and which pairs collide depends on both agents' candidates at once.

use crate::cpu::ops::softmax;

/// The max-over-time distance of a trajectory to the ground truth (steps where the
/// ground truth is valid; 0 when none is).
pub fn l_inf(trajectory: &[[f32; 2]], truth: &[[f32; 2]], valid: &[bool]) -> f32 {
    trajectory
        .iter()
        .zip(truth)
        .zip(valid)
        .filter(|(_, v)| **v)
        .map(|((p, g), _)| (p[0] - g[0]).hypot(p[1] - g[1]))
        .fold(0.0, f32::max)
}

/// D over the N_A × N_B pairs (row-major: index i · N_B + j), from each agent's
/// per-candidate l∞. `colliding` (the same order, when given) marks the pairs whose
/// logit is lowered by `overlap_penalty` nats: D gives such a pair e^−penalty of the
/// weight its l∞ alone would.
pub fn pair_target(l_inf_a: &[f32], l_inf_b: &[f32], colliding: Option<&[bool]>, alpha: f32, overlap_penalty: f32) -> Vec<f32> {
    let mut logits: Vec<f32> = l_inf_a
        .iter()
        .flat_map(|&a| l_inf_b.iter().map(move |&b| -0.5 * (a + b) / (2.0 * alpha)))
        .collect();
    if let Some(colliding) = colliding {
        assert_eq!(colliding.len(), logits.len(), "one collision flag per pair");
        for (logit, _) in logits.iter_mut().zip(colliding).filter(|(_, c)| **c) {
            *logit -= overlap_penalty;
        }
    }
    softmax(&logits)
}

/// The marginal product as a prior on the N_A × N_B pair logits: log p_A,i + log p_B,j
/// (row-major, as the logits). Added to ψ when `ModelConfig::pair_prior` is set.
pub fn product_prior(probs_a: &[f32], probs_b: &[f32]) -> Vec<f32> {
    probs_a
        .iter()
        .flat_map(|&a| probs_b.iter().map(move |&b| a.max(f32::MIN_POSITIVE).ln() + b.max(f32::MIN_POSITIVE).ln()))
        .collect()
}

/// Cross-entropy −Σ D log softmax(logits).
pub fn pair_loss(logits: &[f32], target: &[f32]) -> f32 {
    assert_eq!(logits.len(), target.len(), "one logit per pair");
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let log_sum = max + logits.iter().map(|&l| (l - max).exp()).sum::<f32>().ln();
    -target
        .iter()
        .zip(logits)
        .map(|(&d, &l)| d * (l - log_sum))
        .sum::<f32>()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_by_two_by_hand() {
        // Agent A's candidates miss by 1 and 3 m, B's by 2 and 4 m; α = 1.
        // l∞ of the pairs: (1+2)/2 = 1.5, (1+4)/2 = 2.5, (3+2)/2 = 2.5, (3+4)/2 = 3.5;
        // D ∝ exp(−l∞/2) = e^-0.75, e^-1.25, e^-1.25, e^-1.75.
        let d = pair_target(&[1.0, 3.0], &[2.0, 4.0], None, 1.0, 0.0);
        let w = [
            (-0.75f32).exp(),
            (-1.25f32).exp(),
            (-1.25f32).exp(),
            (-1.75f32).exp(),
        ];
        let z: f32 = w.iter().sum();
        for (got, want) in d.iter().zip(w.iter().map(|x| x / z)) {
            assert!((got - want).abs() < 1e-6, "{got} vs {want}");
        }
        // Logits (0, 0, 0, ln 2): softmax = (1, 1, 1, 2) / 5.
        let logits = [0.0, 0.0, 0.0, 2f32.ln()];
        let want: f32 = -(d[0] * (0.2f32).ln()
            + d[1] * (0.2f32).ln()
            + d[2] * (0.2f32).ln()
            + d[3] * (0.4f32).ln());
        assert!((pair_loss(&logits, &d) - want).abs() < 1e-6);
        // The loss is smallest when the logits equal log D.
        let best: Vec<f32> = d.iter().map(|x| x.ln()).collect();
        assert!(pair_loss(&best, &d) < pair_loss(&logits, &d));
    }

    #[test]
    fn a_colliding_pair_keeps_e_to_the_minus_penalty_of_its_weight() {
        let paper = pair_target(&[1.0, 3.0], &[2.0, 4.0], None, 1.0, 0.0);
        // Nothing marked, or a penalty of zero: the paper's D.
        assert_eq!(pair_target(&[1.0, 3.0], &[2.0, 4.0], Some(&[false; 4]), 1.0, 2.0), paper);
        assert_eq!(pair_target(&[1.0, 3.0], &[2.0, 4.0], Some(&[true, false, false, true]), 1.0, 0.0), paper);
        // The best pair (0, 0) collides: its weight falls by e^−2 against every other
        // pair's, and the others keep their ratios.
        let d = pair_target(&[1.0, 3.0], &[2.0, 4.0], Some(&[true, false, false, false]), 1.0, 2.0);
        assert!((d.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        let ratio = |v: &[f32], x: usize, y: usize| v[x] / v[y];
        assert!((ratio(&d, 0, 1) - ratio(&paper, 0, 1) * (-2f32).exp()).abs() < 1e-5);
        assert!((ratio(&d, 3, 1) - ratio(&paper, 3, 1)).abs() < 1e-5);
        // Now (0, 1) and (1, 0) outweigh it: the target is no longer separable.
        assert!(d[1] > d[0] && d[2] > d[0]);
    }

    #[test]
    fn the_prior_is_the_log_of_the_product() {
        let prior = product_prior(&[0.5, 0.25], &[0.1, 0.9, 0.0]);
        let want = [0.05f32, 0.45, 0.0, 0.025, 0.225, 0.0];
        for (p, w) in prior.iter().zip(want) {
            assert!(if w == 0.0 { p.exp() < 1e-30 } else { (p.exp() - w).abs() < 1e-6 }, "{prior:?}");
        }
        // Alone, the prior ranks the pairs as the marginal product does.
        let order = |v: &[f32]| {
            let mut i: Vec<usize> = (0..v.len()).collect();
            i.sort_by(|&x, &y| v[y].total_cmp(&v[x]));
            i
        };
        assert_eq!(order(&softmax(&prior)), order(&want));
    }

    #[test]
    fn l_inf_skips_invalid_steps() {
        let t = [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]];
        let g = [[0.0, 1.0], [1.0, 0.0], [9.0, 0.0]];
        assert_eq!(l_inf(&t, &g, &[true, true, false]), 1.0);
        assert_eq!(l_inf(&t, &g, &[false; 3]), 0.0);
    }
}
