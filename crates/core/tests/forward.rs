//! The core forward and the CPU backend: every op against a plain-loop reference on
//! awkward shapes, the split pair scorer against the naive one, padding that is never
//! computed, whole forwards of the shipped weights and of odd configs, and the route
//! time of the targets on real road nets.

use std::path::PathBuf;

use prospect_core::cpu::ops::{self, Activation, linear};
use prospect_core::cpu::{CpuBackend, CpuParams, CpuTensor};
use prospect_core::features::VECTOR_FEATURES;
use prospect_core::model::backend::{Backend, CandidateSet, PairRuleTensors, SubgraphInput, SubgraphOutput};
use prospect_core::model::config::{ModelConfig, Stage};
use prospect_core::model::input::{
    END_FEATURES, LANE_REACHABLE, PAIR_RULE_FEATURES, PairInput, ROUTE_TIME_MAX, ROUTE_TIME_UNIT_S, STATE_FEATURES, pair_rule_flags,
};
use prospect_core::model::params::{MlpParams, PAIR_SIDE};
use prospect_core::model::{Mode, Model, Weights, block_on};
use prospect_core::scenario::{CURRENT_STEP, FUTURE_STEPS, Scenario};
use prospect_core::synthetic::{SyntheticConfig, junction_scenario};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn demo_scenarios() -> Vec<Scenario> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(root().join("data/demo"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    files.sort();
    files
        .iter()
        .map(|p| Scenario::from_json_str(&std::fs::read_to_string(p).unwrap()).unwrap())
        .collect()
}

/// Odd sizes everywhere: hidden 5, 2 subgraph layers, 9 × 4 polyline caps, 40 targets.
fn small(stage: Stage) -> ModelConfig {
    let mut config = ModelConfig {
        stage,
        hidden: 5,
        subgraph_layers: 2,
        m: 7,
        n: 3,
        ..ModelConfig::default()
    };
    config.features.max_polylines = 9;
    config.features.max_vectors = 4;
    config.features.targets.count = 40;
    config
}

/// A tiny deterministic generator for test data.
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        ((self.0 >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }

    fn vec(&mut self, n: usize) -> Vec<f32> {
        (0..n).map(|_| self.next()).collect()
    }
}

fn assert_close(what: &str, got: &[f32], want: &[f32], tol: f32) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!((g - w).abs() <= tol * (1.0 + w.abs()), "{what}[{i}]: {g} vs {w}");
    }
}

/// The MLP `output(relu(LN(input(x))))` in plain loops, on the concatenated input.
fn mlp_reference(mlp: &MlpParams, x: &[f32]) -> Vec<f32> {
    let rows = x.len() / mlp.input.in_dim;
    let mut y = linear(x, rows, mlp.input.in_dim, &mlp.input.weight, &mlp.input.bias, mlp.input.out_dim, Activation::Identity).unwrap();
    ops::layer_norm(&mut y, &mlp.norm.gamma, &mlp.norm.beta, true);
    linear(&y, rows, mlp.output.in_dim, &mlp.output.weight, &mlp.output.bias, mlp.output.out_dim, Activation::Identity).unwrap()
}

fn params(config: &ModelConfig, seed: u64) -> CpuParams {
    let weights = Weights::random(config, seed);
    CpuParams {
        params: weights.params(),
        config: config.clone(),
    }
}

