//! The ops of the forward pass over row-major `f32` slices: what each computes is
//! defined here, in plain loops. The CPU backend calls them; the GPU kernels in
//! `prospect-wgsl-kernels` are tested against them op by op.
//!
//! Functions return a shape error instead of panicking when their slices disagree
//! with the dimensions they are given ([`ShapeError`]).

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

/// Slices that do not match the dimensions an op was given.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{op}: {what} has {got} values, expected {expected}")]
pub struct ShapeError {
    pub op: &'static str,
    pub what: &'static str,
    pub got: usize,
    pub expected: usize,
}

pub(crate) fn check(op: &'static str, what: &'static str, got: usize, expected: usize) -> Result<(), ShapeError> {
    if got == expected {
        Ok(())
    } else {
        Err(ShapeError { op, what, got, expected })
    }
}

/// Layer-norm ε (burn's default, docs/weights.md).
pub const LN_EPS: f32 = 1e-5;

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
) -> Result<Vec<f32>, ShapeError> {
    check("linear", "x", x.len(), rows * in_dim)?;
    check("linear", "weight", weight.len(), in_dim * out_dim)?;
    check("linear", "bias", bias.len(), out_dim)?;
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
    Ok(y)
}

/// `y += x · W` for `x` `[rows, in_dim]`, `W` `[in_dim, out_dim]`, `y` `[rows, out_dim]`
/// (the callers check the shapes).
///
/// Tiles of 4 rows × 16 columns are accumulated in fixed-size arrays the compiler keeps
/// in vector registers (SSE2, AVX2 or wasm `simd128`), so every weight load serves four
/// rows and every accumulator stays out of memory until the tile is done; layers with
/// fewer than 8 outputs (the heads' logits) run as dot products instead. On x86-64 a
/// copy compiled for AVX2 + FMA is picked at run time. Sums are in `k` order within a
/// tile; the result differs from [`linear`] only in the last bits.
pub fn matmul_acc(x: &[f32], in_dim: usize, w: &[f32], out_dim: usize, y: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU supports the features the copy is compiled for.
            unsafe { matmul_acc_avx2(x, in_dim, w, out_dim, y) };
            return;
        }
    }
    matmul_acc_portable::<false>(x, in_dim, w, out_dim, y);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn matmul_acc_avx2(x: &[f32], in_dim: usize, w: &[f32], out_dim: usize, y: &mut [f32]) {
    matmul_acc_portable::<true>(x, in_dim, w, out_dim, y);
}

const TILE_ROWS: usize = 4;
const TILE_COLS: usize = 16;

/// `acc + a · b`, fused where the target has FMA (`mul_add` without it is a libm call).
#[inline(always)]
fn madd<const FMA: bool>(a: f32, b: f32, acc: f32) -> f32 {
    if FMA { a.mul_add(b, acc) } else { acc + a * b }
}

#[inline(always)]
fn matmul_acc_portable<const FMA: bool>(x: &[f32], in_dim: usize, w: &[f32], out_dim: usize, y: &mut [f32]) {
    if in_dim == 0 || out_dim == 0 {
        return;
    }
    let rows = y.len() / out_dim;
    if out_dim < 8 {
        for o in 0..out_dim {
            let column: Vec<f32> = (0..in_dim).map(|k| w[k * out_dim + o]).collect();
            for r in 0..rows {
                y[r * out_dim + o] += dot::<FMA>(&x[r * in_dim..(r + 1) * in_dim], &column);
            }
        }
        return;
    }
    let full = rows / TILE_ROWS * TILE_ROWS;
    for r0 in (0..full).step_by(TILE_ROWS) {
        tile_rows::<TILE_ROWS, FMA>(x, in_dim, w, out_dim, y, r0);
    }
    for r0 in full..rows {
        tile_rows::<1, FMA>(x, in_dim, w, out_dim, y, r0);
    }
}

