//! burn (training) and core's CPU backend (inference) are two writings of one model.
//! These tests tie them: the weights contract, whole forwards on the shipped test shard
//! and demo set by the parity rules (core's comparator, near-ties counted), and stage by
//! stage with the same candidates given to both, so one near-tie cannot hide a
//! difference downstream.

use std::collections::BTreeSet;
use std::path::PathBuf;

use burn::tensor::Device;
use burn::tensor::activation::log_softmax;
use prospect_core::cpu::CpuBackend;
use prospect_core::model::backend::Backend;
use prospect_core::model::candidates::{Candidates, FrameMove};
use prospect_core::model::compare::{Tolerances, compare};
use prospect_core::model::config::{ModelConfig, Stage};
use prospect_core::model::forward::moves;
use prospect_core::model::input::PairInput;
use prospect_core::model::selection::SelectionConfig;
use prospect_core::model::weights::expected_tensors;
use prospect_core::model::{Mode, Model, Weights, block_on};
use prospect_core::scenario::Scenario;
use prospect_train::export;
use prospect_train::forward::{self, to_vec};
use prospect_train::model::ProspectNet;
use prospect_train::predict::Predictor;
use prospect_train::sample::AgentBatch;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn test_shard() -> Vec<Scenario> {
    prospect_data::shard::read_shard(&root().join("data/test/sumo-berlin-test-200.shard")).unwrap()
}

fn demo_set() -> Vec<Scenario> {
    prospect_data::files::read_scenarios(&root().join("data/demo")).unwrap()
}

