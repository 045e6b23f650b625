//! The training loop of both stages: Adam with a linear warm-up and a cosine decay of
//! the learning rate, gradient-norm
//! clipping, a progress bar with every loss term, validation metrics every
//! `eval_every` steps, resumable checkpoints (weights, optimizer state, history).
//!
//! The marginal stage trains on single agents: each step takes `2 · batch` agents (both
//! agents of `batch` pairs' worth), so a marginal step and a joint step see as many
//! agents. The joint stage takes `batch` pairs.
//!
//! A [`TrainSet`] holds either every pair's features or only the scenarios, whose
//! features are then computed batch by batch (the next step's while this one trains);
//! both draw the same batches and train the same weights, bit for bit.

use std::borrow::Cow;
use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::grad_clipping::GradientClippingConfig;
use burn::module::{Module, ModuleMapper, ModuleVisitor, Param, ParamId};
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use indicatif::{ProgressBar, ProgressStyle};
use prospect_core::metrics::MetricsConfig;
use prospect_core::metrics::eval::{MethodScores, group_of};
use prospect_core::model::config::{ModelConfig, Stage};
use prospect_core::scenario::Scenario;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::ModelError;
use crate::forward::{self, MarginalLoss};
use crate::model::ProspectNet;
use crate::predict::{INFERENCE_BATCH, Mode, Predictor};
use crate::sample::AgentBatch;
use prospect_core::model::input::{AgentInput, PairInput};

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct TrainOptions {
    pub steps: usize,
    /// Pairs per step (the marginal stage takes both agents of each).
    pub batch: usize,
    pub learning_rate: f64,
    /// Steps of linear warm-up before the cosine decay (histories without it: 0).
    #[serde(default)]
    pub warmup: usize,
    /// Clip the global gradient norm to this.
    pub clip_norm: f32,
    pub seed: u64,
    /// Validation every this many steps (and after the last).
    pub eval_every: usize,
    /// Show a progress bar.
    pub progress: bool,
    /// Weight of the trajectory-score loss, in every stage (histories without it: 1).
    #[serde(default = "unit_weight")]
    pub score_weight: f32,
    /// Weight of the pair loss in the joint stage (histories without it: 1).
    #[serde(default = "unit_weight")]
    pub pair_weight: f32,
    /// Names the stage in the progress lines (stages trained side by side print into one
    /// output); not part of the history.
    #[serde(skip)]
    pub label: String,
    /// Ends the run after this step, checkpointed, as a run cut off there would end (a
    /// working session's end): the schedule stays that of `steps`, and a run started
    /// again with the same checkpoint resumes at this step. Not part of the history.
    #[serde(skip)]
    pub stop_after: Option<usize>,
}

fn unit_weight() -> f32 {
    1.0
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions {
            steps: 1000,
            batch: 16,
            learning_rate: 1e-3,
            warmup: 0,
            clip_norm: 5.0,
            seed: 0,
            eval_every: 250,
            progress: true,
            score_weight: 1.0,
            pair_weight: 1.0,
            label: String::new(),
            stop_after: None,
        }
    }
}

/// The loss terms of one step (sums over both agents and every joint layer).
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq)]
pub struct StepLoss {
    pub step: usize,
    pub total: f32,
    pub target: f32,
    pub offset: f32,
    pub motion: f32,
    pub score: f32,
    pub pair: f32,
}

/// Validation metrics at 8 s.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq)]
pub struct Validation {
    pub step: usize,
    pub min_ade: f64,
    pub min_fde: f64,
    pub miss_rate: f64,
    pub overlap_rate: f64,
    pub map: f64,
}

#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct History {
    pub stage: Option<Stage>,
    pub options: Option<TrainOptions>,
    pub losses: Vec<StepLoss>,
    pub validation: Vec<Validation>,
    /// Seconds spent training (resumed runs add up).
    pub seconds: f64,
    /// Steps done.
    pub step: usize,
}

