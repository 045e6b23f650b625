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
            let want = linear(&x, rows, in_dim, &w, &b, out_dim, activation);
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
    let want = linear(&x, rows, in_dim, &w, &b, out_dim, Activation::Relu);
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
