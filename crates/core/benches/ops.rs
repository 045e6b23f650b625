//! The CPU backend's main ops at the default config's shapes (docs/perf.md):
//! `cargo bench -p prospect-core --bench ops`.

use prospect_core::features::VECTOR_FEATURES;
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use prospect_core::cpu::ops::{layer_norm, matmul_acc};
use prospect_core::cpu::{CpuBackend, CpuParams, CpuTensor};
use prospect_core::model::backend::{Backend, CandidateSet, SubgraphInput};
use prospect_core::model::config::ModelConfig;
use prospect_core::model::{Mode, Model, Weights, block_on};
use prospect_core::scenario::FUTURE_STEPS;
use std::hint::black_box;

fn values(n: usize, seed: u32) -> Vec<f32> {
    let mut s = seed;
    (0..n)
        .map(|_| {
            s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (s >> 8) as f32 / (1u32 << 24) as f32 - 0.5
        })
        .collect()
}

/// The dense layers of a forward: (what, rows, in, out).
const MATMULS: [(&str, usize, usize, usize); 5] = [
    ("subgraph 640×64→64", 640, 64, 64),
    ("subgraph layer 0 640×13→64", 640, 13, 64),
    ("target head 1000×8→64", 1000, 8, 64),
    ("motion head 50×64→160", 50, 64, 160),
    ("gru 16×64→64", 16, 64, 64),
];

fn dense(c: &mut Criterion) {
    let mut group = c.benchmark_group("matmul");
    for (name, rows, i, o) in MATMULS {
        let (x, w) = (values(rows * i, 1), values(i * o, 2));
        let mut y = vec![0.0; rows * o];
        group.throughput(Throughput::Elements((2 * rows * i * o) as u64));
        group.bench_function(name, |b| b.iter(|| matmul_acc(black_box(&x), i, black_box(&w), o, &mut y)));
    }
    group.finish();
    let mut x = values(1000 * 64, 3);
    let (g, bta) = (vec![1.0; 64], vec![0.0; 64]);
    c.bench_function("layer_norm 1000×64", |b| b.iter(|| layer_norm(black_box(&mut x), &g, &bta, true)));
}

fn ops(c: &mut Criterion) {
    let config = ModelConfig::default();
    let weights = Weights::random(&config, 1);
    let params = CpuParams {
        params: weights.params(),
        config: config.clone(),
    };
    let backend = CpuBackend::new();
    let (p, v, h, n) = (config.features.max_polylines, config.features.max_vectors, config.hidden, config.n);
    let vectors = CpuTensor::new(values(p * v * VECTOR_FEATURES, 4), &[1, p, v, VECTOR_FEATURES]);
    let mask = CpuTensor::new(vec![1.0; p * v], &[1, p, v]);
    let first = backend.subgraph_layer(&params, 0, SubgraphInput::Vectors(&vectors), &mask).unwrap();
    c.bench_function(&format!("subgraph layer 1 ({p} polylines × {v} vectors)"), |b| {
        b.iter(|| backend.subgraph_layer(&params, 1, SubgraphInput::Previous(&first), &mask).unwrap())
    });
    let pmask = CpuTensor::new(vec![1.0; p], &[1, p]);
    c.bench_function(&format!("global graph ({p} polylines)"), |b| b.iter(|| backend.self_attention(&params, &first.pool, &pmask).unwrap()));
    let set = |seed| CandidateSet {
        trajectories: CpuTensor::new(values(n * FUTURE_STEPS * 2, seed).iter().map(|v| v * 80.0).collect(), &[1, n, FUTURE_STEPS, 2]),
        probs: CpuTensor::new(vec![1.0 / n as f32; n], &[1, n]),
        targets: CpuTensor::new((0..n).map(|i| i as f32).collect(), &[1, n]),
        margins: CpuTensor::new(vec![1.0; 2], &[1, 2]),
    };
    let (a, bset) = (set(5), set(6));
    c.bench_function("candidate GRU (16 candidates × 16 steps)", |b| b.iter(|| backend.candidate_gru(&params, &a).unwrap()));
    let agent = CpuTensor::new(values(h, 7), &[1, h]);
    let embedded = backend.candidate_gru(&params, &a).unwrap();
    c.bench_function(&format!("weighted attention ({n} candidates + {p} rows)"), |b| {
        b.iter(|| backend.weighted_attention(&params, 0, &agent, Some((&embedded, &a.probs)), &first.pool, &pmask).unwrap())
    });
    let agents = [&agent, &agent];
    c.bench_function("pair scorer, split (256 pairs)", |b| b.iter(|| backend.pair_scorer(&params, &a, &bset, agents, None).unwrap()));
    c.bench_function("pair scorer, naive (256 pairs)", |b| b.iter(|| backend.pair_scorer_naive(&params, &a, &bset, agents, None).unwrap()));

    let scenario = prospect_core::synthetic::junction_scenario(1, &Default::default());
    let model = Model::on_cpu(&weights);
    c.bench_function("whole joint forward (one pair, synthetic scene)", |b| {
        b.iter(|| block_on(model.predict(&scenario, Mode::Joint)).unwrap())
    });
}

criterion_group!(benches, dense, ops);
criterion_main!(benches);