/// Validation data: scenarios (for the metrics) and their samples.
pub struct ValidationSet<'a> {
    pub scenarios: &'a [Scenario],
    pub samples: &'a [PairInput],
}

/// The pairs a stage trains on, in order; only those with a future are drawn.
pub struct TrainSet<'a> {
    source: Source<'a>,
    /// Indices of the pairs with a future, in order.
    usable: Vec<usize>,
}

enum Source<'a> {
    /// Features computed beforehand: 0.39 MB a pair at 128 polylines.
    Features(&'a [PairInput]),
    /// Scenarios (about 72 kB each) and the config their features are computed with.
    Scenarios { scenarios: &'a [Scenario], config: ModelConfig },
}

/// One step's samples: pairs for the joint stage, agents for the marginal stage.
enum Drawn<'a> {
    Pairs(Vec<Cow<'a, PairInput>>),
    Agents(Vec<Cow<'a, AgentInput>>),
}

impl<'a> TrainSet<'a> {
    /// A set of features computed beforehand.
    pub fn features(pairs: &'a [PairInput]) -> TrainSet<'a> {
        let usable = (0..pairs.len()).filter(|&i| pairs[i].has_truth()).collect();
        TrainSet {
            source: Source::Features(pairs),
            usable,
        }
    }

    /// A set of scenarios whose features (by `config`) are computed when a batch
    /// draws them. Every scenario's features are computed once here, on every core,
    /// and dropped: a scenario they fail on fails now, not hours into a run, and the
    /// pairs without a future are known.
    pub fn scenarios(scenarios: &'a [Scenario], config: &ModelConfig) -> Result<TrainSet<'a>, ModelError> {
        let workers = std::thread::available_parallelism().map_or(1, |n| n.get());
        let chunk = scenarios.len().div_ceil(workers).max(1);
        let has_truth = std::thread::scope(|scope| {
            let parts: Vec<_> = scenarios
                .chunks(chunk)
                .map(|part| {
                    scope.spawn(move || {
                        part.iter()
                            .map(|s| Ok(PairInput::new(s, config)?.has_truth()))
                            .collect::<Result<Vec<bool>, ModelError>>()
                    })
                })
                .collect();
            parts
                .into_iter()
                .map(|p| p.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic)))
                .collect::<Result<Vec<Vec<bool>>, ModelError>>()
        })?;
        let usable = has_truth.concat().iter().enumerate().filter(|(_, t)| **t).map(|(i, _)| i).collect();
        Ok(TrainSet {
            source: Source::Scenarios {
                scenarios,
                config: config.clone(),
            },
            usable,
        })
    }

    /// Pairs in the set, with a future or not.
    pub fn len(&self) -> usize {
        match &self.source {
            Source::Features(pairs) => pairs.len(),
            Source::Scenarios { scenarios, .. } => scenarios.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Pairs with a future: the ones training draws.
    pub fn usable(&self) -> usize {
        self.usable.len()
    }

    fn pair(&self, i: usize) -> Result<Cow<'a, PairInput>, ModelError> {
        match &self.source {
            Source::Features(pairs) => Ok(Cow::Borrowed(&pairs[i])),
            Source::Scenarios { scenarios, config } => Ok(Cow::Owned(PairInput::new(&scenarios[i], config)?)),
        }
    }

    fn agent(&self, i: usize, which: usize) -> Result<Cow<'a, AgentInput>, ModelError> {
        match &self.source {
            Source::Features(pairs) => Ok(Cow::Borrowed(&pairs[i].agents[which])),
            Source::Scenarios { scenarios, config } => {
                let s = &scenarios[i];
                Ok(Cow::Owned(AgentInput::new(s, s.interactive_pair[which], config)?))
            }
        }
    }

    /// The samples of step `step` of `stage` (see [`batch_of`]).
    fn draw(&self, stage: Stage, options: &TrainOptions, step: usize) -> Result<Drawn<'a>, ModelError> {
        Ok(match stage {
            Stage::Marginal => {
                let agents: Vec<(usize, usize)> = self.usable.iter().flat_map(|&i| [(i, 0), (i, 1)]).collect();
                let chosen = batch_of(&agents, 2 * options.batch, options.seed, step);
                Drawn::Agents(chosen.into_iter().map(|(i, x)| self.agent(i, x)).collect::<Result<_, _>>()?)
            }
            Stage::Joint => {
                let chosen = batch_of(&self.usable, options.batch, options.seed, step);
                Drawn::Pairs(chosen.into_iter().map(|i| self.pair(i)).collect::<Result<_, _>>()?)
            }
        })
    }

    /// Whether drawing costs more than borrowing, so is worth doing on another thread.
    fn computes(&self) -> bool {
        matches!(self.source, Source::Scenarios { .. })
    }
}

/// Trains `model` for `options.steps` steps of `config.stage`, checkpointing into
/// `checkpoint` (a directory); an existing checkpoint there is resumed.
pub fn train(
    mut model: ProspectNet,
    config: &ModelConfig,
    train_set: &TrainSet,
    validation: Option<&ValidationSet>,
    options: &TrainOptions,
    checkpoint: Option<&Path>,
    device: &Device,
) -> Result<(ProspectNet, History), ModelError> {
    config.validate()?;
    if train_set.usable.is_empty() {
        return Err(ModelError::Data("no training pair has a future".into()));
    }
    let mut optimizer: ModuleOptimizer = AdamConfig::new()
        .with_grad_clipping(Some(GradientClippingConfig::Norm(options.clip_norm)))
        .init();
    let mut history = History {
        stage: Some(config.stage),
        options: Some(options.clone()),
        ..History::default()
    };
    if let Some(dir) = checkpoint {
        if let Some((m, o, h)) = resume(dir, config, device, optimizer.clone())? {
            (model, optimizer, history) = (m, o, h);
        }
    }
    let bar = progress_bar(options, history.step);
    let started = Instant::now();
    let seconds_before = history.seconds;
    let prefetch = train_set.computes();
    model = std::thread::scope(|scope| -> Result<ProspectNet, ModelError> {
        // Computed features are drawn one step ahead, on another thread.
        let fetch = |step: usize| scope.spawn(move || train_set.draw(config.stage, options, step));
        let end = options.stop_after.map_or(options.steps, |s| s.min(options.steps));
        let mut next = (prefetch && history.step < end).then(|| fetch(history.step));
        while history.step < end {
            let step = history.step;
            let drawn = match next.take() {
                Some(handle) => handle.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic))?,
                None => train_set.draw(config.stage, options, step)?,
            };
            if prefetch && step + 1 < end {
                next = Some(fetch(step + 1));
            }
            let lr = schedule(options.learning_rate, step, options.warmup, options.steps);
            let (loss, terms) = step_loss(&model, config, &drawn, options, device);
            let grads = GradientsParams::from_grads(loss.backward(), &model);
            model = optimizer.step(lr, model, grads);
            let terms = StepLoss { step, ..terms };
            if !terms.total.is_finite() {
                return Err(ModelError::Data(format!("loss is {} at step {step}", terms.total)));
            }
            history.losses.push(terms);
            history.step += 1;
            if let Some(bar) = &bar {
                bar.set_position(history.step as u64);
                bar.set_message(format!(
                    "{}loss {:.3} (target {:.3} offset {:.3} motion {:.3} score {:.3}{})",
                    label_prefix(options),
                    terms.total,
                    terms.target,
                    terms.offset,
                    terms.motion,
                    terms.score,
                    if config.stage == Stage::Joint {
                        format!(" pair {:.3}", terms.pair)
                    } else {
                        String::new()
                    }
                ));
            }
            let validates = history.step % options.eval_every.max(1) == 0 || history.step == options.steps;
            if validates && let Some(v) = validation {
                let result = validate(&model, config, v, history.step, device)?;
                let line = format!(
                    "{}step {:>6}  val 8 s: minADE {:.3} minFDE {:.3} MR {:.3} Overlap {:.3} mAP {:.3}",
                    label_prefix(options),
                    result.step, result.min_ade, result.min_fde, result.miss_rate, result.overlap_rate, result.map
                );
                match &bar {
                    Some(bar) if !bar.is_hidden() => bar.println(line),
                    Some(_) => println!("{line}"),
                    None => {}
                }
                history.validation.push(result);
            }
            // A run stopped early checkpoints where it stops, and validates only where
            // a run without the stop would.
            if validates || history.step == end {
                history.seconds = seconds_before + started.elapsed().as_secs_f64();
                if let Some(dir) = checkpoint {
                    save_checkpoint(dir, &model, config, &optimizer, &history)?;
                }
            }
        }
        Ok(model)
    })?;
    if let Some(bar) = bar {
        bar.finish();
    }
    history.seconds = seconds_before + started.elapsed().as_secs_f64();
    Ok((model, history))
}

