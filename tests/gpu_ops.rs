//! Every GPU op against the CPU backend's same op, given the same inputs (the CPU's
//! values of the step before, uploaded), on configs of awkward sizes: hidden widths
//! 1, 5, 64, 67 and 128, one polyline of one vector and 131 polylines, prime target
//! counts, N = 1 and N = 64 (4,096 pairs), Q = 2, the ablation; and the kernels' own
//! edge cases (no rows, every key masked, more rows than one dispatch dimension holds).
//!
//! Runs on any wgpu adapter; `cargo xtask test` runs it on lavapipe (software Vulkan).
//! Under `CI=true` a missing adapter fails the test instead of skipping it.

mod common;

use common::{assert_close, gpu_backend, random_vec, rng, worst};
use prospect_core::cpu::ops::{Activation, linear};
use prospect_core::cpu::{CpuBackend, CpuTensor};
use prospect_core::model::backend::{Backend, CandidateSet, PairRuleTensors, SubgraphInput, SubgraphOutput, TopM};
use prospect_core::model::config::{ModelConfig, Stage};
use prospect_core::model::forward::moves;
use prospect_core::model::input::{AgentInput, PAIR_RULE_FEATURES, PairInput, pair_rule_flags};
use prospect_core::model::{Mode, Model, Weights, block_on};
use prospect_core::scenario::Scenario;
use prospect_wgsl_kernels::ops::{LinearOptions, SOURCES};
use prospect_wgsl_kernels::params::LinearAt;
use prospect_wgsl_kernels::{GpuBackend, GpuTensor};

/// Per-op tolerances, relative to 1 + |value|: both sides sum in f32, in other orders;
/// exp, tanh and sqrt differ in the last bits between implementations.
const DENSE: f32 = 3e-5;
const ATTENTION: f32 = 5e-5;
const GRU: f32 = 5e-5;
const SELECTION: f32 = 1e-5;

fn demo() -> Vec<Scenario> {
    prospect_data::files::read_scenarios(&common::root().join("data/demo")).unwrap()
}

fn up(g: &GpuBackend, t: &CpuTensor) -> GpuTensor {
    g.upload(&t.data, &t.shape).unwrap()
}

fn rd(g: &GpuBackend, t: &GpuTensor) -> Vec<f32> {
    block_on(g.read(&[t])).unwrap().remove(0)
}

fn check(what: String, got: &[f32], want: &[f32], tol: f32) {
    eprintln!("{what}: worst relative difference {:.1e}", worst(got, want));
    assert_close(&what, got, want, tol, tol);
}

fn set_up(g: &GpuBackend, c: &CandidateSet<CpuTensor>) -> CandidateSet<GpuTensor> {
    CandidateSet {
        trajectories: up(g, &c.trajectories),
        probs: up(g, &c.probs),
        targets: up(g, &c.targets),
        margins: up(g, &c.margins),
    }
}

fn rule_up(g: &GpuBackend, r: &PairRuleTensors<CpuTensor>) -> PairRuleTensors<GpuTensor> {
    PairRuleTensors {
        target_links: [up(g, &r.target_links[0]), up(g, &r.target_links[1])],
        flags: up(g, &r.flags),
        links: r.links,
    }
}

