//! Every GPU kernel against its CPU reference, on random inputs of awkward sizes:
//! empty, 1, primes, and sizes that are not multiples of the workgroup size.
//!
//! Runs on any wgpu adapter; `cargo xtask test` runs it on lavapipe (software Vulkan).
//! Under `CI=true` a missing adapter fails the test instead of skipping it.

mod common;

use common::{assert_close, gpu, random_vec, rng};
use prospect_core::cpu::ops::{Activation, linear};
use prospect_wgsl_kernels::ops::linear::{Linear, LinearParams};

/// Per-op tolerance: both sides accumulate in f32 in the same order; the GPU may fuse
/// multiply-adds, which moves the last bits.
const LINEAR_ATOL: f32 = 1e-5;
const LINEAR_RTOL: f32 = 1e-5;

#[test]
fn linear_matches_cpu_reference() {
    let Some(ctx) = gpu() else { return };
    let kernel = Linear::new(ctx);
    let mut r = rng(7);
    // (rows, in, out): empty, one, primes, around the 64-wide workgroup.
    let shapes = [
        (0, 4, 3),
        (3, 4, 0),
        (1, 1, 1),
        (1, 0, 5),
        (2, 3, 5),
        (7, 13, 1),
        (13, 7, 63),
        (17, 64, 64),
        (31, 65, 67),
        (64, 129, 65),
        (67, 31, 130),
        (257, 16, 7),
    ];
    for (case, &(rows, in_dim, out_dim)) in shapes.iter().enumerate() {
        for activation in [Activation::Identity, Activation::Relu] {
            let x = random_vec(&mut r, rows * in_dim);
            let w = random_vec(&mut r, in_dim * out_dim);
            let b = random_vec(&mut r, out_dim);
            let want = linear(&x, rows, in_dim, &w, &b, out_dim, activation).unwrap();
            let params = LinearParams::upload(ctx, &w, &b, in_dim, out_dim).unwrap();
            let got = pollster::block_on(kernel.run(ctx, &x, rows, &params, activation)).unwrap();
            let op = format!("linear case {case} ({rows}×{in_dim} → {out_dim}, {activation:?})");
            assert_close(
                &op,
                &got,
                &want,
                LINEAR_ATOL * (1 + in_dim) as f32,
                LINEAR_RTOL,
            );
        }
    }
}

#[test]
fn linear_covers_rows_beyond_one_dispatch_dimension() {
    let Some(ctx) = gpu() else { return };
    let kernel = Linear::new(ctx);
    let mut r = rng(11);
    let (rows, in_dim, out_dim) = (65_537 + 12, 3, 2);
    let x = random_vec(&mut r, rows * in_dim);
    let w = random_vec(&mut r, in_dim * out_dim);
    let b = random_vec(&mut r, out_dim);
    let want = linear(&x, rows, in_dim, &w, &b, out_dim, Activation::Relu).unwrap();
    let params = LinearParams::upload(ctx, &w, &b, in_dim, out_dim).unwrap();
    let got = pollster::block_on(kernel.run(ctx, &x, rows, &params, Activation::Relu)).unwrap();
    assert_close(
        "linear (many rows)",
        &got,
        &want,
        4.0 * LINEAR_ATOL,
        LINEAR_RTOL,
    );
}

#[test]
fn linear_rejects_mismatched_shapes() {
    let Some(ctx) = gpu() else { return };
    assert!(LinearParams::upload(ctx, &[0.0; 5], &[0.0; 2], 3, 2).is_err());
    let params = LinearParams::upload(ctx, &[0.0; 6], &[0.0; 2], 3, 2).unwrap();
    let e =
        pollster::block_on(Linear::new(ctx).run(ctx, &[0.0; 7], 2, &params, Activation::Identity))
            .unwrap_err();
    assert!(e.to_string().contains("expected 2×3"), "{e}");
}

/// Weighted attention: logits and softmax in f32 on both sides; exp differs in the last
/// bits between implementations.
const ATTENTION_ATOL: f32 = 2e-5;
const ATTENTION_RTOL: f32 = 1e-4;

#[test]
fn weighted_attention_matches_cpu_reference() {
    use prospect_core::cpu::ops::weighted_attention;
    use prospect_wgsl_kernels::ops::weighted_attention::WeightedAttention;
    let Some(ctx) = gpu() else { return };
    let kernel = WeightedAttention::new(ctx);
    let mut r = rng(13);
    // (batch, keys, dim): empty, one, primes, around the workgroup, N = 16 + context rows.
    for &(batch, m, e) in &[
        (0, 3, 4),
        (1, 1, 1),
        (2, 0, 5),
        (3, 7, 13),
        (5, 17, 64),
        (2, 80, 65),
        (7, 31, 129),
    ] {
        let q = random_vec(&mut r, batch * e);
        let keys = random_vec(&mut r, batch * m * e);
        let values = random_vec(&mut r, batch * m * e);
        let bias: Vec<f32> = random_vec(&mut r, batch * m)
            .iter()
            .map(|v| v.abs())
            .collect();
        let mask: Vec<bool> = (0..batch * m).map(|i| (i * 7 + 3) % 5 != 0).collect();
        let want: Vec<f32> = (0..batch)
            .flat_map(|b| {
                weighted_attention(
                    &q[b * e..(b + 1) * e],
                    &keys[b * m * e..(b + 1) * m * e],
                    &values[b * m * e..(b + 1) * m * e],
                    &bias[b * m..(b + 1) * m],
                    &mask[b * m..(b + 1) * m],
                    e,
                )
                .unwrap()
            })
            .collect();
        let got =
            pollster::block_on(kernel.run(ctx, &q, &keys, &values, &bias, &mask, batch, m, e))
                .unwrap();
        assert_close(
            &format!("weighted_attention ({batch}×{m}×{e})"),
            &got,
            &want,
            ATTENTION_ATOL,
            ATTENTION_RTOL,
        );
    }
}