fn label_prefix(options: &TrainOptions) -> String {
    if options.label.is_empty() { String::new() } else { format!("{}: ", options.label) }
}

fn progress_bar(options: &TrainOptions, at: usize) -> Option<ProgressBar> {
    options.progress.then(|| {
        let bar = ProgressBar::new(options.steps as u64);
        bar.set_style(
            ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} (eta {eta}) {msg}")
                .expect("valid template")
                .progress_chars("=> "),
        );
        bar.set_position(at as u64);
        bar
    })
}

/// The learning rate of step `step` of `total`: a linear warm-up to `base` over the
/// first `warmup` steps, then a cosine decay to zero over the rest.
pub fn schedule(base: f64, step: usize, warmup: usize, total: usize) -> f64 {
    if step < warmup {
        return base * (step + 1) as f64 / warmup as f64;
    }
    let t = (step - warmup) as f64 / total.saturating_sub(warmup).max(1) as f64;
    base * 0.5 * (1.0 + (std::f64::consts::PI * t).cos())
}

/// The samples of step `step`: epochs are shuffled by (seed, epoch), so a resumed run
/// sees the batches it would have seen.
fn batch_of<T: Copy>(items: &[T], size: usize, seed: u64, step: usize) -> Vec<T> {
    let size = size.min(items.len()).max(1);
    let per_epoch = items.len() / size;
    let (epoch, k) = (step / per_epoch.max(1), step % per_epoch.max(1));
    let mut order: Vec<usize> = (0..items.len()).collect();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(seed ^ (epoch as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)));
    order[k * size..(k + 1) * size].iter().map(|&i| items[i]).collect()
}