#[test]
fn subgraph_layers_equal_the_concatenated_plain_loop() {
    let config = small(Stage::Marginal);
    let p = params(&config, 1);
    let (pm, vm, h) = (9, 4, 5);
    let backend = CpuBackend::new();
    let mut r = Lcg(3);
    // Polylines of 4, 1, 0 (none), 3 vectors, the rest padding; two batch rows, the second
    // with a single polyline of one vector.
    let counts = [[4usize, 1, 0, 3, 0, 0, 0, 0, 0], [1, 0, 0, 0, 0, 0, 0, 0, 0]];
    let mut mask = vec![0.0; 2 * pm * vm];
    for (b, c) in counts.iter().enumerate() {
        for (pl, &k) in c.iter().enumerate() {
            for v in 0..k {
                mask[(b * pm + pl) * vm + v] = 1.0;
            }
        }
    }
    // Padding holds garbage: it must not matter.
    let vectors = r.vec(2 * pm * vm * VECTOR_FEATURES);
    let vt = CpuTensor::new(vectors.clone(), &[2, pm, vm, VECTOR_FEATURES]);
    let mt = CpuTensor::new(mask.clone(), &[2, pm, vm]);
    let first = backend.subgraph_layer(&p, 0, SubgraphInput::Vectors(&vt), &mt).unwrap();
    let second = backend.subgraph_layer(&p, 1, SubgraphInput::Previous(&first), &mt).unwrap();
    let layer = |i: usize| &p.params.encoder.subgraph[i];
    for b in 0..2 {
        for pl in 0..pm {
            let real: Vec<usize> = (0..vm).filter(|&v| mask[(b * pm + pl) * vm + v] > 0.5).collect();
            let plain = |input: &[f32], width: usize, i: usize| {
                let l = &layer(i).linear;
                let mut y = linear(input, real.len(), width, &l.weight, &l.bias, h, Activation::Identity).unwrap();
                ops::layer_norm(&mut y, &layer(i).norm.gamma, &layer(i).norm.beta, true);
                y
            };
            let x: Vec<f32> = real
                .iter()
                .flat_map(|&v| vectors[((b * pm + pl) * vm + v) * VECTOR_FEATURES..][..VECTOR_FEATURES].to_vec())
                .collect();
            let y0 = plain(&x, VECTOR_FEATURES, 0);
            let pool0 = ops::masked_max_pool(&y0, &vec![true; real.len()], h);
            let cat: Vec<f32> = y0.chunks(h).flat_map(|y| y.iter().chain(&pool0).copied().collect::<Vec<_>>()).collect();
            let y1 = plain(&cat, 2 * h, 1);
            let pool1 = ops::masked_max_pool(&y1, &vec![true; real.len()], h);
            let check = |out: &SubgraphOutput<CpuTensor>, y: &[f32], pool: &[f32], what: &str| {
                for (k, &v) in real.iter().enumerate() {
                    let at = ((b * pm + pl) * vm + v) * h;
                    assert_close(what, &out.vectors.data[at..at + h], &y[k * h..(k + 1) * h], 1e-5);
                }
                assert_close(what, &out.pool.data[(b * pm + pl) * h..][..h], pool, 1e-5);
            };
            check(&first, &y0, &pool0, "layer 0");
            check(&second, &y1, &pool1, "layer 1");
            // Padded vectors are zero; a polyline without vectors pools to zero.
            for v in (0..vm).filter(|v| !real.contains(v)) {
                let at = ((b * pm + pl) * vm + v) * h;
                assert!(second.vectors.data[at..at + h].iter().all(|&x| x == 0.0));
            }
        }
    }
}

#[test]
fn global_graph_equals_masked_attention_in_plain_loops() {
    let config = small(Stage::Marginal);
    let p = params(&config, 2);
    let (pm, h) = (9, 5);
    let backend = CpuBackend::new();
    let mut r = Lcg(4);
    let nodes = r.vec(3 * pm * h);
    // 1 real polyline; 5 scattered; all 9.
    let masks: [&[usize]; 3] = [&[0], &[0, 2, 3, 7, 8], &[0, 1, 2, 3, 4, 5, 6, 7, 8]];
    let mut mask = vec![0.0; 3 * pm];
    for (b, m) in masks.iter().enumerate() {
        for &i in m.iter() {
            mask[b * pm + i] = 1.0;
        }
    }
    let out = backend
        .self_attention(&p, &CpuTensor::new(nodes.clone(), &[3, pm, h]), &CpuTensor::new(mask, &[3, pm]))
        .unwrap();
    let a = &p.params.encoder.attention;
    let proj = |l: &prospect_core::model::params::LinearParams, x: &[f32]| linear(x, 1, h, &l.weight, &l.bias, h, Activation::Identity).unwrap();
    for (b, m) in masks.iter().enumerate() {
        let row = |i: usize| &nodes[(b * pm + i) * h..(b * pm + i + 1) * h];
        for &i in m.iter() {
            let q = proj(&a.query, row(i));
            let logits: Vec<f32> = m
                .iter()
                .map(|&j| q.iter().zip(proj(&a.key, row(j))).map(|(x, y)| x * y).sum::<f32>() / (h as f32).sqrt())
                .collect();
            let w = ops::softmax(&logits);
            let mut att = vec![0.0; h];
            for (k, &j) in m.iter().enumerate() {
                for (o, v) in att.iter_mut().zip(proj(&a.value, row(j))) {
                    *o += w[k] * v;
                }
            }
            let mut y: Vec<f32> = proj(&a.output, &att).iter().zip(row(i)).map(|(o, x)| o + x).collect();
            ops::layer_norm(&mut y, &a.norm.gamma, &a.norm.beta, false);
            assert_close("context", &out.data[(b * pm + i) * h..][..h], &y, 1e-5);
        }
        for i in (0..pm).filter(|i| !m.contains(i)) {
            assert!(out.data[(b * pm + i) * h..][..h].iter().all(|&x| x == 0.0), "padded rows are zero");
        }
    }
}

