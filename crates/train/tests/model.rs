//! The burn model: masking, weighted attention against the plain-loop reference, the
//! export round trip and its errors, and short training runs that must lower the loss.

use std::path::PathBuf;

use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};
use prospect_core::cpu::ops::weighted_attention;
use prospect_core::features::VECTOR_FEATURES;
use prospect_core::model::config::{ModelConfig, Stage, WEIGHTS_FORMAT_VERSION};
use prospect_core::scenario::Scenario;
use prospect_train::error::ModelError;
use prospect_train::forward::{self, to_vec};
use prospect_train::model::{JointLayer, ProspectNet};
use prospect_train::predict::{Mode, Predictor};
use prospect_core::model::input::{AgentInput, PairInput};
use prospect_core::model::weights::WeightsError;
use prospect_train::sample::AgentBatch;
use prospect_train::train::{History, TrainOptions, TrainSet, ValidationSet, train};
use prospect_train::export;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn demo_scenarios(count: usize) -> Vec<Scenario> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/demo");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    files.sort();
    files
        .iter()
        .take(count)
        .map(|p| Scenario::from_json_str(&std::fs::read_to_string(p).unwrap()).unwrap())
        .collect()
}

/// A small config: the same code paths at a fraction of the cost.
fn small(stage: Stage) -> ModelConfig {
    let mut config = ModelConfig {
        stage,
        hidden: 16,
        m: 12,
        n: 4,
        ..ModelConfig::default()
    };
    config.features.max_polylines = 24;
    config.features.targets.count = 200;
    config
}

fn device() -> Device {
    Device::flex()
}

#[test]
fn padding_never_reaches_a_result() {
    let mut config = small(Stage::Marginal);
    // More targets than the demo lanes give, so some are padding.
    config.features.targets.count = 3000;
    let device = device();
    let model = ProspectNet::new(&config, &device).valid();
    let scenarios = demo_scenarios(2);
    let samples: Vec<PairInput> = scenarios.iter().map(|s| PairInput::new(s, &config).unwrap()).collect();
    let agents: Vec<_> = samples.iter().map(|p| &p.agents[0]).collect();
    let mut garbage: Vec<_> = agents.iter().map(|a| (*a).clone()).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut padded = (0, 0);
    for a in &mut garbage {
        for (i, m) in a.vector_mask.iter().enumerate() {
            if !*m {
                padded.0 += 1;
                for f in &mut a.vectors[i * VECTOR_FEATURES..(i + 1) * VECTOR_FEATURES] {
                    *f = rng.random_range(-1e3..1e3);
                }
            }
        }
        for (i, m) in a.target_mask.iter().enumerate() {
            if !*m {
                padded.1 += 1;
                a.targets[2 * i] = rng.random_range(-1e3..1e3);
                a.targets[2 * i + 1] = rng.random_range(-1e3..1e3);
            }
        }
    }
    assert!(padded.0 > 0 && padded.1 > 0, "the scenes have padding to test: {padded:?}");
    let run = |agents: Vec<&AgentInput>| {
        let batch = AgentBatch::new(&agents, &config, &device);
        let encoded = model.encoder.forward(&batch);
        let out = forward::heads(&model, encoded.agent.clone(), &batch, &config);
        let probs = to_vec(burn::tensor::activation::softmax(out.target_logits.clone(), 1));
        (
            to_vec(encoded.context),
            probs,
            to_vec(out.trajectories),
            to_vec(out.score_logits),
        )
    };
    let clean = run(agents.clone());
    let dirty = run(garbage.iter().collect());
    assert_eq!(clean, dirty, "padded vectors and targets changed an output");
    // Padded targets get exactly zero probability.
    let t = config.features.targets.count;
    for (b, a) in agents.iter().enumerate() {
        for i in 0..t {
            if !a.target_mask[i] {
                assert_eq!(clean.1[b * t + i], 0.0);
            }
        }
    }
}