/// Rows `r0..r0 + R` of `y += x · W`.
#[inline(always)]
fn tile_rows<const R: usize, const FMA: bool>(x: &[f32], in_dim: usize, w: &[f32], out_dim: usize, y: &mut [f32], r0: usize) {
    let xs: [&[f32]; R] = std::array::from_fn(|r| &x[(r0 + r) * in_dim..(r0 + r + 1) * in_dim]);
    let full = out_dim / TILE_COLS * TILE_COLS;
    for c0 in (0..full).step_by(TILE_COLS) {
        let mut acc = [[0.0f32; TILE_COLS]; R];
        for k in 0..in_dim {
            let wk: &[f32; TILE_COLS] = w[k * out_dim + c0..k * out_dim + c0 + TILE_COLS]
                .try_into()
                .expect("a tile of TILE_COLS columns");
            for r in 0..R {
                let xv = xs[r][k];
                for c in 0..TILE_COLS {
                    acc[r][c] = madd::<FMA>(xv, wk[c], acc[r][c]);
                }
            }
        }
        for (r, a) in acc.iter().enumerate() {
            let out = &mut y[(r0 + r) * out_dim + c0..(r0 + r) * out_dim + c0 + TILE_COLS];
            for (o, v) in out.iter_mut().zip(a) {
                *o += v;
            }
        }
    }
    if full < out_dim {
        for (r, xr) in xs.iter().enumerate() {
            let out = &mut y[(r0 + r) * out_dim..(r0 + r + 1) * out_dim];
            for (k, &xv) in xr.iter().enumerate() {
                for c in full..out_dim {
                    out[c] = madd::<FMA>(xv, w[k * out_dim + c], out[c]);
                }
            }
        }
    }
}