#[test]
fn heads_equal_their_mlps_over_the_concatenated_rows() {
    // Relative sine terms: the written-out decoding below covers both forms. Then the
    // score head reading the lane features, the route time among them.
    let plain = ModelConfig { motion_relative: true, ..small(Stage::Marginal) };
    heads_equal_their_mlps(&plain);
    heads_equal_their_mlps(&ModelConfig { score_lanes: true, route_time: true, right_of_way: true, ..plain });
}

fn heads_equal_their_mlps(config: &ModelConfig) {
    let config = config.clone();
    let p = params(&config, 5);
    let backend = CpuBackend::new();
    let scenario = junction_scenario(2, &SyntheticConfig::default());
    let pair = PairInput::new(&scenario, &config).unwrap();
    let model = Model::new(CpuBackend::new(), &Weights::random(&config, 5)).unwrap();
    let forward = model.forward();
    let inputs = forward.upload(&[&pair.agents[0]]).unwrap();
    let encoded = forward.encode(&inputs).unwrap();
    let agent = &encoded.agent.data;
    let (log_probs, offsets) = backend.target_head(&p, &encoded.agent, &inputs).unwrap();
    let a = &pair.agents[0];
    let (real, width) = (a.target_count(), config.target_features());
    let rows: Vec<f32> = (0..real)
        .flat_map(|t| agent.iter().chain(&a.target_features[t * width..(t + 1) * width]).copied().collect::<Vec<_>>())
        .collect();
    let out = mlp_reference(&p.params.heads.target, &rows);
    let logits: Vec<f32> = out.chunks(3).map(|o| o[0]).collect();
    let mut want = ops::masked_log_softmax(&logits, &vec![true; real]);
    want.resize(config.features.targets.count, f32::NEG_INFINITY);
    for (g, w) in log_probs.data.iter().zip(&want) {
        assert!(g == w || (g - w).abs() <= 1e-5 * (1.0 + w.abs()), "{g} vs {w}");
    }
    for t in 0..real {
        assert_close("offset", &offsets.data[2 * t..2 * t + 2], &out[3 * t + 1..3 * t + 3], 1e-5);
    }

    // Top M by log-probability, then the motion and score heads.
    let top = block_on(backend.top_m(&log_probs, &offsets, &inputs, config.m)).unwrap();
    let order = prospect_core::model::selection::rank_order(&log_probs.data);
    let traj = backend.motion_head(&p, &encoded.agent, &top).unwrap();
    let scores = backend.score_head(&p, &encoded.agent, &traj, &top, &inputs).unwrap();
    for (k, &i) in order[..config.m].iter().enumerate() {
        let end = [a.targets[2 * i] + offsets.data[2 * i], a.targets[2 * i + 1] + offsets.data[2 * i + 1]];
        assert_eq!(&top.endpoints.data[2 * k..2 * k + 2], &end);
        let x: Vec<f32> = agent.iter().chain(&end).copied().collect();
        // The ramp plus amplitude · Σ_k c_k sin(kπτ), written out (|e| for relative sine terms).
        let c = mlp_reference(&p.params.heads.motion, &x);
        let k_max = config.motion_basis;
        let amplitude = if config.motion_relative { f64::from(end[0]).hypot(f64::from(end[1])) } else { 1.0 };
        let want: Vec<f32> = (0..2 * FUTURE_STEPS)
            .map(|j| {
                let tau = (j / 2 + 1) as f64 / FUTURE_STEPS as f64;
                let wiggle: f64 = (1..=k_max)
                    .map(|k| f64::from(c[2 * (k - 1) + j % 2]) * (k as f64 * std::f64::consts::PI * tau).sin())
                    .sum();
                end[j % 2] * tau as f32 + (amplitude * wiggle) as f32
            })
            .collect();
        let got = &traj.data[k * 2 * FUTURE_STEPS..(k + 1) * 2 * FUTURE_STEPS];
        assert_close("trajectory", got, &want, 1e-5);
        let last = [got[2 * FUTURE_STEPS - 2], got[2 * FUTURE_STEPS - 1]];
        let features = prospect_core::model::input::point_features(&last, a.constant_velocity_end, config.coordinate_scale);
        // With `score_lanes` the target's lane features, all after its END_FEATURES.
        let lanes = if config.score_lanes { &a.target_features[i * width + END_FEATURES..(i + 1) * width] } else { &[] };
        assert_eq!(top.targets.data[k], i as f32, "the top M name their targets");
        let row: Vec<f32> = agent
            .iter()
            .chain(got)
            .chain(&features)
            .chain(&[log_probs.data[i]])
            .chain(lanes)
            .copied()
            .collect();
        assert_close("score", &scores.data[k..k + 1], &mlp_reference(&p.params.heads.score, &row), 1e-5);
    }
}