/// Runs every op of the forward on both backends with the CPU's inputs to that op.
fn ops_agree(label: &str, config: &ModelConfig, scenes: &[Scenario]) {
    let Some(gpu) = gpu_backend() else { return };
    let weights = Weights::random(config, 7);
    let cpu_model = Model::new(CpuBackend::new(), &weights).unwrap();
    let gpu_model = Model::new(gpu, &weights).unwrap();
    let (cb, cp) = (cpu_model.backend(), cpu_model.params());
    let (gb, gp) = (gpu_model.backend(), gpu_model.params());
    let pairs: Vec<PairInput> = scenes.iter().map(|s| PairInput::new(s, config).unwrap()).collect();
    let pair_refs: Vec<&PairInput> = pairs.iter().collect();
    let agents: Vec<&AgentInput> = pairs.iter().map(|p| &p.agents[0]).collect();
    let ci = cpu_model.forward().upload(&agents).unwrap();
    let gi = gpu_model.forward().upload(&agents).unwrap();

    let c0 = cb.subgraph_layer(cp, 0, SubgraphInput::Vectors(&ci.vectors), &ci.vector_mask).unwrap();
    let g0 = gb.subgraph_layer(gp, 0, SubgraphInput::Vectors(&gi.vectors), &gi.vector_mask).unwrap();
    check(format!("{label}: subgraph layer 0"), &rd(gb, &g0.vectors), &c0.vectors.data, DENSE);
    check(format!("{label}: subgraph pool 0"), &rd(gb, &g0.pool), &c0.pool.data, DENSE);
    let mut prev = c0;
    for layer in 1..config.subgraph_layers {
        let given = SubgraphOutput {
            vectors: up(gb, &prev.vectors),
            pool: up(gb, &prev.pool),
        };
        let c = cb.subgraph_layer(cp, layer, SubgraphInput::Previous(&prev), &ci.vector_mask).unwrap();
        let g = gb.subgraph_layer(gp, layer, SubgraphInput::Previous(&given), &gi.vector_mask).unwrap();
        check(format!("{label}: subgraph layer {layer}"), &rd(gb, &g.vectors), &c.vectors.data, DENSE);
        check(format!("{label}: subgraph pool {layer}"), &rd(gb, &g.pool), &c.pool.data, DENSE);
        prev = c;
    }
    let context = cb.self_attention(cp, &prev.pool, &ci.polyline_mask).unwrap();
    let g = gb.self_attention(gp, &up(gb, &prev.pool), &gi.polyline_mask).unwrap();
    check(format!("{label}: global graph"), &rd(gb, &g), &context.data, ATTENTION);
    let agent = cb.agent_embedding(cp, &context, &ci.state).unwrap();
    let g = gb.agent_embedding(gp, &up(gb, &context), &gi.state).unwrap();
    check(format!("{label}: agent embedding"), &rd(gb, &g), &agent.data, DENSE);
    let g_agent = up(gb, &agent);

    let (log_probs, offsets) = cb.target_head(cp, &agent, &ci).unwrap();
    let (g_lp, g_off) = gb.target_head(gp, &g_agent, &gi).unwrap();
    check(format!("{label}: target log-probabilities"), &rd(gb, &g_lp), &log_probs.data, DENSE);
    check(format!("{label}: target offsets"), &rd(gb, &g_off), &offsets.data, DENSE);

    // Selections on identical inputs decide identically.
    let top = block_on(cb.top_m(&log_probs, &offsets, &ci, config.m)).unwrap();
    let g_top = block_on(gb.top_m(&up(gb, &log_probs), &up(gb, &offsets), &gi, config.m)).unwrap();
    check(format!("{label}: top-M endpoints"), &rd(gb, &g_top.endpoints), &top.endpoints.data, SELECTION);
    check(format!("{label}: top-M log-probabilities"), &rd(gb, &g_top.log_probs), &top.log_probs.data, SELECTION);
    check(format!("{label}: top-M margins"), &rd(gb, &g_top.margins), &top.margins.data, SELECTION);
    check(format!("{label}: top-M targets"), &rd(gb, &g_top.targets), &top.targets.data, 0.0);
    let given_top = TopM {
        endpoints: up(gb, &top.endpoints),
        log_probs: up(gb, &top.log_probs),
        targets: up(gb, &top.targets),
        margins: up(gb, &top.margins),
    };
    let trajectories = cb.motion_head(cp, &agent, &top).unwrap();
    let g = gb.motion_head(gp, &g_agent, &given_top).unwrap();
    check(format!("{label}: motion head"), &rd(gb, &g), &trajectories.data, DENSE);
    let g_traj = up(gb, &trajectories);
    let scores = cb.score_head(cp, &agent, &trajectories, &top, &ci).unwrap();
    let g = gb.score_head(gp, &g_agent, &g_traj, &given_top, &gi).unwrap();
    check(format!("{label}: score head"), &rd(gb, &g), &scores.data, DENSE);

    let set = block_on(cb.select_candidates(&trajectories, &scores, &top.targets, config)).unwrap();
    let g_set = block_on(gb.select_candidates(&g_traj, &up(gb, &scores), &given_top.targets, config)).unwrap();
    // Distances may round differently (fused multiply-adds): only a near-tie may differ.
    let decided = set.margins.data.chunks(2).all(|m| m[0] > 1e-4 && m[1] > 1e-3);
    let got = block_on(gb.read(&[&g_set.trajectories, &g_set.probs, &g_set.margins, &g_set.targets])).unwrap();
    let same = worst(&got[0], &set.trajectories.data) <= SELECTION && worst(&got[1], &set.probs.data) <= SELECTION;
    if decided || same {
        check(format!("{label}: duplicate rejection"), &got[0], &set.trajectories.data, SELECTION);
        check(format!("{label}: candidate probabilities"), &got[1], &set.probs.data, SELECTION);
        check(format!("{label}: candidate targets"), &got[3], &set.targets.data, 0.0);
    } else {
        eprintln!("{label}: duplicate rejection differs at a near-tie (margins {:?})", set.margins.data);
    }
    check(format!("{label}: duplicate-rejection margins"), &got[2], &set.margins.data, 1e-4);

    // The joint block on the CPU's candidates, moved into the other agent's frame.
    let frames = moves(&pair_refs, 1, 0);
    let moved = cb.move_candidates(&set, &frames).unwrap();
    let g_moved = gb.move_candidates(&set_up(gb, &set), &frames).unwrap();
    check(format!("{label}: frame move"), &rd(gb, &g_moved.trajectories), &moved.trajectories.data, 1e-5);
    if config.stage == Stage::Joint {
        let embedded = cb.candidate_gru(cp, &moved).unwrap();
        let g = gb.candidate_gru(gp, &set_up(gb, &moved)).unwrap();
        check(format!("{label}: candidate GRU"), &rd(gb, &g), &embedded.data, GRU);
        let g_embedded = up(gb, &embedded);
        let g_probs = up(gb, &moved.probs);
        for layer in 0..config.joint_layers {
            for with_candidates in [true, false] {
                let c = cb
                    .weighted_attention(cp, layer, &agent, with_candidates.then_some((&embedded, &moved.probs)), &context, &ci.polyline_mask)
                    .unwrap();
                let g = gb
                    .weighted_attention(gp, layer, &g_agent, with_candidates.then_some((&g_embedded, &g_probs)), &up(gb, &context), &gi.polyline_mask)
                    .unwrap();
                check(format!("{label}: joint layer {layer} (candidates: {with_candidates})"), &rd(gb, &g), &c.data, ATTENTION);
            }
        }
        // ĥ_A: this agent's embedding; ĥ_B: another one (its joint-layer output).
        // With `pair_rule` the pairs' rule between the links of both candidates' targets.
        let other = cb.weighted_attention(cp, 0, &agent, None, &context, &ci.polyline_mask).unwrap();
        let rule = cpu_model.forward().upload_rule(&pair_refs).unwrap();
        assert_eq!(rule.is_some(), config.pair_rule, "{label}: the rule is uploaded where ψ reads it");
        let g_rule = rule.as_ref().map(|r| rule_up(gb, r));
        let logits = cb.pair_scorer(cp, &set, &moved, [&agent, &other], rule.as_ref()).unwrap();
        let naive_cpu = cb.pair_scorer_naive(cp, &set, &moved, [&agent, &other], rule.as_ref()).unwrap();
        check(format!("{label}: pair scorer, CPU naive"), &naive_cpu.data, &logits.data, DENSE);
        let (ga, gm, g_other) = (set_up(gb, &set), set_up(gb, &moved), up(gb, &other));
        let split = gb.pair_scorer(gp, &ga, &gm, [&g_agent, &g_other], g_rule.as_ref()).unwrap();
        let naive = gb.pair_scorer_naive(gp, &ga, &gm, [&g_agent, &g_other], g_rule.as_ref()).unwrap();
        check(format!("{label}: pair scorer, split"), &rd(gb, &split), &logits.data, DENSE);
        check(format!("{label}: pair scorer, naive"), &rd(gb, &naive), &logits.data, DENSE);
        if let (Some(r), Some(g)) = (&rule, &g_rule) {
            let (b, n) = (set.probs.batch(), config.n);
            let want: Vec<f32> = (0..b)
                .flat_map(|row| {
                    let links = [r.target_links[0].row(row), r.target_links[1].row(row)];
                    pair_rule_flags([set.targets.row(row), moved.targets.row(row)], links, r.flags.row(row), r.links)
                })
                .collect();
            check(format!("{label}: pair rule"), &rd(gb, &gb.pair_rule(&ga, &gm, g).unwrap()), &want, 0.0);
            assert_eq!(want.len(), b * n * n * PAIR_RULE_FEATURES);
            // Random weights seldom draw candidates to targets past a junction: the same
            // again with every candidate drawn to a target with a link, spread over them.
            let linked = |x: usize, set: &CandidateSet<CpuTensor>| -> CandidateSet<CpuTensor> {
                let mut targets = set.targets.clone();
                for row in 0..b {
                    let with: Vec<usize> = r.target_links[x].row(row).iter().enumerate().filter(|(_, l)| **l >= 0.0).map(|(t, _)| t).collect();
                    for (k, t) in targets.data[row * n..(row + 1) * n].iter_mut().enumerate() {
                        if !with.is_empty() {
                            *t = with[(k * 7 + row) % with.len()] as f32;
                        }
                    }
                }
                CandidateSet {
                    trajectories: set.trajectories.clone(),
                    probs: set.probs.clone(),
                    targets,
                    margins: set.margins.clone(),
                }
            };
            let (la, lb) = (linked(0, &set), linked(1, &moved));
            let want: Vec<f32> = (0..b)
                .flat_map(|row| {
                    let links = [r.target_links[0].row(row), r.target_links[1].row(row)];
                    pair_rule_flags([la.targets.row(row), lb.targets.row(row)], links, r.flags.row(row), r.links)
                })
                .collect();
            let (gla, glb) = (set_up(gb, &la), set_up(gb, &lb));
            check(format!("{label}: pair rule, linked"), &rd(gb, &gb.pair_rule(&gla, &glb, g).unwrap()), &want, 0.0);
            let set_flags = want.iter().filter(|&&f| f == 1.0).count();
            eprintln!("{label}: {set_flags} of {} rule flags set", want.len());
            assert!(set_flags > 0, "{label}: some linked pair reads a rule");
            let logits = cb.pair_scorer(cp, &la, &lb, [&agent, &other], rule.as_ref()).unwrap();
            let split = gb.pair_scorer(gp, &gla, &glb, [&g_agent, &g_other], Some(g)).unwrap();
            let naive = gb.pair_scorer_naive(gp, &gla, &glb, [&g_agent, &g_other], Some(g)).unwrap();
            check(format!("{label}: pair scorer with the rule, split"), &rd(gb, &split), &logits.data, DENSE);
            check(format!("{label}: pair scorer with the rule, naive"), &rd(gb, &naive), &logits.data, DENSE);
        }
    }
    assert_eq!(gb.context().check(), Ok(()), "{label}: the device reported no error");
}

