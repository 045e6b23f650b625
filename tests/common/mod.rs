//! Shared helpers of the integration tests.

#![allow(dead_code)]

use prospect_wgsl_kernels::GpuContext;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::OnceLock;

/// True when running under CI (`CI=true`, as `cargo xtask test` and `.ci/run` set it).
pub fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true" || v == "1")
}

/// The shared GPU context of this test binary.
///
/// Without an adapter, a test **fails** under `CI=true` (a missing GPU must never pass
/// as green) and is skipped with a note otherwise.
pub fn gpu() -> Option<&'static GpuContext> {
    static CONTEXT: OnceLock<Result<GpuContext, String>> = OnceLock::new();
    let context = CONTEXT.get_or_init(|| {
        let ctx = GpuContext::new_blocking().map_err(|e| e.to_string());
        if let Ok(ctx) = &ctx {
            eprintln!("GPU adapter: {}", ctx.describe());
        }
        ctx
    });
    match context {
        Ok(ctx) => Some(ctx),
        Err(e) if in_ci() => panic!("CI=true but no GPU adapter is available: {e}"),
        Err(e) => {
            eprintln!("skipping GPU test (no adapter, CI not set): {e}");
            None
        }
    }
}

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// `n` values uniform in [-1, 1).
pub fn random_vec(rng: &mut ChaCha8Rng, n: usize) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect()
}

/// Asserts `|got − want| ≤ atol + rtol·|want|` element-wise, naming the first offender.
pub fn assert_close(op: &str, got: &[f32], want: &[f32], atol: f32, rtol: f32) {
    assert_eq!(got.len(), want.len(), "{op}: length differs");
    for (i, (&g, &w)) in got.iter().zip(want).enumerate() {
        let tol = atol + rtol * w.abs();
        assert!(
            (g - w).abs() <= tol && g.is_finite() == w.is_finite(),
            "{op}: element {i} is {g}, the CPU reference says {w} (tolerance {tol})"
        );
    }
}