/// The loss of one step's samples and its terms. The marginal stage takes `2 · batch`
/// single agents, the joint stage `batch` pairs.
fn step_loss(
    model: &ProspectNet,
    config: &ModelConfig,
    drawn: &Drawn,
    options: &TrainOptions,
    device: &Device,
) -> (Tensor<1>, StepLoss) {
    match drawn {
        Drawn::Agents(agents) => {
            let chosen: Vec<&AgentInput> = agents.iter().map(|a| a.as_ref()).collect();
            let batch = AgentBatch::new(&chosen, config, device);
            let loss = marginal_loss_of(model, config, &batch);
            let terms = terms_of(&loss, None, options);
            (loss.weighted(options.score_weight), terms)
        }
        Drawn::Pairs(pairs) => {
            let chosen: Vec<&PairInput> = pairs.iter().map(|p| p.as_ref()).collect();
            let (loss, pair) = joint_loss_of(model, config, &chosen, device);
            let terms = terms_of(&loss, Some(pair.clone()), options);
            (loss.weighted(options.score_weight) + pair * options.pair_weight, terms)
        }
    }
}

/// Encoder, heads and losses of a batch of agents.
pub fn marginal_loss_of(model: &ProspectNet, config: &ModelConfig, batch: &AgentBatch) -> MarginalLoss {
    let encoded = model.encoder.forward(batch);
    let output = forward::heads(model, encoded.agent.clone(), batch, config);
    let truth = batch.truth.as_ref().expect("training agents have a future");
    forward::marginal_loss(model, encoded.agent, batch, truth, &output, config)
}