fn small(hidden: usize, polylines: usize, vectors: usize, targets: usize, m: usize, n: usize) -> ModelConfig {
    let mut c = ModelConfig {
        hidden,
        m,
        n,
        ..ModelConfig::default()
    };
    c.features.max_polylines = polylines;
    c.features.max_vectors = vectors;
    c.features.targets.count = targets;
    c
}

#[test]
fn every_op_agrees_at_the_default_config() {
    ops_agree("default", &ModelConfig::default(), &demo()[..3]);
}

#[test]
fn every_op_agrees_at_odd_widths_and_counts() {
    let scenes = demo();
    // Width 5, 7 polylines of 3 vectors, 97 targets (prime), M = 13, N = 1, one sine,
    // relative to the distance.
    ops_agree("h5", &ModelConfig { motion_basis: 1, motion_relative: true, ..small(5, 7, 3, 97, 13, 1) }, &scenes[3..5]);
    // The score head reading its targets' lane features.
    ops_agree("h7-lanes", &ModelConfig { score_lanes: true, ..small(7, 11, 5, 41, 17, 5) }, &scenes[2..4]);
    // The route time among the lane features: the target head's alone, then the score
    // head's as well; then the right of way's two after it.
    ops_agree("h3-route", &ModelConfig { route_time: true, ..small(3, 5, 2, 29, 7, 2) }, &scenes[0..2]);
    ops_agree("h7-lanes-route", &ModelConfig { score_lanes: true, route_time: true, ..small(7, 11, 5, 41, 17, 5) }, &scenes[4..6]);
    ops_agree("h5-lanes-route-right-of-way", &ModelConfig { score_lanes: true, route_time: true, right_of_way: true, ..small(5, 7, 3, 23, 13, 3) }, &scenes[2..4]);
    // ψ reading the junction's rule between the pairs' links; N = 7 (49 pairs), three
    // pairs.
    ops_agree("h6-pair-rule", &ModelConfig { pair_rule: true, right_of_way: true, ..small(6, 9, 4, 59, 19, 7) }, &scenes[0..3]);
    // Width 67 (past one lane per channel), one polyline of one vector, M = T = 61,
    // 13 relative sines (prime).
    ops_agree("h67", &ModelConfig { subgraph_layers: 2, motion_basis: 13, motion_relative: true, ..small(67, 1, 1, 61, 61, 7) }, &scenes[5..6]);
    // Width 1; a sine per step (K = F).
    ops_agree("h1", &ModelConfig { motion_basis: 80, ..small(1, 5, 2, 53, 11, 3) }, &scenes[6..8]);
}