#[test]
fn gru_and_weighted_attention_equal_their_definitions() {
    let mut config = small(Stage::Joint);
    config.gru_stride = 16; // 5 steps
    let p = params(&config, 6);
    let backend = CpuBackend::new();
    let (n, h, pm) = (config.n, config.hidden, config.features.max_polylines);
    let mut r = Lcg(9);
    let candidates = CandidateSet {
        trajectories: CpuTensor::new(r.vec(2 * n * FUTURE_STEPS * 2).iter().map(|v| v * 40.0).collect(), &[2, n, FUTURE_STEPS, 2]),
        probs: CpuTensor::new(vec![0.5, 0.3, 0.2, 0.9, 0.05, 0.05], &[2, n]),
        targets: CpuTensor::new(vec![0.0; 2 * n], &[2, n]),
        margins: CpuTensor::new(vec![1.0; 4], &[2, 2]),
    };
    let embedded = backend.candidate_gru(&p, &candidates).unwrap();
    let g = &p.params.joint.as_ref().unwrap().gru;
    for row in 0..2 * n {
        let mut state = vec![0.0f32; h];
        for k in 0..config.gru_steps() {
            let t = (k + 1) * config.gru_stride - 1;
            let at = (row * FUTURE_STEPS + t) * 2;
            let x = [candidates.trajectories.data[at] / 50.0, candidates.trajectories.data[at + 1] / 50.0];
            let aff = |l: &prospect_core::model::params::LinearParams, v: &[f32]| linear(v, 1, l.in_dim, &l.weight, &l.bias, h, Activation::Identity).unwrap();
            let sig = |v: f32| 1.0 / (1.0 + (-v).exp());
            let z: Vec<f32> = aff(&g.update.input, &x).iter().zip(aff(&g.update.hidden, &state)).map(|(a, b)| sig(a + b)).collect();
            let rr: Vec<f32> = aff(&g.reset.input, &x).iter().zip(aff(&g.reset.hidden, &state)).map(|(a, b)| sig(a + b)).collect();
            let nn: Vec<f32> = aff(&g.new.input, &x)
                .iter()
                .zip(aff(&g.new.hidden, &state))
                .zip(&rr)
                .map(|((a, b), r)| (a + r * b).tanh())
                .collect();
            state = (0..h).map(|e| (1.0 - z[e]) * nn[e] + z[e] * state[e]).collect();
        }
        assert_close("gru", &embedded.data[row * h..(row + 1) * h], &state, 1e-5);
    }

    // Weighted attention: batch row 0 with 2 real context rows, row 1 with none (the
    // candidates alone); and the ablation (no candidates) where row 1 attends to nothing.
    let agent = CpuTensor::new(r.vec(2 * h), &[2, h]);
    let context = CpuTensor::new(r.vec(2 * pm * h), &[2, pm, h]);
    let mut pmask = vec![0.0; 2 * pm];
    pmask[0] = 1.0;
    pmask[4] = 1.0;
    let pmask = CpuTensor::new(pmask, &[2, pm]);
    let layer = &p.params.joint.as_ref().unwrap().layers[0];
    let aff = |l: &prospect_core::model::params::LinearParams, v: &[f32]| linear(v, v.len() / h, h, &l.weight, &l.bias, h, Activation::Identity).unwrap();
    for with_candidates in [true, false] {
        let c = with_candidates.then_some((&embedded, &candidates.probs));
        let got = backend.weighted_attention(&p, 0, &agent, c, &context, &pmask).unwrap();
        for b in 0..2 {
            let x = &agent.data[b * h..(b + 1) * h];
            let mut keys = Vec::new();
            let mut bias = Vec::new();
            if with_candidates {
                keys.extend_from_slice(&embedded.data[b * n * h..(b + 1) * n * h]);
                bias.extend_from_slice(&candidates.probs.data[b * n..(b + 1) * n]);
            }
            let real: Vec<usize> = (0..pm).filter(|&i| pmask.data[b * pm + i] > 0.5).collect();
            for &i in &real {
                keys.extend_from_slice(&context.data[(b * pm + i) * h..][..h]);
                bias.push(1.0 / real.len() as f32);
            }
            let mask = vec![true; bias.len()];
            let att = ops::weighted_attention(&aff(&layer.query, x), &aff(&layer.key, &keys), &aff(&layer.value, &keys), &bias, &mask, h).unwrap();
            if bias.is_empty() {
                assert!(att.iter().all(|&v| v == 0.0), "attention over no key is zero");
            }
            let mut y: Vec<f32> = aff(&layer.output, &att).iter().zip(x).map(|(o, a)| o + a).collect();
            ops::layer_norm(&mut y, &layer.norm.gamma, &layer.norm.beta, false);
            assert_close("weighted attention", &got.data[b * h..(b + 1) * h], &y, 1e-5);
        }
    }
}

