//! Reference implementations of the forward pass's ops, over row-major `f32` slices.

/// Element-wise function applied after an affine map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activation {
    Identity,
    Relu,
}

impl Activation {
    #[inline]
    pub fn apply(self, v: f32) -> f32 {
        match self {
            Activation::Identity => v,
            Activation::Relu => v.max(0.0),
        }
    }
}

/// `y = act(x · W + b)` for `rows` input rows.
///
/// `x` is `[rows, in_dim]`, `weight` is `[in_dim, out_dim]` (burn's `Linear` layout),
/// `bias` is `[out_dim]`; returns `[rows, out_dim]`. Accumulates in `f32` in input
/// order, the order the GPU kernel uses too.
pub fn linear(
    x: &[f32],
    rows: usize,
    in_dim: usize,
    weight: &[f32],
    bias: &[f32],
    out_dim: usize,
    activation: Activation,
) -> Vec<f32> {
    assert_eq!(x.len(), rows * in_dim, "x must be [rows, in_dim]");
    assert_eq!(
        weight.len(),
        in_dim * out_dim,
        "weight must be [in_dim, out_dim]"
    );
    assert_eq!(bias.len(), out_dim, "bias must be [out_dim]");
    let mut y = vec![0.0f32; rows * out_dim];
    for r in 0..rows {
        let xr = &x[r * in_dim..(r + 1) * in_dim];
        let yr = &mut y[r * out_dim..(r + 1) * out_dim];
        yr.copy_from_slice(bias);
        for (k, &xv) in xr.iter().enumerate() {
            let wk = &weight[k * out_dim..(k + 1) * out_dim];
            for (yo, &w) in yr.iter_mut().zip(wk) {
                *yo += xv * w;
            }
        }
        for yo in yr.iter_mut() {
            *yo = activation.apply(*yo);
        }
    }
    y
}

/// ProspectNet's weighted attention of one query over `m` keys (Algorithm 1):
///
/// `logit_j = (q · k_j + q · k_b,j) / √e` with `k_b,j = bias_j · 1` (the bias is not
/// projected: `bias_j` is the other agent's candidate probability p_j, or 1/H for the
/// H unmasked context rows), so `q · k_b,j = bias_j · Σ q`; softmax over the unmasked
/// keys; the output is `Σ_j softmax_j · v_j`. With every key masked the output is zero.
///
/// `q`: `[e]`, `keys`, `values`: `[m, e]` (already projected), `bias`, `mask`: `[m]`.
pub fn weighted_attention(
    q: &[f32],
    keys: &[f32],
    values: &[f32],
    bias: &[f32],
    mask: &[bool],
    e: usize,
) -> Vec<f32> {
    let m = bias.len();
    assert_eq!(q.len(), e, "q must be [e]");
    assert_eq!(keys.len(), m * e, "keys must be [m, e]");
    assert_eq!(values.len(), m * e, "values must be [m, e]");
    assert_eq!(mask.len(), m, "mask must be [m]");
    let q_sum: f32 = q.iter().sum();
    let scale = 1.0 / (e as f32).sqrt();
    let logits: Vec<f32> = (0..m)
        .map(|j| {
            let dot: f32 = q
                .iter()
                .zip(&keys[j * e..(j + 1) * e])
                .map(|(a, b)| a * b)
                .sum();
            (dot + bias[j] * q_sum) * scale
        })
        .collect();
    let max = (0..m)
        .filter(|&j| mask[j])
        .map(|j| logits[j])
        .fold(f32::NEG_INFINITY, f32::max);
    let mut out = vec![0.0f32; e];
    if max == f32::NEG_INFINITY {
        return out;
    }
    let weights: Vec<f32> = (0..m)
        .map(|j| {
            if mask[j] {
                (logits[j] - max).exp()
            } else {
                0.0
            }
        })
        .collect();
    let total: f32 = weights.iter().sum();
    for j in (0..m).filter(|&j| mask[j]) {
        let w = weights[j] / total;
        for (o, &v) in out.iter_mut().zip(&values[j * e..(j + 1) * e]) {
            *o += w * v;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weighted_attention_is_attention_over_keys_plus_unprojected_bias_rows() {
        // The plain-loop definition: K' = K + K_b with K_b's row j = bias_j repeated.
        let (e, m) = (3, 4);
        let q = [0.5, -1.0, 2.0];
        let keys = [
            0.1, 0.2, 0.3, -0.4, 0.5, 0.0, 1.0, 1.0, -1.0, 0.3, -0.2, 0.7,
        ];
        let values = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 2.0, 2.0, 2.0];
        let bias = [0.6, 0.4, 0.5, 0.5]; // two candidate probabilities, two context rows (1/H)
        let mask = [true; 4];
        let got = weighted_attention(&q, &keys, &values, &bias, &mask, e);
        let logits: Vec<f32> = (0..m)
            .map(|j| {
                (0..e)
                    .map(|i| q[i] * (keys[j * e + i] + bias[j]))
                    .sum::<f32>()
                    / (e as f32).sqrt()
            })
            .collect();
        let z: f32 = logits.iter().map(|l| l.exp()).sum();
        for i in 0..e {
            let want: f32 = (0..m)
                .map(|j| logits[j].exp() / z * values[j * e + i])
                .sum();
            assert!((got[i] - want).abs() < 1e-6, "{i}: {} vs {want}", got[i]);
        }
    }

    #[test]
    fn masked_keys_change_nothing() {
        let e = 2;
        let q = [1.0, 0.5];
        let mut keys = vec![0.2, 0.1, 0.3, 0.4, 9.0, 9.0];
        let mut values = vec![1.0, 2.0, 3.0, 4.0, 100.0, 100.0];
        let mut bias = vec![0.5, 0.5, 7.0];
        let mask = [true, true, false];
        let a = weighted_attention(&q, &keys, &values, &bias, &mask, e);
        keys[4] = -50.0;
        values[5] = -1e6;
        bias[2] = 1e3;
        assert_eq!(a, weighted_attention(&q, &keys, &values, &bias, &mask, e));
        let two = weighted_attention(&q, &keys[..4], &values[..4], &bias[..2], &mask[..2], e);
        assert_eq!(a, two);
        assert_eq!(
            weighted_attention(&q, &keys, &values, &bias, &[false; 3], e),
            vec![0.0, 0.0]
        );
    }

    #[test]
    fn linear_by_hand() {
        // x = [[1, 2]], W = [[1, -1, 0], [2, 0, 1]], b = [0.5, 0, -3]
        let y = linear(
            &[1.0, 2.0],
            1,
            2,
            &[1.0, -1.0, 0.0, 2.0, 0.0, 1.0],
            &[0.5, 0.0, -3.0],
            3,
            Activation::Identity,
        );
        assert_eq!(y, vec![5.5, -1.0, -1.0]);
        let y = linear(
            &[1.0, 2.0],
            1,
            2,
            &[1.0, -1.0, 0.0, 2.0, 0.0, 1.0],
            &[0.5, 0.0, -3.0],
            3,
            Activation::Relu,
        );
        assert_eq!(y, vec![5.5, 0.0, 0.0]);
    }

    #[test]
    fn linear_with_no_rows_is_empty() {
        assert!(linear(&[], 0, 4, &[0.0; 8], &[0.0; 2], 2, Activation::Relu).is_empty());
    }
}
