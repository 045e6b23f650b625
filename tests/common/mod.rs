//! Shared helpers of the integration tests.

#![allow(dead_code)]

use prospect_wgsl_kernels::{GpuBackend, GpuContext};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::{Arc, OnceLock};

/// True when running under CI (`CI=true`, as `cargo xtask test` and `.ci/run` set it).
pub fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true" || v == "1")
}

/// The shared GPU device of this test binary.
///
/// Without an adapter, a test **fails** under `CI=true` (a missing GPU must never pass
/// as green) and is skipped with a note otherwise.
pub fn gpu() -> Option<Arc<GpuContext>> {
    static CONTEXT: OnceLock<Result<Arc<GpuContext>, String>> = OnceLock::new();
    let context = CONTEXT.get_or_init(|| {
        let ctx = GpuContext::new_blocking().map_err(|e| e.to_string());
        if let Ok(ctx) = &ctx {
            eprintln!("GPU adapter: {}", ctx.describe());
        }
        ctx.map(Arc::new)
    });
    match context {
        Ok(ctx) => Some(ctx.clone()),
        Err(e) if in_ci() => panic!("CI=true but no GPU adapter is available: {e}"),
        Err(e) => {
            eprintln!("skipping GPU test (no adapter, CI not set): {e}");
            None
        }
    }
}

/// A GPU backend on the shared device.
pub fn gpu_backend() -> Option<GpuBackend> {
    gpu().map(|ctx| GpuBackend::new(ctx).expect("a backend on a working device"))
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
        let same_infinity = g.is_infinite() && g == w;
        assert!(
            same_infinity || ((g - w).abs() <= tol && g.is_finite() == w.is_finite()),
            "{op}: element {i} is {g}, the CPU reference says {w} (tolerance {tol})"
        );
    }
}

/// The largest |got − want| / (1 + |want|) over finite elements (for reports).
pub fn worst(got: &[f32], want: &[f32]) -> f32 {
    got.iter()
        .zip(want)
        .filter(|(g, w)| g.is_finite() && w.is_finite())
        .map(|(g, w)| (g - w).abs() / (1.0 + w.abs()))
        .fold(0.0, f32::max)
}

pub fn root() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}