#[test]
fn split_pair_scorer_equals_the_naive_one() {
    for (n, pair_rule) in [(1usize, false), (2, false), (3, false), (7, false), (1, true), (3, true), (7, true)] {
        let config = ModelConfig {
            n,
            m: n.max(7),
            pair_rule,
            ..small(Stage::Joint)
        };
        let p = params(&config, 10 + n as u64);
        let backend = CpuBackend::new();
        let mut r = Lcg(n as u64);
        let t = config.features.targets.count;
        // Candidates' targets: some without one (−1), the rest anywhere among the T.
        let index = |r: &mut Lcg, count: usize, below: usize| -> Vec<f32> {
            r.vec(count).iter().map(|v| ((v.abs() * 1000.0) as usize % (below + 1)) as f32 - 1.0).collect()
        };
        let set = |r: &mut Lcg| CandidateSet {
            trajectories: CpuTensor::new(r.vec(2 * n * FUTURE_STEPS * 2).iter().map(|v| v * 60.0).collect(), &[2, n, FUTURE_STEPS, 2]),
            probs: CpuTensor::new(r.vec(2 * n).iter().map(|v| v.abs()).collect(), &[2, n]),
            targets: CpuTensor::new(index(r, 2 * n, t), &[2, n]),
            margins: CpuTensor::new(vec![1.0; 4], &[2, 2]),
        };
        let (a, b) = (set(&mut r), set(&mut r));
        let h = config.hidden;
        let agents = [CpuTensor::new(r.vec(2 * h), &[2, h]), CpuTensor::new(r.vec(2 * h), &[2, h])];
        // Three links of A's, two of B's; every target on one (none on −1).
        let rule_with = |flags: Vec<f32>, r: &mut Lcg| PairRuleTensors {
            target_links: [CpuTensor::new(index(r, 2 * t, 3), &[2, t]), CpuTensor::new(index(r, 2 * t, 2), &[2, t])],
            flags: CpuTensor::new(flags, &[2, 3, 2, PAIR_RULE_FEATURES]),
            links: [3, 2],
        };
        let rule = pair_rule.then(|| rule_with(r.vec(24).iter().map(|v| f32::from(u8::from(*v > 0.0))).collect(), &mut r));
        let split = backend.pair_scorer(&p, &a, &b, [&agents[0], &agents[1]], rule.as_ref()).unwrap();
        let naive = backend.pair_scorer_naive(&p, &a, &b, [&agents[0], &agents[1]], rule.as_ref()).unwrap();
        assert_eq!(split.shape, vec![2, n * n]);
        assert_close(&format!("pair logits, N = {n}, rule {pair_rule}"), &split.data, &naive.data, 1e-5);
        // The naive form's input is the one documented: [p_A ; s_A ; ĥ_A ; p_B ; s_B ; ĥ_B]
        // (; the pair's two flags of the rule).
        let rule_width = if pair_rule { PAIR_RULE_FEATURES } else { 0 };
        assert_eq!(p.params.pair.as_ref().unwrap().input.in_dim, 2 * (PAIR_SIDE + h) + rule_width);
        // The embeddings reach the scores: another ĥ_B, other logits.
        let other = CpuTensor::new(r.vec(2 * h), &[2, h]);
        let moved = backend.pair_scorer(&p, &a, &b, [&agents[0], &other], rule.as_ref()).unwrap();
        assert!(moved.data.iter().zip(&split.data).any(|(x, y)| (x - y).abs() > 1e-4), "ĥ_B changes ψ");
        if let Some(rule) = &rule {
            // The rule reaches the scores: every flag set, other logits where a pair has
            // two linked targets, and the same logits where it has not.
            let all = PairRuleTensors { flags: CpuTensor::new(vec![1.0; 24], &[2, 3, 2, PAIR_RULE_FEATURES]), ..rule_with(vec![], &mut Lcg(0)) };
            let all = PairRuleTensors { target_links: rule.target_links.clone(), ..all };
            let flipped = backend.pair_scorer(&p, &a, &b, [&agents[0], &agents[1]], Some(&all)).unwrap();
            for row in 0..2 {
                let old = pair_rule_flags(
                    [a.targets.row(row), b.targets.row(row)],
                    [rule.target_links[0].row(row), rule.target_links[1].row(row)],
                    rule.flags.row(row),
                    rule.links,
                );
                for ij in 0..n * n {
                    let (i, j) = (ij / n, ij % n);
                    let linked = |set: &CandidateSet<CpuTensor>, x: usize, k: usize| {
                        let t = set.targets.row(row)[k];
                        t >= 0.0 && rule.target_links[x].row(row)[t as usize] >= 0.0
                    };
                    let changed = old[2 * ij..2 * ij + 2] != [1.0, 1.0];
                    let moves = (flipped.data[row * n * n + ij] - split.data[row * n * n + ij]).abs() > 1e-6;
                    assert_eq!(moves, linked(&a, 0, i) && linked(&b, 1, j) && changed, "pair ({i}, {j}) of row {row}");
                }
            }
            // Without its rule a pair_rule model is a typed error.
            assert!(backend.pair_scorer(&p, &a, &b, [&agents[0], &agents[1]], None).is_err());
        }
    }
}