/// `a · b` with eight partial sums.
#[inline(always)]
fn dot<const FMA: bool>(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = ca.remainder().iter().zip(cb.remainder()).map(|(x, y)| x * y).sum();
    for (x, y) in ca.zip(cb) {
        for i in 0..8 {
            acc[i] = madd::<FMA>(x[i], y[i], acc[i]);
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// Layer norm of every row of `x` (`[rows, d]`) in place: `(x − mean)/√(var + ε)·γ + β`,
/// biased variance; then ReLU when `relu`.
pub fn layer_norm(x: &mut [f32], gamma: &[f32], beta: &[f32], relu: bool) {
    let d = gamma.len();
    if d == 0 {
        return;
    }
    for row in x.chunks_exact_mut(d) {
        let mean = sum8(row, |v| v) / d as f32;
        let var = sum8(row, |v| (v - mean) * (v - mean)) / d as f32;
        let inv = 1.0 / (var + LN_EPS).sqrt();
        for ((v, &g), &b) in row.iter_mut().zip(gamma).zip(beta) {
            let n = (*v - mean) * inv * g + b;
            *v = if relu { n.max(0.0) } else { n };
        }
    }
}

/// `Σ f(v)` in eight interleaved partial sums (vectorisable, unlike a sum in order).
#[inline(always)]
fn sum8(values: &[f32], f: impl Fn(f32) -> f32) -> f32 {
    let mut acc = [0.0f32; 8];
    let chunks = values.chunks_exact(8);
    let tail: f32 = chunks.remainder().iter().map(|&v| f(v)).sum();
    for c in chunks {
        for i in 0..8 {
            acc[i] += f(c[i]);
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// Softmax, stable (the maximum is subtracted first). Empty in, empty out.
pub fn softmax(logits: &[f32]) -> Vec<f32> {
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let exp: Vec<f32> = logits.iter().map(|&l| (l - max).exp()).collect();
    let sum: f32 = exp.iter().sum();
    exp.into_iter().map(|e| e / sum).collect()
}

/// Log-softmax over the entries where `mask` is true; −∞ elsewhere (and everywhere
/// when nothing is unmasked).
pub fn masked_log_softmax(logits: &[f32], mask: &[bool]) -> Vec<f32> {
    let max = logits
        .iter()
        .zip(mask)
        .filter(|(_, m)| **m)
        .map(|(&l, _)| l)
        .fold(f32::NEG_INFINITY, f32::max);
    if max == f32::NEG_INFINITY {
        return vec![f32::NEG_INFINITY; logits.len()];
    }
    let sum: f32 = logits
        .iter()
        .zip(mask)
        .filter(|(_, m)| **m)
        .map(|(&l, _)| (l - max).exp())
        .sum();
    let log_sum = max + sum.ln();
    logits
        .iter()
        .zip(mask)
        .map(|(&l, &m)| if m { l - log_sum } else { f32::NEG_INFINITY })
        .collect()
}

/// Element-wise max over the rows of `x` (`[rows, d]`) whose `mask` is true; zero
/// when none is (a polyline without vectors pools to zero).
pub fn masked_max_pool(x: &[f32], mask: &[bool], d: usize) -> Vec<f32> {
    let mut out = vec![f32::NEG_INFINITY; d];
    let mut any = false;
    for (row, _) in x.chunks_exact(d.max(1)).zip(mask).filter(|(_, m)| **m) {
        any = true;
        for (o, &v) in out.iter_mut().zip(row) {
            *o = o.max(v);
        }
    }
    if !any {
        out.fill(0.0);
    }
    out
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
) -> Result<Vec<f32>, ShapeError> {
    let m = bias.len();
    check("weighted_attention", "q", q.len(), e)?;
    check("weighted_attention", "keys", keys.len(), m * e)?;
    check("weighted_attention", "values", values.len(), m * e)?;
    check("weighted_attention", "mask", mask.len(), m)?;
    let q_sum: f32 = q.iter().sum();
    let scale = 1.0 / (e as f32).sqrt();
    let logits: Vec<f32> = (0..m)
        .map(|j| {
            let dot: f32 = q.iter().zip(&keys[j * e..(j + 1) * e]).map(|(a, b)| a * b).sum();
            (dot + bias[j] * q_sum) * scale
        })
        .collect();
    let max = (0..m).filter(|&j| mask[j]).map(|j| logits[j]).fold(f32::NEG_INFINITY, f32::max);
    let mut out = vec![0.0f32; e];
    if max == f32::NEG_INFINITY {
        return Ok(out);
    }
    let weights: Vec<f32> = (0..m)
        .map(|j| if mask[j] { (logits[j] - max).exp() } else { 0.0 })
        .collect();
    let total: f32 = weights.iter().sum();
    for j in (0..m).filter(|&j| mask[j]) {
        let w = weights[j] / total;
        for (o, &v) in out.iter_mut().zip(&values[j * e..(j + 1) * e]) {
            *o += w * v;
        }
    }
    Ok(out)
}

/// The logistic function, its argument clamped to ±30 (exp cannot overflow).
#[inline]
pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x.clamp(-30.0, 30.0)).exp())
}

/// One GRU step for `rows` sequences at once (burn's `Gru`, `reset_after = true`):
/// `z = σ(x W_z + b_z + h W'_z + b'_z)`, `r = σ(…)`, `n = tanh(x W_n + b_n + r ⊙ (h W'_n + b'_n))`,
/// `h ← (1 − z) ⊙ n + z ⊙ h`. `x` `[rows, in]`, `h` `[rows, d]` updated in place;
/// `gates` = (update, reset, new), each (input transform, hidden transform) as
/// (weight, bias) with weights `[in, d]` and `[d, d]`.
pub fn gru_step(x: &[f32], in_dim: usize, h: &mut [f32], d: usize, gates: [GruGate<'_>; 3]) {
    let rows = if d == 0 { 0 } else { h.len() / d };
    let affine = |input: &[f32], width: usize, (w, b): (&[f32], &[f32])| -> Vec<f32> {
        let mut y: Vec<f32> = b.iter().copied().cycle().take(rows * d).collect();
        matmul_acc(input, width, w, d, &mut y);
        y
    };
    let [update, reset, new] = gates;
    let mut z = affine(x, in_dim, update.input);
    for (v, hv) in z.iter_mut().zip(affine(h, d, update.hidden)) {
        *v = sigmoid(*v + hv);
    }
    let mut r = affine(x, in_dim, reset.input);
    for (v, hv) in r.iter_mut().zip(affine(h, d, reset.hidden)) {
        *v = sigmoid(*v + hv);
    }
    let mut n = affine(x, in_dim, new.input);
    for ((v, hv), rv) in n.iter_mut().zip(affine(h, d, new.hidden)).zip(&r) {
        *v = (*v + rv * hv).tanh();
    }
    for ((hv, nv), zv) in h.iter_mut().zip(&n).zip(&z) {
        *hv = nv * (1.0 - zv) + zv * *hv;
    }
}

/// One GRU gate's (input, hidden) transforms, each as (weight, bias).
#[derive(Clone, Copy)]
pub struct GruGate<'a> {
    pub input: (&'a [f32], &'a [f32]),
    pub hidden: (&'a [f32], &'a [f32]),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weighted_attention_is_attention_over_keys_plus_unprojected_bias_rows() {
        // The plain-loop definition: K' = K + K_b with K_b's row j = bias_j repeated.
        let (e, m) = (3, 4);
        let q = [0.5, -1.0, 2.0];
        let keys = [0.1, 0.2, 0.3, -0.4, 0.5, 0.0, 1.0, 1.0, -1.0, 0.3, -0.2, 0.7];
        let values = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 2.0, 2.0, 2.0];
        let bias = [0.6, 0.4, 0.5, 0.5]; // two candidate probabilities, two context rows (1/H)
        let mask = [true; 4];
        let got = weighted_attention(&q, &keys, &values, &bias, &mask, e).unwrap();
        let logits: Vec<f32> = (0..m)
            .map(|j| (0..e).map(|i| q[i] * (keys[j * e + i] + bias[j])).sum::<f32>() / (e as f32).sqrt())
            .collect();
        let z: f32 = logits.iter().map(|l| l.exp()).sum();
        for i in 0..e {
            let want: f32 = (0..m).map(|j| logits[j].exp() / z * values[j * e + i]).sum();
            assert!((got[i] - want).abs() < 1e-6, "{i}: {} vs {want}", got[i]);
        }
    }

    #[test]
    fn masked_keys_change_nothing_and_all_masked_gives_zero() {
        let e = 2;
        let q = [1.0, 0.5];
        let mut keys = vec![0.2, 0.1, 0.3, 0.4, 9.0, 9.0];
        let mut values = vec![1.0, 2.0, 3.0, 4.0, 100.0, 100.0];
        let mut bias = vec![0.5, 0.5, 7.0];
        let mask = [true, true, false];
        let a = weighted_attention(&q, &keys, &values, &bias, &mask, e).unwrap();
        keys[4] = -50.0;
        values[5] = -1e6;
        bias[2] = 1e3;
        assert_eq!(a, weighted_attention(&q, &keys, &values, &bias, &mask, e).unwrap());
        let two = weighted_attention(&q, &keys[..4], &values[..4], &bias[..2], &mask[..2], e).unwrap();
        assert_eq!(a, two);
        assert_eq!(weighted_attention(&q, &keys, &values, &bias, &[false; 3], e).unwrap(), vec![0.0, 0.0]);
        let e = weighted_attention(&q, &keys, &values, &bias, &[true; 2], 2).unwrap_err();
        assert_eq!(e.what, "mask");
    }

    #[test]
    fn linear_by_hand() {
        // x = [[1, 2]], W = [[1, -1, 0], [2, 0, 1]], b = [0.5, 0, -3]
        let w = [1.0, -1.0, 0.0, 2.0, 0.0, 1.0];
        let y = linear(&[1.0, 2.0], 1, 2, &w, &[0.5, 0.0, -3.0], 3, Activation::Identity).unwrap();
        assert_eq!(y, vec![5.5, -1.0, -1.0]);
        let y = linear(&[1.0, 2.0], 1, 2, &w, &[0.5, 0.0, -3.0], 3, Activation::Relu).unwrap();
        assert_eq!(y, vec![5.5, 0.0, 0.0]);
        assert!(linear(&[1.0], 1, 2, &w, &[0.0; 3], 3, Activation::Relu).is_err());
    }

    #[test]
    fn linear_with_no_rows_is_empty() {
        assert!(linear(&[], 0, 4, &[0.0; 8], &[0.0; 2], 2, Activation::Relu).unwrap().is_empty());
    }

    #[test]
    fn matmul_equals_the_plain_loop_on_awkward_shapes() {
        let mut seed = 1u32;
        let mut next = move || {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (seed >> 8) as f32 / (1u32 << 24) as f32 - 0.5
        };
        for (rows, i, o) in [(0, 3, 4), (1, 1, 1), (3, 0, 5), (5, 7, 3), (4, 13, 64), (7, 129, 65), (13, 2, 160)] {
            let x: Vec<f32> = (0..rows * i).map(|_| next()).collect();
            let w: Vec<f32> = (0..i * o).map(|_| next()).collect();
            let b: Vec<f32> = (0..o).map(|_| next()).collect();
            let want = linear(&x, rows, i, &w, &b, o, Activation::Identity).unwrap();
            let mut got: Vec<f32> = b.iter().copied().cycle().take(rows * o).collect();
            matmul_acc(&x, i, &w, o, &mut got);
            for (g, w) in got.iter().zip(&want) {
                assert!((g - w).abs() <= 1e-5 * (1.0 + i as f32), "{rows}×{i}×{o}: {g} vs {w}");
            }
        }
    }

    #[test]
    fn layer_norm_pool_and_softmaxes_by_hand() {
        let mut x = vec![1.0, 3.0, -2.0, -2.0];
        layer_norm(&mut x, &[1.0, 2.0], &[0.0, 1.0], false);
        let s = 1.0 / (1.0f32 + LN_EPS).sqrt();
        assert!((x[0] + s).abs() < 1e-6 && (x[1] - (2.0 * s + 1.0)).abs() < 1e-6, "{x:?}");
        assert_eq!(x[2], 0.0);
        assert_eq!(x[3], 1.0, "a constant row normalises to β");
        let pool = masked_max_pool(&[1.0, -5.0, 9.0, 9.0, 2.0, 0.0], &[true, false, true], 2);
        assert_eq!(pool, vec![2.0, 0.0]);
        assert_eq!(masked_max_pool(&[1.0, 2.0], &[false], 2), vec![0.0, 0.0]);
        let l = masked_log_softmax(&[0.0, 5.0, 0.0], &[true, false, true]);
        assert!((l[0] - 0.5f32.ln()).abs() < 1e-6 && l[1] == f32::NEG_INFINITY);
        assert!(masked_log_softmax(&[1.0], &[false])[0] == f32::NEG_INFINITY);
        assert!(softmax(&[]).is_empty());
        let p = softmax(&[0.0, 2f32.ln()]);
        assert!((p[0] - 1.0 / 3.0).abs() < 1e-6);
    }

    #[test]
    fn gru_step_by_hand() {
        // d = 1, in = 1: z = σ(0) = ½, r = σ(0) = ½, n = tanh(1 + ½·(2·h + 1)) from h = 1.
        let gate = |wi: &'static [f32], bi: &'static [f32], wh: &'static [f32], bh: &'static [f32]| GruGate {
            input: (wi, bi),
            hidden: (wh, bh),
        };
        let update = gate(&[0.0], &[0.0], &[0.0], &[0.0]);
        let reset = update;
        let new = gate(&[1.0], &[0.0], &[2.0], &[1.0]);
        let mut h = [1.0f32];
        gru_step(&[1.0], 1, &mut h, 1, [update, reset, new]);
        let n = (1.0f32 + 0.5 * 3.0).tanh();
        assert!((h[0] - (0.5 * n + 0.5)).abs() < 1e-6, "{h:?}");
    }
}