#[test]
fn burn_exports_exactly_the_expected_tensors() {
    let device = Device::flex();
    let dir = tempfile::tempdir().unwrap();
    let configs = [
        ModelConfig::default(),
        ModelConfig { stage: Stage::Marginal, ..ModelConfig::default() },
        ModelConfig { joint_layers: 2, ..ModelConfig::default() },
        ModelConfig { subgraph_layers: 1, ..ModelConfig::default() },
        ModelConfig { subgraph_layers: 4, ..ModelConfig::default() },
        ModelConfig { attend_other_candidates: false, ..ModelConfig::default() },
        ModelConfig { pair_rule: true, ..ModelConfig::default() },
    ];
    for (i, config) in configs.iter().enumerate() {
        let path = dir.path().join(format!("{i}.safetensors"));
        export::save(&ProspectNet::new(config, &device), config, &path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let file = safetensors::SafeTensors::deserialize(&bytes).unwrap();
        let written: BTreeSet<(String, Vec<usize>)> = file
            .iter()
            .map(|(name, view)| (name.to_string(), view.shape().to_vec()))
            .collect();
        let expected: BTreeSet<(String, Vec<usize>)> = expected_tensors(config).into_iter().collect();
        assert_eq!(written, expected, "config {i}");
        // And core's loader takes the file.
        assert_eq!(&Weights::from_safetensors(&bytes).unwrap().config, config);
    }
}

/// Every shipped weights file, in every mode it serves, on the shipped test shard and
/// the demo set: core's CPU backend against burn by the parity rules.
#[test]
fn cpu_backend_equals_burn_on_the_shipped_sets() {
    let sets = [("test shard", test_shard()), ("demo set", demo_set())];
    let device = Device::flex();
    for (file, modes) in [
        ("joint", &[Mode::Joint, Mode::Marginal][..]),
        ("joint-no-candidates", &[Mode::Joint, Mode::Marginal][..]),
        ("marginal", &[Mode::Marginal, Mode::MarginalPool][..]),
        ("marginal-stage1", &[Mode::Marginal][..]),
    ] {
        let path = root().join(format!("weights/{file}.safetensors"));
        let burn = Predictor::load(&path, &device).unwrap();
        let cpu = Model::from_safetensors(&std::fs::read(&path).unwrap()).unwrap();
        for &mode in modes {
            for (set, scenarios) in &sets {
                let want = burn.predict(scenarios, mode).unwrap();
                let got = cpu.predict_many(scenarios, mode, 2).unwrap();
                let result = compare(&want, &got, &Tolerances::default());
                eprintln!("{file} {} on the {set}: {}", mode.name(), result.summary());
                assert!(result.passed(), "{file} {} on the {set}: {}", mode.name(), result.summary());
                assert!(result.agreed > 0);
            }
        }
        if cpu.config().stage == Stage::Marginal {
            assert!(cpu.predict_many(&sets[1].1, Mode::Joint, 1).is_err(), "joint mode on a marginal file");
        }
    }
}

/// The final selection that respects the junction's rule (`selection.respect_right_of_way`)
/// reads each candidate's target on both sides: the shipped joint model with it, in
/// both modes, agrees on the test shard, where it changes some pairs' selection.
#[test]
fn the_selection_that_respects_the_rule_agrees_on_the_shipped_joint() {
    let path = root().join("weights/joint.safetensors");
    let mut burn = Predictor::load(&path, &Device::flex()).unwrap();
    burn.config.selection.respect_right_of_way = true;
    let mut weights = Weights::from_safetensors(&std::fs::read(&path).unwrap()).unwrap();
    let plain = Model::on_cpu(&weights);
    weights.config.selection.respect_right_of_way = true;
    let cpu = Model::on_cpu(&weights);
    let scenes = test_shard();
    for mode in [Mode::Joint, Mode::MarginalPool] {
        let ours = cpu.predict_many(&scenes, mode, 2).unwrap();
        let result = compare(&burn.predict(&scenes, mode).unwrap(), &ours, &Tolerances::default());
        eprintln!("respecting the rule, {} on the test shard: {}", mode.name(), result.summary());
        assert!(result.passed() && result.agreed > 0, "{}", result.summary());
        let before = plain.predict_many(&scenes, mode, 2).unwrap();
        let differing = before.iter().zip(&ours).filter(|(b, o)| b.pairs != o.pairs).count();
        eprintln!("… it changes the selection of {differing} of {} pairs", ours.len());
        if mode == Mode::Joint {
            assert!(differing > 0, "no pair of the shard breaks the rule");
        }
    }
}

/// An agent valid now but not a step before (one zero-length vector heads its
/// polylines) and a map out of reach (fallback targets): burn and core still agree.
#[test]
fn odd_scenes_agree() {
    let device = Device::flex();
    let path = root().join("weights/joint.safetensors");
    let burn = Predictor::load(&path, &device).unwrap();
    let cpu = Model::from_safetensors(&std::fs::read(&path).unwrap()).unwrap();
    let mut scenes = demo_set();
    scenes.truncate(4);
    let a = scenes[0].interactive_pair[0];
    let track = scenes[0].tracks.iter_mut().find(|t| t.id == a).unwrap();
    for k in 0..prospect_core::scenario::CURRENT_STEP {
        track.valid[k] = false;
    }
    for lane in &mut scenes[1].map.lanes {
        for p in &mut lane.points {
            p[1] += 5_000.0;
        }
    }
    for mode in [Mode::Joint, Mode::Marginal] {
        let result = compare(&burn.predict(&scenes, mode).unwrap(), &cpu.predict_many(&scenes, mode, 1).unwrap(), &Tolerances::default());
        assert!(result.passed(), "{}", result.summary());
    }
}

fn close(what: &str, burn: &[f32], cpu: &[f32], tol: f32) {
    assert_eq!(burn.len(), cpu.len(), "{what}: length");
    let worst = burn
        .iter()
        .zip(cpu)
        .map(|(b, c)| (b - c).abs() / (1.0 + b.abs()))
        .fold(0.0f32, f32::max);
    eprintln!("{what}: largest relative difference {worst:.2e}");
    assert!(worst <= tol, "{what}: burn and cpu differ by {worst:.2e} (relative)");
}

/// The same inputs, the same top-M, the same candidates given to both at every stage.
#[test]
fn every_stage_agrees_given_the_same_candidates() {
    stages_agree(&root().join("weights/joint.safetensors"));
}

/// The stages of a freshly initialised joint model whose sine terms are relative to
/// the distance (the shipped files' are absolute).
#[test]
fn every_stage_agrees_with_relative_sine_terms() {
    let config = ModelConfig { motion_relative: true, ..ModelConfig::default() };
    let (_dir, path) = fresh(&config);
    stages_agree(&path);
}

/// The stages of a freshly initialised joint model whose score head reads its
/// targets' lane features (the shipped files' does not).
#[test]
fn every_stage_agrees_with_lane_features_at_the_score_head() {
    let config = ModelConfig { score_lanes: true, ..ModelConfig::default() };
    let (_dir, path) = fresh(&config);
    stages_agree(&path);
}

/// The same with the route time and the right of way among the targets' lane
/// features, which the target head and the score head read (the test shard and the
/// demo scenes carry the rule).
#[test]
fn every_stage_agrees_with_the_route_time_and_the_right_of_way() {
    let config = ModelConfig { score_lanes: true, route_time: true, right_of_way: true, ..ModelConfig::default() };
    let (_dir, path) = fresh(&config);
    stages_agree(&path);
}

/// The same with ψ reading the junction's rule between the links of each candidate
/// pair's targets, stage by stage and as whole forwards: the rule follows each
/// candidate's target through top-M and duplicate rejection on both sides.
#[test]
fn every_stage_agrees_with_the_rule_between_the_pairs_links() {
    // The selection respects the rule too: it reads the candidates' targets on both sides.
    let selection = SelectionConfig { respect_right_of_way: true, ..SelectionConfig::default() };
    let config = ModelConfig { score_lanes: true, right_of_way: true, pair_rule: true, selection, ..ModelConfig::default() };
    let (_dir, path) = fresh(&config);
    stages_agree(&path);
    let burn = Predictor::load(&path, &Device::flex()).unwrap();
    let cpu = Model::from_safetensors(&std::fs::read(&path).unwrap()).unwrap();
    let scenes: Vec<Scenario> = test_shard().into_iter().step_by(10).collect();
    let result = compare(&burn.predict(&scenes, Mode::Joint).unwrap(), &cpu.predict_many(&scenes, Mode::Joint, 2).unwrap(), &Tolerances::default());
    eprintln!("pair rule, joint on the test shard: {}", result.summary());
    assert!(result.passed() && result.agreed > 0, "{}", result.summary());

    // The shard's pairs do meet at junctions with a rule between their links.
    let rules: Vec<PairInput> = scenes.iter().map(|s| PairInput::new(s, &config).unwrap()).collect();
    let ruled = rules.iter().filter(|p| p.rule.as_ref().is_some_and(|r| r.flags.contains(&1.0))).count();
    assert!(ruled > 0, "no pair of the shard has a rule between its links");
}

/// A freshly initialised model of `config`, saved in a temporary directory (kept as
/// long as the returned handle).
fn fresh(config: &ModelConfig) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fresh.safetensors");
    export::save(&ProspectNet::new(config, &Device::flex()), config, &path).unwrap();
    (dir, path)
}