/// Predictions of every demo scenario on random weights of `config`.
fn predict_all(config: &ModelConfig, scenarios: &[Scenario], mode: Mode) -> Vec<prospect_core::metrics::eval::PredictionRecord> {
    let model = Model::new(CpuBackend::new(), &Weights::random(config, 21)).unwrap();
    model.predict_many(scenarios, mode, 1).unwrap()
}

/// On the demo's SUMO scenes every lane has a limit, so every reachable target has a
/// time, and no way ahead is faster than the fastest limit of the map.
#[test]
fn route_times_on_real_nets_are_never_faster_than_the_fastest_limit() {
    let config = ModelConfig { route_time: true, ..ModelConfig::default() };
    let (w, scale) = (config.target_features(), f64::from(config.coordinate_scale));
    let (mut timed, mut ahead) = (0, 0);
    for s in demo_scenarios() {
        let fastest = s.map.lanes.iter().filter_map(|l| l.speed_limit_mps).fold(0.0f32, f32::max);
        assert!(fastest > 0.0, "{}: no limits", s.scenario_id);
        for a in PairInput::new(&s, &config).unwrap().agents {
            for (k, f) in a.target_features.chunks_exact(w).take(a.target_count()).enumerate() {
                let time = f64::from(f[w - 1]) * ROUTE_TIME_UNIT_S;
                if f[LANE_REACHABLE] == 0.0 {
                    assert_eq!(time, 0.0);
                    continue;
                }
                assert!(time != 0.0 && time.abs() <= ROUTE_TIME_MAX * ROUTE_TIME_UNIT_S + 1e-3, "{time}");
                timed += 1;
                let (x, y) = (f64::from(a.targets[2 * k]) * scale, f64::from(a.targets[2 * k + 1]) * scale);
                if time > 0.0 && time < ROUTE_TIME_MAX * ROUTE_TIME_UNIT_S {
                    // A lane change takes no time, so only the way ahead (x) bounds it;
                    // 3 m for where neighbouring lanes start and the agent beside its
                    // centerline.
                    assert!(time * f64::from(fastest) >= x - 3.0, "{}: {time} s to ({x}, {y}) at {fastest} m/s", s.scenario_id);
                    ahead += 1;
                }
            }
        }
    }
    assert!(timed > 100 && ahead > 100, "{timed} timed, {ahead} ahead");
}

