//! The whole model on the GPU backend against the CPU backend, by the parity rules
//! (core's comparator, near-ties counted); the buffer pool over a long run; device
//! loss. On lavapipe in `cargo xtask test`; under `CI=true` a missing adapter fails.

mod common;

use std::sync::Arc;

use common::{gpu, gpu_backend};
use prospect_core::model::compare::{Tolerances, compare};
use prospect_core::model::config::ModelConfig;
use prospect_core::model::{Mode, Model, PredictError, Weights, block_on};
use prospect_core::scenario::Scenario;
use prospect_wgsl_kernels::{GpuBackend, GpuContext, GpuError};

fn test_shard() -> Vec<Scenario> {
    prospect_data::shard::read_shard(&common::root().join("data/test/sumo-berlin-test-200.shard")).unwrap()
}

fn demo() -> Vec<Scenario> {
    prospect_data::files::read_scenarios(&common::root().join("data/demo")).unwrap()
}

#[test]
fn gpu_equals_cpu_on_the_shipped_sets() {
    let Some(backend) = gpu_backend() else { return };
    let adapter = backend.context().describe();
    let weights_of = |file: &str| {
        Weights::from_safetensors(&std::fs::read(common::root().join(format!("weights/{file}.safetensors"))).unwrap()).unwrap()
    };
    let joint = weights_of("joint");
    let gpu = Model::new(backend, &joint).unwrap();
    let cpu = Model::on_cpu(&joint);
    for (set, scenarios) in [("test shard", test_shard()), ("demo set", demo())] {
        for mode in [Mode::Joint, Mode::Marginal] {
            let want = cpu.predict_many(&scenarios, mode, 2).unwrap();
            let refs: Vec<&Scenario> = scenarios.iter().collect();
            let got = block_on(gpu.predict_batch(&refs, mode)).unwrap();
            let result = compare(&want, &got, &Tolerances::default());
            eprintln!("joint, {} mode, {set}, on {adapter}: {}", mode.name(), result.summary());
            assert!(result.passed(), "{}", result.summary());
            assert!(result.agreed * 10 >= result.scenarios * 9, "most scenes agree outright: {}", result.summary());
        }
    }
    // The ablation file too (no candidates in K/V), with the final selection that
    // respects the junction's rule: it reads the targets of the GPU's candidates.
    let mut ablation = weights_of("joint-no-candidates");
    ablation.config.selection.respect_right_of_way = true;
    let Some(backend) = gpu_backend() else { return };
    let gpu = Model::new(backend, &ablation).unwrap();
    let scenarios = demo();
    let refs: Vec<&Scenario> = scenarios.iter().collect();
    let result = compare(
        &Model::on_cpu(&ablation).predict_many(&scenarios, Mode::Joint, 1).unwrap(),
        &block_on(gpu.predict_batch(&refs, Mode::Joint)).unwrap(),
        &Tolerances::default(),
    );
    assert!(result.passed(), "ablation: {}", result.summary());
}

/// A small model: the same code paths, a fraction of the work per call.
fn tiny() -> ModelConfig {
    let mut c = ModelConfig {
        hidden: 8,
        m: 8,
        n: 4,
        ..ModelConfig::default()
    };
    c.features.max_polylines = 8;
    c.features.targets.count = 60;
    c
}

#[test]
fn the_buffer_pool_stops_growing_over_a_thousand_calls() {
    let Some(backend) = gpu_backend() else { return };
    let model = Model::new(backend, &Weights::random(&tiny(), 4)).unwrap();
    let scenarios = demo();
    let call = |i: usize| block_on(model.predict(&scenarios[i % scenarios.len()], Mode::Joint)).unwrap();
    for i in 0..20 {
        call(i);
    }
    let warm = model.backend().pool_stats();
    for i in 0..1000 {
        let p = call(i);
        assert_eq!(p.pairs.len(), 6);
    }
    let after = model.backend().pool_stats();
    eprintln!("pool after warm-up {warm:?}, after 1,000 calls {after:?}");
    assert_eq!(after, warm, "the pool grew after warm-up");
    assert_eq!(model.backend().pending_dispatches(), 0, "every forward ends in its readback");
}

#[test]
fn device_loss_is_a_typed_error_and_a_new_device_works() {
    if gpu().is_none() {
        return;
    }
    let weights = Weights::random(&tiny(), 5);
    let scenarios = demo();
    let ctx = Arc::new(GpuContext::new_blocking().unwrap());
    let model = Model::new(GpuBackend::new(ctx.clone()).unwrap(), &weights).unwrap();
    block_on(model.predict(&scenarios[0], Mode::Joint)).unwrap();
    ctx.device.destroy();
    let err = block_on(model.predict(&scenarios[1], Mode::Joint)).unwrap_err();
    let PredictError::Backend { backend, source } = &err else {
        panic!("expected a backend error, got {err}");
    };
    assert_eq!(*backend, "gpu");
    let gpu_error = source.downcast_ref::<GpuError>().expect("a GpuError");
    assert!(matches!(gpu_error, GpuError::DeviceLost(_) | GpuError::Readback(_) | GpuError::Validation(_)), "{gpu_error}");
    eprintln!("after destroy(): {err}");
    // Every later call fails the same way, and a fresh device works.
    assert!(block_on(model.predict(&scenarios[2], Mode::Joint)).is_err());
    let fresh = Model::new(GpuBackend::new(Arc::new(GpuContext::new_blocking().unwrap())).unwrap(), &weights).unwrap();
    let p = block_on(fresh.predict(&scenarios[1], Mode::Joint)).unwrap();
    assert_eq!(p.pairs.len(), 6);
}