/// The joint-stage losses of a batch of pairs: the marginal losses of every
/// re-prediction of both agents, and the pair loss.
pub fn joint_loss_of(
    model: &ProspectNet,
    config: &ModelConfig,
    pairs: &[&PairInput],
    device: &Device,
) -> (MarginalLoss, Tensor<1>) {
    let batches = [0, 1].map(|x| {
        let agents: Vec<&AgentInput> = pairs.iter().map(|p| &p.agents[x]).collect();
        AgentBatch::new(&agents, config, device)
    });
    let output = forward::joint(model, pairs, &batches, config, true, device);
    let pair = forward::pair_loss(&output, pairs, config, device);
    (output.loss.clone().expect("joint losses"), pair)
}

fn scalar(t: &Tensor<1>) -> f32 {
    forward::to_vec(t.clone())[0]
}

fn terms_of(loss: &MarginalLoss, pair: Option<Tensor<1>>, options: &TrainOptions) -> StepLoss {
    let pair = pair.map(|p| scalar(&p)).unwrap_or(0.0);
    let (target, offset, motion, score) =
        (scalar(&loss.target), scalar(&loss.offset), scalar(&loss.motion), scalar(&loss.score));
    StepLoss {
        step: 0,
        total: target
            + offset
            + forward::MOTION_WEIGHT * motion
            + options.score_weight * score
            + options.pair_weight * pair,
        target,
        offset,
        motion,
        score,
        pair,
    }
}

/// Metrics at 8 s of the model on the validation set (joint mode for a joint model).
pub fn validate(
    model: &ProspectNet,
    config: &ModelConfig,
    validation: &ValidationSet,
    step: usize,
    device: &Device,
) -> Result<Validation, ModelError> {
    let predictor = Predictor::new(model.clone(), config.clone(), device);
    let mode = match config.stage {
        Stage::Marginal => Mode::Marginal,
        Stage::Joint => Mode::Joint,
    };
    let refs: Vec<&PairInput> = validation.samples.iter().collect();
    let mut records = Vec::new();
    for chunk in refs.chunks(INFERENCE_BATCH) {
        records.extend(predictor.predict_samples(chunk, mode));
    }
    let groups = validation
        .scenarios
        .iter()
        .zip(&records)
        .map(|(s, r)| group_of("model", s, r))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| ModelError::Data(e.to_string()))?;
    let metrics = MetricsConfig::default();
    let report = MethodScores::score(&groups, &metrics).report(&metrics);
    let at8 = report
        .steps
        .get("8")
        .copied()
        .ok_or_else(|| ModelError::Data("no 8 s metrics".into()))?;
    Ok(Validation {
        step,
        min_ade: at8.min_ade,
        min_fde: at8.min_fde,
        miss_rate: at8.miss_rate,
        overlap_rate: at8.overlap_rate,
        map: at8.map,
    })
}

/// A checkpoint's files in its directory.
struct CheckpointPaths {
    weights: PathBuf,
    optimizer: PathBuf,
    /// The parameters' ids (`ParamIds`).
    param_ids: PathBuf,
    /// Written last: it marks a checkpoint whole.
    history: PathBuf,
}

impl CheckpointPaths {
    fn in_dir(dir: &Path) -> Self {
        CheckpointPaths {
            weights: dir.join("checkpoint.safetensors"),
            optimizer: dir.join("optimizer.bin"),
            param_ids: dir.join("param-ids.json"),
            history: dir.join("history.json"),
        }
    }
}