#[test]
fn weighted_attention_layer_matches_the_plain_loop_reference() {
    let device = device();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for (h, rows) in [(1usize, 1usize), (3, 2), (5, 7), (8, 13)] {
        let config = ModelConfig {
            hidden: h,
            ..ModelConfig::default()
        };
        let block = prospect_train::model::JointBlock::new(&config, &device);
        let layer: &JointLayer = &block.layers[0];
        let b = 2;
        let agent: Vec<f32> = (0..b * h).map(|_| rng.random_range(-1.0..1.0)).collect();
        let keys: Vec<f32> = (0..b * rows * h).map(|_| rng.random_range(-1.0..1.0)).collect();
        let bias: Vec<f32> = (0..b * rows).map(|_| rng.random_range(0.0..1.0)).collect();
        // Batch row 1 masks every key: attention over nothing is zero, as in core.
        let mask: Vec<f32> = (0..b * rows)
            .map(|i| if i >= rows { 0.0 } else if i % rows == 0 || rng.random_bool(0.7) { 1.0 } else { 0.0 })
            .collect();
        let t2 = |v: &[f32], s: [usize; 2]| Tensor::<2>::from_data(TensorData::new(v.to_vec(), s.to_vec()), &device);
        let t3 = |v: &[f32], s: [usize; 3]| Tensor::<3>::from_data(TensorData::new(v.to_vec(), s.to_vec()), &device);
        let out = to_vec(layer.forward(
            t2(&agent, [b, h]),
            t3(&keys, [b, rows, h]),
            t2(&bias, [b, rows]),
            t2(&mask, [b, rows]),
        ));
        // Reference: project with the layer's own weights in plain loops, attend with
        // the core reference, then the residual, output projection and layer norm.
        let weights = |l: &burn::nn::Linear| (to_vec(l.weight.val()), to_vec(l.bias.as_ref().unwrap().val()));
        let project = |x: &[f32], (w, bb): &(Vec<f32>, Vec<f32>)| -> Vec<f32> {
            (0..h)
                .map(|o| bb[o] + (0..h).map(|i| x[i] * w[i * h + o]).sum::<f32>())
                .collect()
        };
        let (wq, wk, wv, wo) = (
            weights(&layer.query),
            weights(&layer.key),
            weights(&layer.value),
            weights(&layer.output),
        );
        let gamma = to_vec(layer.norm.gamma.val());
        let beta = to_vec(layer.norm.beta.as_ref().unwrap().val());
        for s in 0..b {
            let a = &agent[s * h..(s + 1) * h];
            let q = project(a, &wq);
            let rows_of = |w| -> Vec<f32> {
                (0..rows)
                    .flat_map(|r| project(&keys[(s * rows + r) * h..(s * rows + r + 1) * h], w))
                    .collect()
            };
            let (k, v) = (rows_of(&wk), rows_of(&wv));
            let m: Vec<bool> = mask[s * rows..(s + 1) * rows].iter().map(|&x| x > 0.5).collect();
            let attended = weighted_attention(&q, &k, &v, &bias[s * rows..(s + 1) * rows], &m, h).unwrap();
            let o = project(&attended, &wo);
            let x: Vec<f32> = a.iter().zip(&o).map(|(a, o)| a + o).collect();
            let mean = x.iter().sum::<f32>() / h as f32;
            let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / h as f32;
            for e in 0..h {
                let want = (x[e] - mean) / (var + 1e-5).sqrt() * gamma[e] + beta[e];
                let got = out[s * h + e];
                assert!((want - got).abs() <= 1e-4 * (1.0 + want.abs()), "h {h} rows {rows}: {got} vs {want}");
            }
        }
    }
}