#[test]
fn padding_is_never_computed() {
    // Caps the scenes do not fill: padded vectors and targets to fill with garbage.
    let mut config = small(Stage::Joint);
    config.features.max_vectors = 13;
    config.features.targets.count = 3000;
    let scenarios = demo_scenarios();
    let model = Model::new(CpuBackend::new(), &Weights::random(&config, 3)).unwrap();
    let mut r = Lcg(17);
    for s in scenarios.iter().take(4) {
        let clean = model.inputs(s).unwrap();
        let mut dirty = clean.clone();
        let mut padded = 0;
        for a in &mut dirty.agents {
            for (i, &m) in a.vector_mask.iter().enumerate() {
                if !m {
                    padded += 1;
                    for f in &mut a.vectors[i * VECTOR_FEATURES..(i + 1) * VECTOR_FEATURES] {
                        *f = r.next() * 1e3;
                    }
                }
            }
            for (i, &m) in a.target_mask.iter().enumerate() {
                if !m {
                    padded += 1;
                    a.targets[2 * i] = r.next() * 1e3;
                    a.target_features[i * config.target_features()] = r.next() * 1e3;
                }
            }
        }
        assert!(padded > 0);
        let run = |p: &PairInput| block_on(model.forward().run(&[p], Mode::Joint)).unwrap();
        assert_eq!(run(&clean), run(&dirty), "padding changed a prediction of {}", s.scenario_id);
    }
}