fn stages_agree(path: &std::path::Path) {
    let device = Device::flex();
    let burn = Predictor::load(path, &device).unwrap();
    let cpu = Model::from_safetensors(&std::fs::read(path).unwrap()).unwrap();
    let config: &ModelConfig = cpu.config();
    let scenarios: Vec<Scenario> = test_shard().into_iter().step_by(25).chain(demo_set().into_iter().take(4)).collect();
    let inputs: Vec<PairInput> = scenarios.iter().map(|s| PairInput::new(s, config).unwrap()).collect();
    let pairs: Vec<&PairInput> = inputs.iter().collect();
    let forward = cpu.forward();
    let backend: &CpuBackend = cpu.backend();
    let (b, t, m, h) = (pairs.len(), config.features.targets.count, config.m, config.hidden);
    let mut candidates_of: Vec<Vec<Candidates>> = Vec::new();
    let mut targets_of: Vec<Vec<Vec<usize>>> = Vec::new();
    let mut batches = Vec::new();
    let mut cpu_encoded = Vec::new();
    let mut burn_encoded = Vec::new();
    for x in 0..2 {
        let agents: Vec<_> = pairs.iter().map(|p| &p.agents[x]).collect();
        let batch = AgentBatch::new(&agents, config, &device);
        let tensors = forward.upload(&agents).unwrap();
        // Encoder.
        let encoded = burn.model.encoder.forward(&batch);
        let ours = forward.encode(&tensors).unwrap();
        close("agent embedding", &to_vec(encoded.agent.clone()), &ours.agent.data, 2e-5);
        close("context", &to_vec(encoded.context.clone()), &ours.context.data, 2e-5);
        // Target head (real targets only: burn's padding holds −1e9, core's −∞).
        let out = forward::heads(&burn.model, encoded.agent.clone(), &batch, config);
        let burn_lp = to_vec(log_softmax(out.target_logits.clone(), 1));
        let (lp, offsets) = backend.target_head(cpu.params(), &ours.agent, &tensors).unwrap();
        let burn_offsets = to_vec(out.offsets.clone());
        for (i, a) in agents.iter().enumerate() {
            let real = a.target_count();
            close("target log-probabilities", &burn_lp[i * t..i * t + real], &lp.data[i * t..i * t + real], 2e-5);
            close("offsets", &burn_offsets[2 * i * t..2 * (i * t + real)], &offsets.data[2 * i * t..2 * (i * t + real)], 2e-5);
        }
        // Motion and score heads from core's top M, given to burn.
        let top = block_on(backend.top_m(&lp, &offsets, &tensors, m)).unwrap();
        let chosen: Vec<Vec<usize>> = (0..b)
            .map(|i| prospect_core::model::selection::top_k(&lp.data[i * t..(i + 1) * t], m).kept)
            .collect();
        let given = forward::heads_with(&burn.model, encoded.agent.clone(), &batch, config, Some(&chosen));
        let traj = backend.motion_head(cpu.params(), &ours.agent, &top).unwrap();
        let scores = backend.score_head(cpu.params(), &ours.agent, &traj, &top, &tensors).unwrap();
        close("trajectories", &to_vec(given.trajectories.clone()), &traj.data, 2e-5);
        close("score logits", &to_vec(given.score_logits.clone()), &scores.data, 2e-5);
        // Core's candidates serve both from here on.
        let set = block_on(backend.select_candidates(&traj, &scores, &top.targets, config)).unwrap();
        let values = block_on(backend.read(&[&set.trajectories, &set.probs, &set.targets])).unwrap();
        let n = config.n;
        // burn's candidates name the same targets.
        let drawn = forward::candidates(&given, config);
        let targets: Vec<Vec<usize>> = values[2].chunks(n).map(|t| t.iter().map(|&i| i as usize).collect()).collect();
        assert_eq!(drawn.targets, targets, "the candidates' targets");
        targets_of.push(targets);
        candidates_of.push(
            (0..b)
                .map(|i| Candidates {
                    trajectories: values[0][i * n * 160..(i + 1) * n * 160]
                        .chunks(160)
                        .map(|c| c.chunks(2).map(|p| [p[0], p[1]]).collect())
                        .collect(),
                    probs: values[1][i * n..(i + 1) * n].to_vec(),
                })
                .collect(),
        );
        batches.push(batch);
        cpu_encoded.push((ours, tensors));
        burn_encoded.push(encoded);
    }
    // The joint layer of each agent, attending to the other's (same) candidates.
    let block = burn.model.joint.as_ref().unwrap();
    for x in 0..2 {
        let y = 1 - x;
        let (keys, bias, mask) = forward::keys_of(block, &burn_encoded[x], &pairs, &candidates_of[y], x, config, &device);
        let burn_agent = to_vec(block.layers[0].forward(burn_encoded[x].agent.clone(), keys, bias, mask));
        let other: Vec<&Candidates> = candidates_of[y].iter().collect();
        let other_targets: Vec<&[usize]> = targets_of[y].iter().map(|t| t.as_slice()).collect();
        let set = forward.upload_candidates(&other, &other_targets).unwrap();
        let move_to_x: Vec<FrameMove> = moves(&pairs, y, x);
        let (ours, tensors) = &cpu_encoded[x];
        let cpu_agent = forward.joint_layer(0, &ours.agent, ours, tensors, &set, &move_to_x).unwrap();
        close("joint layer", &burn_agent, &cpu_agent.data, 2e-5);
        assert_eq!(cpu_agent.data.len(), b * h);
    }
    // ψ over the same N × N candidates and the same embeddings (the encoders', equal above).
    let burn_agents = [burn_encoded[0].agent.clone(), burn_encoded[1].agent.clone()];
    let burn_logits = to_vec(forward::pair_logits(
        &burn.model,
        &pairs,
        &[candidates_of[0].clone(), candidates_of[1].clone()],
        &[targets_of[0].clone(), targets_of[1].clone()],
        burn_agents,
        config,
        &device,
    ));
    let a: Vec<&Candidates> = candidates_of[0].iter().collect();
    let b_set: Vec<&Candidates> = candidates_of[1].iter().collect();
    let [ta, tb] = [0, 1].map(|x| targets_of[x].iter().map(|t| t.as_slice()).collect::<Vec<&[usize]>>());
    let b_in_a = backend
        .move_candidates(&forward.upload_candidates(&b_set, &tb).unwrap(), &moves(&pairs, 1, 0))
        .unwrap();
    let cpu_agents = [&cpu_encoded[0].0.agent, &cpu_encoded[1].0.agent];
    let rule = forward.upload_rule(&pairs).unwrap();
    let mut cpu_logits = backend
        .pair_scorer(cpu.params(), &forward.upload_candidates(&a, &ta).unwrap(), &b_in_a, cpu_agents, rule.as_ref())
        .unwrap();
    if config.pair_prior {
        // The forward adds the product prior on the host, after ψ.
        let nn = config.n * config.n;
        for (i, (ca, cb)) in candidates_of[0].iter().zip(&candidates_of[1]).enumerate() {
            let prior = prospect_core::model::pairs::product_prior(&ca.probs, &cb.probs);
            for (x, p) in cpu_logits.data[i * nn..(i + 1) * nn].iter_mut().zip(prior) {
                *x += p;
            }
        }
    }
    close("pair logits", &burn_logits, &cpu_logits.data, 2e-5);
}