#[test]
fn every_op_agrees_at_the_largest_sizes() {
    // The widest hidden layer, N = 64 (4,096 pairs), Q = 2, the ablation.
    let config = ModelConfig {
        joint_layers: 2,
        ..small(128, 64, 10, 400, 64, 64)
    };
    ops_agree("h128 N64", &config, &demo()[8..9]);
    let ablation = ModelConfig {
        attend_other_candidates: false,
        ..small(64, 17, 10, 200, 23, 5)
    };
    ops_agree("ablation", &ablation, &demo()[9..11]);
    ops_agree("marginal", &ModelConfig { stage: Stage::Marginal, ..small(16, 9, 4, 101, 7, 3) }, &demo()[11..12]);
    // 131 polylines (prime, past the 128 of the larger cap): the global graph's keys
    // and the joint layer's N + P rows span three workgroup widths.
    let config = small(32, 131, 10, 200, 23, 9);
    let scene = &demo()[12..13];
    let agent = &PairInput::new(&scene[0], &config).unwrap().agents[0];
    let used = agent.vector_mask.chunks(config.features.max_vectors).filter(|vectors| vectors.contains(&true)).count();
    assert!(used > 128, "the scene fills {used} of the 131 polylines");
    ops_agree("P131", &config, scene);
}

/// The pair rule's gather against core's `pair_rule_flags` on random tables: N = 1 and
/// primes, one link and many, candidates without a target (−1) or past the targets,
/// targets without a link (−1) or with a slot past the table.
#[test]
fn pair_rule_matches_cpu_reference() {
    let Some(gpu) = gpu_backend() else { return };
    let mut r = rng(11);
    let mut read = 0;
    for (b, n, t, la, lb) in [(1, 1, 1, 1, 1), (2, 3, 7, 1, 5), (3, 13, 31, 4, 3), (1, 67, 101, 9, 11)] {
        let pick = |r: &mut _, count: usize, below: usize| -> Vec<f32> {
            random_vec(r, count).iter().map(|x| ((x.abs() * 997.0) as usize % (below + 3)) as f32 - 1.0).collect()
        };
        let targets = [pick(&mut r, b * n, t), pick(&mut r, b * n, t)];
        let links = [pick(&mut r, b * t, la), pick(&mut r, b * t, lb)];
        let flags: Vec<f32> = random_vec(&mut r, b * la * lb * PAIR_RULE_FEATURES).iter().map(|x| f32::from(u8::from(*x > 0.0))).collect();
        let want: Vec<f32> = (0..b)
            .flat_map(|row| {
                let per = la * lb * PAIR_RULE_FEATURES;
                pair_rule_flags(
                    [&targets[0][row * n..(row + 1) * n], &targets[1][row * n..(row + 1) * n]],
                    [&links[0][row * t..(row + 1) * t], &links[1][row * t..(row + 1) * t]],
                    &flags[row * per..(row + 1) * per],
                    [la, lb],
                )
            })
            .collect();
        read += want.iter().filter(|&&f| f == 1.0).count();
        let set = |targets: &[f32]| CandidateSet {
            trajectories: gpu.upload_tensor(&vec![0.0; b * n * 160], &[b, n, 80, 2]).unwrap(),
            probs: gpu.upload_tensor(&vec![0.0; b * n], &[b, n]).unwrap(),
            targets: gpu.upload_tensor(targets, &[b, n]).unwrap(),
            margins: gpu.upload_tensor(&vec![0.0; 2 * b], &[b, 2]).unwrap(),
        };
        let rule = PairRuleTensors {
            target_links: [gpu.upload_tensor(&links[0], &[b, t]).unwrap(), gpu.upload_tensor(&links[1], &[b, t]).unwrap()],
            flags: gpu.upload_tensor(&flags, &[b, la, lb, PAIR_RULE_FEATURES]).unwrap(),
            links: [la, lb],
        };
        let got = rd(&gpu, &gpu.pair_rule(&set(&targets[0]), &set(&targets[1]), &rule).unwrap());
        assert_eq!(got, want, "pair rule {b} × {n}², {t} targets, {la} × {lb} links");
    }
    assert!(read > 0, "some pair reads a rule");
    // No pairs: nothing to do, no error; a table of the wrong size is a typed error.
    let empty = CandidateSet {
        trajectories: gpu.upload_tensor(&[], &[0, 3, 80, 2]).unwrap(),
        probs: gpu.upload_tensor(&[], &[0, 3]).unwrap(),
        targets: gpu.upload_tensor(&[], &[0, 3]).unwrap(),
        margins: gpu.upload_tensor(&[], &[0, 2]).unwrap(),
    };
    let rule = |flags: usize| PairRuleTensors {
        target_links: [gpu.upload_tensor(&[], &[0, 5]).unwrap(), gpu.upload_tensor(&[], &[0, 5]).unwrap()],
        flags: gpu.upload_tensor(&vec![0.0; flags], &[flags]).unwrap(),
        links: [1, 1],
    };
    assert!(rd(&gpu, &gpu.pair_rule(&empty, &empty, &rule(0)).unwrap()).is_empty());
    let e = gpu.pair_rule(&empty, &empty, &rule(4)).unwrap_err();
    assert!(e.to_string().contains("pair_rule"), "{e}");
}