#[test]
fn export_round_trip_is_bit_exact_and_bad_files_are_typed_errors() {
    let device = device();
    let dir = tempfile::tempdir().unwrap();
    let config = small(Stage::Joint);
    let model = ProspectNet::new(&config, &device);
    let path = dir.path().join("joint.safetensors");
    export::save(&model, &config, &path).unwrap();
    let (loaded, loaded_config) = export::load(&path, &device).unwrap();
    assert_eq!(loaded_config, config);
    let flat = |m: &ProspectNet| -> Vec<Vec<u32>> {
        let mut out = Vec::new();
        let mut visit = |t: Vec<f32>| out.push(t.iter().map(|x| x.to_bits()).collect());
        let lin = |l: &burn::nn::Linear| {
            let mut v = to_vec(l.weight.val());
            v.extend(to_vec(l.bias.as_ref().unwrap().val()));
            v
        };
        for layer in &m.encoder.subgraph {
            visit(lin(&layer.linear));
        }
        for l in [&m.encoder.query, &m.encoder.key, &m.encoder.value, &m.encoder.output] {
            visit(lin(l));
        }
        for mlp in [&m.heads.target, &m.heads.motion, &m.heads.score, &m.pair.as_ref().unwrap().mlp] {
            visit(lin(&mlp.input));
            visit(lin(&mlp.output));
            visit(to_vec(mlp.norm.gamma.val()));
        }
        let gru = &m.joint.as_ref().unwrap().gru;
        for gate in [&gru.update_gate, &gru.reset_gate, &gru.new_gate] {
            visit(lin(&gate.input_transform));
            visit(lin(&gate.hidden_transform));
        }
        out
    };
    assert_eq!(flat(&model), flat(&loaded), "weights changed in the round trip");
    assert_eq!(model.num_params(), loaded.num_params());

    // Predictions from the loaded model equal the original's.
    let scenarios = demo_scenarios(2);
    let a = Predictor::new(model.clone(), config.clone(), &device).predict(&scenarios, Mode::Joint).unwrap();
    let b = Predictor::load(&path, &device).unwrap().predict(&scenarios, Mode::Joint).unwrap();
    assert_eq!(a, b);
    assert_eq!(a[0].pairs.len(), config.selection.k.min(config.n * config.n));

    // A marginal-only export serves --mode marginal; --mode joint is a typed error.
    let marginal_config = small(Stage::Marginal);
    let marginal = ProspectNet::new(&marginal_config, &device);
    let mpath = dir.path().join("marginal.safetensors");
    export::save(&marginal, &marginal_config, &mpath).unwrap();
    let predictor = Predictor::load(&mpath, &device).unwrap();
    let records = predictor.predict(&scenarios, Mode::Marginal).unwrap();
    assert_eq!(records.len(), 2);
    assert!(matches!(predictor.predict(&scenarios, Mode::Joint), Err(ModelError::NotJoint { .. })));

    // A marginal file whose metadata claims a joint config misses tensors.
    let bytes = std::fs::read(&mpath).unwrap();
    let text = String::from_utf8_lossy(&bytes).into_owned();
    let marginal_json = serde_json::to_string(&marginal_config).unwrap();
    assert!(text.contains("\\\"stage\\\":\\\"marginal\\\"") || text.contains(&marginal_json.replace('"', "\\\"")));
    let patched = replace_bytes(&bytes, b"\\\"stage\\\":\\\"marginal\\\"", b"\\\"stage\\\":\\\"joint\\\"   ");
    let err = export::load_bytes(patched, "patched", &device).unwrap_err();
    assert!(matches!(err, ModelError::Weights { .. }), "{err}");
    // Another format version is refused.
    let current = format!("\"prospectnet_format_version\":\"{WEIGHTS_FORMAT_VERSION}\"");
    let patched = replace_bytes(&bytes, current.as_bytes(), b"\"prospectnet_format_version\":\"9\"");
    let err = export::load_bytes(patched, "v9", &device).unwrap_err();
    assert!(matches!(err, ModelError::Weights { source: WeightsError::Version { .. }, .. }), "{err}");
    // Not a safetensors file at all.
    let err = export::load_bytes(b"hello".to_vec(), "hello", &device).unwrap_err();
    assert!(err.to_string().contains("not a safetensors file"), "{err}");
}

fn replace_bytes(haystack: &[u8], from: &[u8], to: &[u8]) -> Vec<u8> {
    assert_eq!(from.len(), to.len(), "same length keeps the header offsets");
    let at = haystack
        .windows(from.len())
        .position(|w| w == from)
        .unwrap_or_else(|| panic!("{} not in the file", String::from_utf8_lossy(from)));
    let mut out = haystack.to_vec();
    out[at..at + from.len()].copy_from_slice(to);
    out
}

fn quick(steps: usize) -> TrainOptions {
    TrainOptions {
        steps,
        batch: 4,
        learning_rate: 3e-3,
        eval_every: steps,
        progress: false,
        ..TrainOptions::default()
    }
}

fn mean_loss(losses: &[prospect_train::train::StepLoss]) -> f32 {
    losses.iter().map(|l| l.total).sum::<f32>() / losses.len() as f32
}

#[test]
fn twenty_steps_on_eight_scenarios_lower_the_loss_in_both_stages() {
    let device = device().autodiff();
    let scenarios = demo_scenarios(8);
    let config = small(Stage::Marginal);
    let samples: Vec<PairInput> = scenarios.iter().map(|s| PairInput::new(s, &config).unwrap()).collect();
    let model = ProspectNet::new(&config, &device);
    let (model, history) = train(model, &config, &TrainSet::features(&samples), None, &quick(20), None, &device).unwrap();
    let l = &history.losses;
    assert_eq!(l.len(), 20);
    assert!(mean_loss(&l[15..]) < mean_loss(&l[..5]), "marginal loss did not fall: {:?}", l.iter().map(|s| s.total).collect::<Vec<_>>());

    // The joint stage from those weights, with two stacked joint layers.
    let joint_config = ModelConfig {
        stage: Stage::Joint,
        joint_layers: 2,
        ..config.clone()
    };
    let joint = ProspectNet::joint_from_marginal(model, &joint_config, &device);
    let (_, history) = train(joint, &joint_config, &TrainSet::features(&samples), None, &quick(20), None, &device).unwrap();
    let l = &history.losses;
    assert!(l.iter().all(|s| s.pair > 0.0));
    assert!(mean_loss(&l[15..]) < mean_loss(&l[..5]), "joint loss did not fall: {:?}", l.iter().map(|s| s.total).collect::<Vec<_>>());
}