/// The float parameters' ids, in the module's order. Adam keeps its moments and step
/// count by parameter id, and a model read back from a weights file draws new ids: a
/// resumed run gives its parameters the ids they trained under, or Adam would start
/// again from zero moments at step one (`SetParamIds`).
#[derive(Default)]
struct ParamIds(Vec<u64>);

impl ModuleVisitor for ParamIds {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        self.0.push(param.id.val());
    }
}

/// Gives a module's float parameters, in its order, the ids of `ParamIds`.
struct SetParamIds<'a>(std::slice::Iter<'a, u64>);

impl ModuleMapper for SetParamIds<'_> {
    fn map_float<const D: usize>(&mut self, mut param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        if let Some(&id) = self.0.next() {
            param.id = ParamId::from(id);
        }
        param
    }
}

fn param_ids(model: &ProspectNet) -> Vec<u64> {
    let mut ids = ParamIds::default();
    model.visit(&mut ids);
    ids.0
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> ModelError + '_ {
    move |source| ModelError::Io {
        path: path.display().to_string(),
        source,
    }
}

fn save_checkpoint(
    dir: &Path,
    model: &ProspectNet,
    config: &ModelConfig,
    optimizer: &ModuleOptimizer,
    history: &History,
) -> Result<(), ModelError> {
    std::fs::create_dir_all(dir).map_err(io_error(dir))?;
    let CheckpointPaths { weights, optimizer: optim, param_ids: ids, history: hist } =
        CheckpointPaths::in_dir(dir);
    crate::export::save(model, config, &weights)?;
    let json = serde_json::to_string(&param_ids(model)).expect("ids serialize");
    std::fs::write(&ids, json).map_err(io_error(&ids))?;
    optimizer.save(&optim).map_err(|e| ModelError::Store {
        path: optim.display().to_string(),
        message: e.to_string(),
    })?;
    // The history is written last and atomically: it is what marks a checkpoint whole.
    let json = serde_json::to_string(history).expect("history serializes");
    let partial = hist.with_extension("json.partial");
    std::fs::write(&partial, json).map_err(io_error(&partial))?;
    std::fs::rename(&partial, &hist).map_err(io_error(&hist))
}

fn resume(
    dir: &Path,
    config: &ModelConfig,
    device: &Device,
    optimizer: ModuleOptimizer,
) -> Result<Option<(ProspectNet, ModuleOptimizer, History)>, ModelError> {
    let CheckpointPaths { weights, optimizer: optim, param_ids: ids, history: hist } =
        CheckpointPaths::in_dir(dir);
    if !hist.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&hist).map_err(io_error(&hist))?;
    let history: History = serde_json::from_str(&text).map_err(|e| ModelError::Store {
        path: hist.display().to_string(),
        message: format!("checkpoint history: {e}"),
    })?;
    let (model, saved) = crate::export::load(&weights, device)?;
    if &saved != config {
        return Err(ModelError::Store {
            path: weights.display().to_string(),
            message: "the checkpoint was trained with another model config".into(),
        });
    }
    let model = if ids.exists() {
        let text = std::fs::read_to_string(&ids).map_err(io_error(&ids))?;
        let trained: Vec<u64> = serde_json::from_str(&text).map_err(|e| ModelError::Store {
            path: ids.display().to_string(),
            message: format!("checkpoint parameter ids: {e}"),
        })?;
        let count = param_ids(&model).len();
        if trained.len() != count {
            return Err(ModelError::Store {
                path: ids.display().to_string(),
                message: format!("{} parameter ids for a model of {count} parameters", trained.len()),
            });
        }
        model.map(&mut SetParamIds(trained.iter()))
    } else {
        eprintln!(
            "{}: a checkpoint without its parameter ids (an older build): Adam's moments start again from zero",
            dir.display()
        );
        model
    };
    let optimizer = optimizer.load(&optim).map_err(|e| ModelError::Store {
        path: optim.display().to_string(),
        message: e.to_string(),
    })?;
    Ok(Some((model.train(), optimizer, history)))
}