#[test]
fn linear_matches_cpu_reference() {
    let Some(gpu) = gpu_backend() else { return };
    let mut r = rng(7);
    // (rows, in, out): one, primes, around the 64-wide workgroup, more rows than one
    // dispatch dimension allows.
    for (rows, in_dim, out_dim) in [(1, 1, 1), (2, 3, 5), (7, 13, 1), (13, 7, 63), (31, 65, 67), (67, 31, 130), (65_537 + 12, 3, 2)] {
        for activation in [Activation::Identity, Activation::Relu] {
            let x = random_vec(&mut r, rows * in_dim);
            let w = random_vec(&mut r, in_dim * out_dim);
            let b = random_vec(&mut r, out_dim);
            let want = linear(&x, rows, in_dim, &w, &b, out_dim, activation).unwrap();
            let weights = gpu.upload_tensor(&[w, b].concat(), &[in_dim * out_dim + out_dim]).unwrap();
            let at = LinearAt {
                w: 0,
                b: (in_dim * out_dim) as u32,
                in_dim: in_dim as u32,
                out_dim: out_dim as u32,
            };
            let options = LinearOptions {
                relu: activation == Activation::Relu,
                ..LinearOptions::default()
            };
            let got = gpu.linear(&weights, &gpu.upload_tensor(&x, &[rows, in_dim]).unwrap(), at, &[rows, out_dim], options).unwrap();
            assert_close(&format!("linear {rows}×{in_dim} → {out_dim}"), &rd(&gpu, &got), &want, 1e-5 * (1 + in_dim) as f32, 1e-5);
        }
    }
    // Mismatched shapes are typed errors, not panics.
    let weights = gpu.upload_tensor(&[0.0; 8], &[8]).unwrap();
    let at = LinearAt { w: 0, b: 6, in_dim: 3, out_dim: 2 };
    let e = gpu.linear(&weights, &gpu.upload_tensor(&[0.0; 7], &[7]).unwrap(), at, &[2, 2], LinearOptions::default()).unwrap_err();
    assert!(e.to_string().contains("not rows of 3"), "{e}");
}