#[test]
fn shipped_weights_predict_every_demo_scenario() {
    let scenarios = demo_scenarios();
    for (file, modes) in [
        ("joint", &[Mode::Joint, Mode::Marginal][..]),
        ("joint-no-candidates", &[Mode::Joint][..]),
        ("marginal", &[Mode::Marginal][..]),
    ] {
        let bytes = std::fs::read(root().join(format!("weights/{file}.safetensors"))).unwrap();
        let model = Model::from_safetensors(&bytes).unwrap();
        let config = model.config().clone();
        for &mode in modes {
            let records = model.predict_many(&scenarios, mode, 2).unwrap();
            assert_eq!(records.len(), scenarios.len());
            for (s, r) in scenarios.iter().zip(&records) {
                assert_eq!(r.scenario_id, s.scenario_id, "order is kept");
                assert_eq!(r.pairs.len(), config.selection.k, "{file} {mode:?}");
                // The best pair first (later passes of the decaying threshold may add
                // pairs that score above ones kept earlier).
                assert!(r.pairs.iter().all(|p| p.score <= r.pairs[0].score), "best first");
                assert!(r.pairs.iter().all(|p| p.score.is_finite() && (0.0..=1.0).contains(&p.score)));
                let candidates = r.candidates.as_ref().unwrap();
                for c in candidates {
                    assert_eq!(c.probs.len(), config.n);
                    assert!((c.probs.iter().sum::<f64>() - 1.0).abs() < 1e-5);
                    assert!(c.trajectories.iter().all(|t| t.len() == FUTURE_STEPS));
                }
                // The predicted start is near the agent's current position (world frame).
                let track = s.track(r.agent_ids[0]).unwrap();
                let now = track.position(CURRENT_STEP);
                let first = r.pairs[0].trajectories[0][0];
                assert!((first[0] - now[0]).hypot(first[1] - now[1]) < 10.0, "{first:?} vs {now:?}");
                assert!(r.decisions.is_some());
            }
        }
        if config.stage == Stage::Marginal {
            let err = block_on(model.predict(&scenarios[0], Mode::Joint)).unwrap_err();
            assert!(err.to_string().contains("needs a joint model"), "{err}");
        }
    }
}

#[test]
fn odd_configs_and_scenes_predict() {
    let scenarios: Vec<Scenario> = demo_scenarios().into_iter().take(3).collect();
    // N = 1: one candidate per agent, one pair; Q = 2; one subgraph layer; the ablation.
    for config in [
        ModelConfig { n: 1, ..small(Stage::Joint) },
        ModelConfig { joint_layers: 2, ..small(Stage::Joint) },
        ModelConfig { subgraph_layers: 1, ..small(Stage::Joint) },
        ModelConfig { attend_other_candidates: false, ..small(Stage::Joint) },
        ModelConfig { score_lanes: true, route_time: true, ..small(Stage::Joint) },
        ModelConfig { score_lanes: true, right_of_way: true, ..small(Stage::Joint) },
    ] {
        let records = predict_all(&config, &scenarios, Mode::Joint);
        for r in &records {
            assert_eq!(r.pairs.len(), config.selection.k.min(config.n * config.n));
        }
    }
    // No lane within the radius: the map moved 10 km away. Targets fall back to the
    // heading line; the forward still gives K pairs.
    let mut far = scenarios[0].clone();
    for lane in &mut far.map.lanes {
        for p in &mut lane.points {
            p[0] += 10_000.0;
        }
    }
    let config = small(Stage::Joint);
    let pair = PairInput::new(&far, &config).unwrap();
    assert_eq!(pair.agents[0].target_count(), config.m, "M fallback targets");
    let records = predict_all(&config, &[far], Mode::Joint);
    assert_eq!(records[0].pairs.len(), config.selection.k);

    // An agent valid now but not a step before: its polyline is one zero-length vector.
    let mut fresh = scenarios[1].clone();
    let a = fresh.interactive_pair[0];
    let track = fresh.tracks.iter_mut().find(|t| t.id == a).unwrap();
    for k in 0..CURRENT_STEP {
        track.valid[k] = false;
    }
    let pair = PairInput::new(&fresh, &config).unwrap();
    let v = &pair.agents[0].vectors[..VECTOR_FEATURES];
    assert!(pair.agents[0].vector_mask[0] && !pair.agents[0].vector_mask[1]);
    assert_eq!(v[prospect_core::features::vector::IS_AGENT], 1.0);
    assert_eq!(&v[..4], &[0.0; 4]);
    assert_eq!(pair.agents[0].state[2..4], [0.0, 0.0], "no change of speed or heading");
    let records = predict_all(&config, &[fresh], Mode::Joint);
    assert_eq!(records[0].pairs.len(), config.selection.k);
    // A replay at the last step: no future left to know, still a prediction.
    let last = scenarios[2].at_step(prospect_core::scenario::NUM_STEPS - 1).unwrap();
    let pair = PairInput::new(&last, &config).unwrap();
    assert!(!pair.has_truth());
    assert_eq!(predict_all(&config, &[last], Mode::Joint)[0].pairs.len(), config.selection.k);
    let _ = STATE_FEATURES;
}