#[test]
fn training_resumes_from_its_checkpoint() {
    let device = device().autodiff();
    let scenarios = demo_scenarios(4);
    let config = small(Stage::Marginal);
    let samples: Vec<PairInput> = scenarios.iter().map(|s| PairInput::new(s, &config).unwrap()).collect();
    let dir = tempfile::tempdir().unwrap();
    let options = TrainOptions {
        eval_every: 3,
        ..quick(3)
    };
    let start = ProspectNet::new(&config, &device);
    let (_, first) = train(start.clone(), &config, &TrainSet::features(&samples), None, &options, Some(dir.path()), &device).unwrap();
    assert_eq!(first.step, 3);
    // Asked for 5 steps, the run picks up at step 3.
    let more = TrainOptions { steps: 5, ..options };
    let (_, resumed) = train(start, &config, &TrainSet::features(&samples), None, &more, Some(dir.path()), &device).unwrap();
    assert_eq!(resumed.step, 5);
    assert_eq!(resumed.losses.len(), 5);
    assert_eq!(resumed.losses[..3], first.losses[..]);
}

/// A run stopped at a step (`stop_after`, as a working session's end) and started again
/// from its checkpoint trains the weights, the loss terms and the validations of a run
/// without the stop, bit for bit: the schedule, the batches, Adam's moments and its step
/// count all come back. The stop falls between two validations, where a run killed
/// there would have left the checkpoint before; it checkpoints anyway.
#[test]
fn a_stopped_run_resumed_trains_what_a_run_without_the_stop_trains() {
    let device = device().autodiff();
    let scenarios = demo_scenarios(5);
    let config = small(Stage::Marginal);
    let joint_config = ModelConfig {
        stage: Stage::Joint,
        ..config.clone()
    };
    let samples: Vec<PairInput> = scenarios.iter().map(|s| PairInput::new(s, &config).unwrap()).collect();
    let set = TrainSet::features(&samples);
    let validation = ValidationSet {
        scenarios: &scenarios[..2],
        samples: &samples[..2],
    };
    let options = TrainOptions {
        batch: 2,
        warmup: 2,
        eval_every: 2,
        ..quick(7)
    };
    let marginal = ProspectNet::new(&config, &device);
    let joint = ProspectNet::joint_from_marginal(marginal.clone(), &joint_config, &device);
    let dir = tempfile::tempdir().unwrap();
    for (name, start, stage_config) in [("marginal", marginal, &config), ("joint", joint, &joint_config)] {
        let weights = |model: &ProspectNet, label: &str| {
            let path = dir.path().join(format!("{name}-{label}.safetensors"));
            export::save(model, stage_config, &path).unwrap();
            std::fs::read(&path).unwrap()
        };
        let validated = Some(&validation);
        let (whole, whole_history) = train(start.clone(), stage_config, &set, validated, &options, None, &device).unwrap();
        let checkpoint = dir.path().join(format!("{name}-checkpoint"));
        let stop = TrainOptions { stop_after: Some(3), ..options.clone() };
        let (_, stopped) = train(start.clone(), stage_config, &set, validated, &stop, Some(&checkpoint), &device).unwrap();
        assert_eq!((stopped.step, stopped.losses.len(), stopped.validation.len()), (3, 3, 1), "{name}");
        let (resumed, history) = train(start.clone(), stage_config, &set, validated, &options, Some(&checkpoint), &device).unwrap();
        assert_eq!(history.step, 7);
        assert_eq!(history.losses, whole_history.losses, "{name}: the loss terms differ");
        let steps = |h: &History| h.validation.iter().map(|v| (v.step, v.min_fde.to_bits())).collect::<Vec<_>>();
        assert_eq!(steps(&history), steps(&whole_history), "{name}: the validations differ");
        assert!(weights(&resumed, "resumed") == weights(&whole, "whole"), "{name}: the trained weights differ");
        // Without the checkpoint the same three steps start again from the beginning:
        // what came back was the run, not a fresh start with equal results.
        let (fresh, _) = train(start, stage_config, &set, validated, &stop, None, &device).unwrap();
        assert!(weights(&fresh, "fresh") != weights(&whole, "whole"), "{name}: three steps equal seven");
    }
}