#[test]
fn attention_over_only_masked_keys_is_zero_and_empty_batches_are_empty() {
    let Some(gpu) = gpu_backend() else { return };
    let mut r = rng(3);
    let (b, keys, h) = (2, 37, 19);
    let q = gpu.upload_tensor(&random_vec(&mut r, b * h), &[b, h]).unwrap();
    let k = gpu.upload_tensor(&random_vec(&mut r, b * keys * h), &[b, keys, h]).unwrap();
    let v = gpu.upload_tensor(&random_vec(&mut r, b * keys * h), &[b, keys, h]).unwrap();
    let mut mask = vec![0.0; b * keys];
    mask[keys + 36] = 1.0; // row 1: only the last key (in the third tile of 16)
    let bias = gpu.upload_tensor(&vec![0.5; b * keys], &[b, keys]).unwrap();
    let out = gpu.attention(&q, &k, &v, Some(&bias), &gpu.upload_tensor(&mask, &[b, keys]).unwrap(), b, 1, keys).unwrap();
    let got = rd(&gpu, &out);
    assert!(got[..h].iter().all(|&x| x == 0.0), "every key masked gives zero: {:?}", &got[..h]);
    let values = rd(&gpu, &v);
    assert_close("the one key", &got[h..], &values[(keys + 36) * h..(keys + 37) * h], 1e-6, 1e-6);
    // No rows, no batch: nothing to do, no error.
    let empty = gpu.upload_tensor(&[], &[0, h]).unwrap();
    let none = gpu.attention(&empty, &gpu.upload_tensor(&[], &[0, keys, h]).unwrap(), &gpu.upload_tensor(&[], &[0, keys, h]).unwrap(), None, &gpu.upload_tensor(&[], &[0, keys]).unwrap(), 0, 1, keys).unwrap();
    assert!(rd(&gpu, &none).is_empty());
    let weights = Weights::random(&small(8, 4, 3, 30, 5, 2), 1);
    let model = Model::new(gpu, &weights).unwrap();
    assert!(block_on(model.forward().run(&[], Mode::Joint)).unwrap().is_empty());
}

#[test]
fn kernels_fit_the_webgpu_default_limits() {
    // Workgroup storage: WebGPU guarantees 16 KiB per workgroup; invocations: 256.
    for (name, source) in SOURCES {
        let module = naga::front::wgsl::parse_str(source).unwrap_or_else(|e| panic!("{name}: {e}"));
        let bytes: u32 = module
            .global_variables
            .iter()
            .filter(|(_, v)| v.space == naga::AddressSpace::WorkGroup)
            .map(|(_, v)| module.types[v.ty].inner.size(module.to_ctx()))
            .sum();
        eprintln!("{name}: {bytes} bytes of workgroup storage");
        assert!(bytes <= 16 * 1024, "{name} uses {bytes} bytes of workgroup storage");
        let storage = module
            .global_variables
            .iter()
            .filter(|(_, v)| matches!(v.space, naga::AddressSpace::Storage { .. }))
            .count();
        assert!(storage <= 8, "{name} binds {storage} storage buffers");
        assert!(source.contains("@workgroup_size(64)"), "{name}: 64 invocations per workgroup");
    }
    // And they compile on a device that has exactly the default limits.
    let Some(gpu) = gpu_backend() else { return };
    assert_eq!(gpu.context().limits, wgpu::Limits::default());
    assert_eq!(gpu.context().check(), Ok(()));
}