/// Features computed batch by batch from the scenarios train the same weights, bit
/// for bit, as features held: the same batches in the same order, the pairs without a
/// future left out of both. A scenario whose features fail is refused before any step.
#[test]
fn features_per_batch_train_what_held_features_train() {
    let device = device().autodiff();
    let mut scenarios = demo_scenarios(5);
    scenarios[2].has_future = false;
    let config = small(Stage::Marginal);
    let samples: Vec<PairInput> = scenarios.iter().map(|s| PairInput::new(s, &config).unwrap()).collect();
    let held = TrainSet::features(&samples);
    let per_batch = TrainSet::scenarios(&scenarios, &config).unwrap();
    assert_eq!((held.len(), held.usable()), (5, 4));
    assert_eq!((per_batch.len(), per_batch.usable()), (5, 4));
    // Two pairs a step over four pairs: the epochs reshuffle within the run.
    let options = TrainOptions { batch: 2, ..quick(5) };
    let marginal = ProspectNet::new(&config, &device);
    let joint_config = ModelConfig {
        stage: Stage::Joint,
        ..config.clone()
    };
    let joint = ProspectNet::joint_from_marginal(marginal.clone(), &joint_config, &device);
    let dir = tempfile::tempdir().unwrap();
    for (name, start, stage_config) in [("marginal", marginal, &config), ("joint", joint, &joint_config)] {
        let mut weights = Vec::new();
        let mut losses = Vec::new();
        for (set_name, set) in [("held", &held), ("per-batch", &per_batch)] {
            let (model, history) = train(start.clone(), stage_config, set, None, &options, None, &device).unwrap();
            let path = dir.path().join(format!("{name}-{set_name}.safetensors"));
            export::save(&model, stage_config, &path).unwrap();
            weights.push(std::fs::read(&path).unwrap());
            losses.push(history.losses);
        }
        assert_eq!(losses[0].len(), 5);
        assert_eq!(losses[0], losses[1], "{name}: the loss terms differ");
        assert!(weights[0] == weights[1], "{name}: the trained weights differ");
    }
    let mut broken = scenarios.clone();
    broken[3].interactive_pair[1] = 987_654_321;
    let refused = TrainSet::scenarios(&broken, &config);
    assert!(matches!(refused, Err(ModelError::Input(_))), "{:?}", refused.err());
}

/// The overlap penalty of the pair target lowers exactly the colliding pairs' weight,
/// by e^−penalty against the others, on the candidates of the shipped joint model.
#[test]
fn the_pair_target_penalizes_exactly_the_colliding_pairs() {
    use prospect_core::model::candidates::{PairCandidates, colliding_pairs};
    let device = device();
    // The shipped joint weights: trained candidates, some of whose pairs collide.
    let weights = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../weights/joint.safetensors");
    let (model, paper) = export::load(&weights, &device).unwrap();
    let penalized = ModelConfig { pair_overlap_penalty: 3.0, ..paper.clone() };
    let samples: Vec<PairInput> = demo_scenarios(8).iter().map(|s| PairInput::new(s, &paper).unwrap()).collect();
    let pairs: Vec<&PairInput> = samples.iter().collect();
    let batches = [0, 1].map(|x| AgentBatch::new(&pairs.iter().map(|p| &p.agents[x]).collect::<Vec<_>>(), &paper, &device));
    let output = forward::joint(&model, &pairs, &batches, &paper, false, &device);
    let (mut colliding_seen, mut clear_seen) = (0, 0);
    for (i, pair) in pairs.iter().enumerate() {
        let d = forward::pair_target_of(&output, i, pair, &paper);
        let e = forward::pair_target_of(&output, i, pair, &penalized);
        let colliding = colliding_pairs(&PairCandidates::new(pair, [&output.candidates[0][i], &output.candidates[1][i]]));
        let Some(clear) = colliding.iter().position(|c| !c) else { continue };
        for (k, &collides) in colliding.iter().enumerate() {
            // Each pair's weight relative to a clear pair's.
            let (before, after) = (d[k] / d[clear], e[k] / e[clear]);
            let want = if collides { before * (-3f32).exp() } else { before };
            assert!((after - want).abs() <= 1e-4 * want.max(1e-30), "pair {k} of scenario {i}: {after} vs {want}");
            if collides { colliding_seen += 1 } else { clear_seen += 1 }
        }
    }
    assert!(colliding_seen > 0 && clear_seen > 0, "the demo candidates hold both kinds: {colliding_seen} colliding, {clear_seen} clear");
}
