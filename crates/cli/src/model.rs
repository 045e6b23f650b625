//! burn from the command line: `prospect train`, and the burn backends `predict`/`eval
//! --backend burn|burn-wgpu` run on.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::tensor::Device;
use clap::{Args, ValueEnum};
use prospect_core::model::config::{ModelConfig, Stage};
use prospect_core::scenario::Scenario;
use prospect_data::dataset::{Dataset, Split};
use prospect_train::ProspectNet;
use prospect_train::export;
use prospect_core::model::input::PairInput;
use prospect_train::train::{History, TrainOptions, TrainSet, ValidationSet, train as train_stage};
use rayon::prelude::*;

use crate::CliError;

/// The burn backend training runs on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum TrainBackend {
    /// burn's pure-Rust CPU backend (flex).
    Burn,
    /// burn's WGPU backend (Vulkan, Metal, DX12 or GL; lavapipe works).
    BurnWgpu,
}

impl TrainBackend {
    pub fn device(self) -> Result<Device, CliError> {
        match self {
            TrainBackend::Burn => Ok(Device::flex()),
            #[cfg(feature = "wgpu")]
            TrainBackend::BurnWgpu => Ok(Device::wgpu(burn::tensor::DeviceKind::DefaultDevice)),
            #[cfg(not(feature = "wgpu"))]
            TrainBackend::BurnWgpu => Err(CliError::Usage(
                "--backend burn-wgpu: this build has no WGPU backend (build with `--features wgpu`)".into(),
            )),
        }
    }
}

#[derive(Args)]
pub struct TrainArgs {
    /// Dataset directories (repeatable): training on the union of their train splits,
    /// validation on the union of their val splits (a dataset may lack either).
    #[arg(long, required = true)]
    data: Vec<PathBuf>,
    /// Where the weights, histories and curves go.
    #[arg(long)]
    out: PathBuf,
    /// Steps of the marginal stage (single agents).
    #[arg(long, default_value_t = 1500)]
    marginal_steps: usize,
    /// Steps of the joint stage; the marginal baseline and the ablation get as many.
    #[arg(long, default_value_t = 500)]
    joint_steps: usize,
    /// Pairs per step (the marginal stage takes both agents of each).
    #[arg(long, default_value_t = 16)]
    batch: usize,
    #[arg(long, default_value_t = 1e-3)]
    learning_rate: f64,
    /// Linear warm-up over this share of each stage's steps, then the cosine decay.
    #[arg(long, default_value_t = 5)]
    warmup_percent: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Weight of the trajectory-score loss in every stage.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    score_weight: f32,
    /// Weight of the pair loss in the joint stages.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pair_weight: f32,
    /// Temperature α of the pair target D = softmax(−l∞ / 2α), metres (`ModelConfig::pair_alpha`).
    #[arg(long, allow_negative_numbers = true)]
    pair_alpha: Option<f32>,
    /// Nats taken off the pair target's logit of each candidate pair whose boxes overlap
    /// (`ModelConfig::pair_overlap_penalty`; 0, the shipped weights': the paper's target).
    #[arg(long, allow_negative_numbers = true)]
    pair_overlap_penalty: Option<f32>,
    /// Validation every this many steps.
    #[arg(long, default_value_t = 250)]
    eval_every: usize,
    /// Stop each stage after this many of its steps, checkpointed, without writing its
    /// weights (a working session's end): the same command again resumes it, and trains
    /// the weights it would have trained without the stop.
    #[arg(long)]
    stop_after: Option<usize>,
    /// Use at most this many validation pairs.
    #[arg(long)]
    val_limit: Option<usize>,
    /// Use at most this many training pairs.
    #[arg(long)]
    train_limit: Option<usize>,
    /// Skip the ablation (joint stage without the other agent's candidates in K/V).
    #[arg(long)]
    no_ablation: bool,
    /// Sine terms of the motion head relative to the distance to the end point
    /// (`ModelConfig::motion_relative`; the shipped weights' are absolute).
    #[arg(long)]
    motion_relative: bool,
    /// The score head also reads each trajectory's target's lane direction and
    /// reachability (`ModelConfig::score_lanes`; the shipped weights' does not).
    #[arg(long)]
    score_lanes: bool,
    /// A target's lane features end with the time the way to it takes at the lanes'
    /// speed limits, which the target head reads, and with `--score-lanes` the score
    /// head (`ModelConfig::route_time`; the shipped weights' do not).
    #[arg(long)]
    route_time: bool,
    /// A target's lane features end with the junction's rule between the way to it and
    /// the other agent (whether its link gives way to a lane the other can reach, and
    /// the other way round), which the target head reads, and with `--score-lanes` the
    /// score head (`ModelConfig::right_of_way`; the shipped weights' do not).
    #[arg(long)]
    right_of_way: bool,
    /// ψ also reads, per candidate pair, the junction's rule between the links of the
    /// ways to their two targets (`ModelConfig::pair_rule`; the shipped weights' does
    /// not). The joint stages only: a marginal model has no ψ.
    #[arg(long)]
    pair_rule: bool,
    /// Polylines each agent's encoder sees (`FeatureConfig::max_polylines`; the shipped
    /// weights' default: 128). More keep more of the road ahead and cost encoder time.
    #[arg(long)]
    max_polylines: Option<usize>,
    /// Train only these stages (marginal-stage1, joint, marginal, joint-no-candidates),
    /// e.g. one stage per process.
    #[arg(long = "stage")]
    stages: Vec<String>,
    /// Train the stages that start from the marginal stage at once, a thread each,
    /// sharing one training set (a process of its own would hold one more; one stage
    /// alone keeps about one core busy). Each trains as it would alone with `--stage`.
    #[arg(long)]
    side_by_side: bool,
    #[arg(long, value_enum, default_value_t = TrainBackend::Burn)]
    backend: TrainBackend,
    /// Where each step's features come from. Both train the same weights, bit for bit.
    #[arg(long, value_enum, default_value_t = TrainFeatures::Held)]
    train_features: TrainFeatures,
}

/// How a run holds its training pairs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum TrainFeatures {
    /// Every pair's features computed once, before the first step, and held: 0.39 MB a
    /// pair at 128 polylines.
    Held,
    /// The scenarios held (about 72 kB each); a step's features are computed on another
    /// thread while the step before trains.
    PerBatch,
}

/// One training stage of the run, its output file and what it starts from.
struct StagePlan {
    name: &'static str,
    config: ModelConfig,
    from: Option<&'static str>,
    steps: usize,
}

/// The config fields in which two marginal stages differ, leaving out those only the
/// joint stages read (a marginal stage written before one of them was added is as good).
fn marginal_differences(a: &ModelConfig, b: &ModelConfig) -> Vec<String> {
    const JOINT_ONLY: [&str; 9] = [
        "stage",
        "joint_layers",
        "gru_stride",
        "attend_other_candidates",
        "pair_alpha",
        "pair_overlap_penalty",
        "pair_prior",
        "pair_rule",
        "selection",
    ];
    let fields = |c: &ModelConfig| match serde_json::to_value(c) {
        Ok(serde_json::Value::Object(map)) => map,
        _ => serde_json::Map::new(),
    };
    let (a, b) = (fields(a), fields(b));
    a.keys()
        .chain(b.keys().filter(|k| !a.contains_key(*k)))
        .filter(|k| !JOINT_ONLY.contains(&k.as_str()) && a.get(*k) != b.get(*k))
        .cloned()
        .collect()
}

/// The stages of a run, in order.
const STAGES: [&str; 4] = ["marginal-stage1", "joint", "marginal", "joint-no-candidates"];

/// A training step allocates and frees tensors of megabytes, which glibc's malloc maps
/// and unmaps from the kernel one by one (its threshold for that starts at 128 KiB): a
/// third of a step's wall time went to page faults. Served from the heap and kept there
/// once freed, a marginal step runs 1.9× and a joint step 1.4× faster (docs/training.md,
/// "Speed").
fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes malloc's tuning parameters; called before training
    // starts its threads.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 1 << 30);
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
        libc::mallopt(libc::M_TOP_PAD, 512 << 20);
    }
}

pub fn train(args: TrainArgs) -> Result<(), CliError> {
    let started = Instant::now();
    keep_freed_memory();
    if let Some(unknown) = args.stages.iter().find(|s| !STAGES.contains(&s.as_str())) {
        return Err(CliError::Usage(format!("--stage {unknown}: the stages are {}", STAGES.join(", "))));
    }
    for (flag, weight) in [("--score-weight", args.score_weight), ("--pair-weight", args.pair_weight)] {
        if !(weight.is_finite() && weight >= 0.0) {
            return Err(CliError::Usage(format!("{flag} {weight}: a loss weight is a finite number ≥ 0")));
        }
    }
    let defaults = ModelConfig::default();
    let mut joint = ModelConfig {
        motion_relative: args.motion_relative,
        score_lanes: args.score_lanes,
        route_time: args.route_time,
        right_of_way: args.right_of_way,
        pair_rule: args.pair_rule,
        pair_alpha: args.pair_alpha.unwrap_or(defaults.pair_alpha),
        pair_overlap_penalty: args.pair_overlap_penalty.unwrap_or(defaults.pair_overlap_penalty),
        ..defaults
    };
    if let Some(p) = args.max_polylines {
        joint.features.max_polylines = p;
    }
    // A bad flag fails before any data is read or any stage trains, not when the joint stage starts.
    joint.validate().map_err(|e| CliError::Usage(e.to_string()))?;
    let device = args.backend.device()?.autodiff();
    // Initial weights from the seed (the data order comes from it too).
    device.seed(args.seed);
    let (mut train_scenarios, mut val_scenarios) = (Vec::new(), Vec::new());
    for dir in &args.data {
        let dataset = Dataset::open(dir)?;
        for (split, scenarios) in [(Split::Train, &mut train_scenarios), (Split::Val, &mut val_scenarios)] {
            if dataset.has_split(split) {
                scenarios.extend(dataset.load(split)?);
            }
        }
    }
    if train_scenarios.is_empty() {
        let dirs: Vec<String> = args.data.iter().map(|d| d.display().to_string()).collect();
        return Err(CliError::Usage(format!("no training pairs: no train split in {}", dirs.join(", "))));
    }
    if let Some(n) = args.train_limit {
        train_scenarios.truncate(n);
    }
    if let Some(n) = args.val_limit {
        val_scenarios.truncate(n);
    }
    let marginal = ModelConfig {
        stage: Stage::Marginal,
        ..joint.clone()
    };
    let ablation = ModelConfig {
        attend_other_candidates: false,
        ..joint.clone()
    };
    let features = |scenarios: &[Scenario]| -> Result<Vec<PairInput>, CliError> {
        Ok(scenarios
            .par_iter()
            .map(|s| PairInput::new(s, &joint))
            .collect::<Result<Vec<_>, _>>()
            .map_err(prospect_train::ModelError::from)?)
    };
    // Held, only the samples train and the scenarios go; the validation metrics need
    // the validation scenarios.
    let (held, train_scenarios) = match args.train_features {
        TrainFeatures::Held => (features(&train_scenarios)?, Vec::new()),
        TrainFeatures::PerBatch => (Vec::new(), train_scenarios),
    };
    let train_set = match args.train_features {
        TrainFeatures::Held => TrainSet::features(&held),
        TrainFeatures::PerBatch => TrainSet::scenarios(&train_scenarios, &joint)?,
    };
    let val_samples = features(&val_scenarios)?;
    println!(
        "{} training pairs ({} with a future), {} validation pairs; features in {:.1} s",
        train_set.len(),
        train_set.usable(),
        val_samples.len(),
        started.elapsed().as_secs_f64()
    );
    let validation = ValidationSet {
        scenarios: &val_scenarios,
        samples: &val_samples,
    };
    let mut plan = vec![
        StagePlan {
            name: "marginal-stage1",
            config: marginal.clone(),
            from: None,
            steps: args.marginal_steps,
        },
        StagePlan {
            name: "joint",
            config: joint,
            from: Some("marginal-stage1"),
            steps: args.joint_steps,
        },
        StagePlan {
            name: "marginal",
            config: marginal.clone(),
            from: Some("marginal-stage1"),
            steps: args.joint_steps,
        },
    ];
    if !args.no_ablation {
        plan.push(StagePlan {
            name: "joint-no-candidates",
            config: ablation,
            from: Some("marginal-stage1"),
            steps: args.joint_steps,
        });
    }
    if !args.stages.is_empty() {
        plan.retain(|p| args.stages.iter().any(|s| s == p.name));
    }
    std::fs::create_dir_all(&args.out).map_err(|source| CliError::Io {
        path: args.out.clone(),
        source,
    })?;
    // A stage's starting weights and options, or None where its weights exist.
    let prepare = |stage: &StagePlan| -> Result<Option<(ProspectNet, TrainOptions)>, CliError> {
        let weights = args.out.join(format!("{}.safetensors", stage.name));
        if weights.exists() {
            println!("{}: {} exists, skipped", stage.name, weights.display());
            return Ok(None);
        }
        println!("{}: {} steps ({} stage)", stage.name, stage.steps, stage.config.stage.name());
        let model = match stage.from {
            None => ProspectNet::new(&stage.config, &device),
            Some(from) => {
                let path = args.out.join(format!("{from}.safetensors"));
                if args.stop_after.is_some() && !path.exists() {
                    println!("{}: starts from {from}, which stopped before its end", stage.name);
                    return Ok(None);
                }
                let (start, trained) = export::load(&path, &device)?;
                let differ = marginal_differences(&trained, &marginal);
                if !differ.is_empty() {
                    return Err(CliError::Usage(format!(
                        "{} was trained with another config than this run's marginal stage ({}): train it again or use another --out",
                        path.display(),
                        differ.join(", ")
                    )));
                }
                let start = burn::module::Module::train(start);
                match stage.config.stage {
                    Stage::Marginal => start,
                    // A joint file where the marginal stage would be continues as it is,
                    // joint block and ψ included (a fine-tune), where their shapes are
                    // the stage's.
                    Stage::Joint if start.joint.is_some() => {
                        let c = &stage.config;
                        if (trained.joint_layers, trained.pair_rule) != (c.joint_layers, c.pair_rule) {
                            return Err(CliError::Usage(format!(
                                "{} is a joint model with {} joint layers and pair_rule {}, the {} stage has {} and {}: widen it first (tools/widen.py)",
                                path.display(),
                                trained.joint_layers,
                                trained.pair_rule,
                                stage.name,
                                c.joint_layers,
                                c.pair_rule
                            )));
                        }
                        start
                    }
                    Stage::Joint => ProspectNet::joint_from_marginal(start, &stage.config, &device),
                }
            }
        };
        let options = TrainOptions {
            steps: stage.steps,
            batch: args.batch,
            learning_rate: args.learning_rate,
            warmup: stage.steps * args.warmup_percent.min(100) / 100,
            seed: args.seed,
            eval_every: args.eval_every,
            score_weight: args.score_weight,
            pair_weight: args.pair_weight,
            label: if args.side_by_side { stage.name.to_string() } else { String::new() },
            stop_after: args.stop_after,
            ..TrainOptions::default()
        };
        Ok(Some((model.initialized(), options)))
    };
    let run = |stage: &StagePlan, model: ProspectNet, options: &TrainOptions| -> Result<(), CliError> {
        let checkpoints = args.out.join("checkpoints").join(stage.name);
        let (model, history) = train_stage(
            model,
            &stage.config,
            &train_set,
            // Without validation pairs a stage trains without validating.
            (!val_samples.is_empty()).then_some(&validation),
            options,
            Some(&checkpoints),
            &device,
        )?;
        if history.step < stage.steps {
            println!("{}: stopped at step {} of {}, checkpointed in {}", stage.name, history.step, stage.steps, checkpoints.display());
            return Ok(());
        }
        let weights = args.out.join(format!("{}.safetensors", stage.name));
        export::save(&model, &stage.config, &weights)?;
        write_history(&args.out, stage.name, &history)?;
        println!(
            "{}: wrote {} ({:.0} s)",
            stage.name,
            weights.display(),
            history.seconds
        );
        Ok(())
    };
    let (first, rest): (Vec<&StagePlan>, Vec<&StagePlan>) = plan.iter().partition(|p| p.from.is_none() || !args.side_by_side);
    for stage in first {
        if let Some((model, options)) = prepare(stage)? {
            run(stage, model, &options)?;
        }
    }
    // Side by side, each stage starts as it would in a process of its own: the backend
    // is seeded again before its new weights are drawn, and no step draws from it.
    let mut prepared = Vec::new();
    for stage in rest {
        device.seed(args.seed);
        if let Some((model, options)) = prepare(stage)? {
            prepared.push((stage, model, options));
        }
    }
    // A stage that fails does not stop the others; the first error is returned once
    // all have ended.
    std::thread::scope(|scope| {
        let runs: Vec<_> = prepared
            .into_iter()
            .map(|(stage, model, options)| scope.spawn(move || run(stage, model, &options)))
            .collect();
        runs.into_iter()
            .map(|r| r.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic)))
            .collect::<Result<Vec<()>, CliError>>()
    })?;
    println!("done in {:.0} s", started.elapsed().as_secs_f64());
    Ok(())
}

fn write_history(out: &Path, name: &str, history: &History) -> Result<(), CliError> {
    let io = |path: PathBuf| move |source| CliError::Io { path, source };
    let json = out.join(format!("{name}.history.json"));
    std::fs::write(&json, serde_json::to_string_pretty(history).expect("serializable")).map_err(io(json.clone()))?;
    let svg = out.join(format!("{name}.curve.svg"));
    std::fs::write(&svg, curve_svg(name, history)).map_err(io(svg.clone()))?;
    Ok(())
}

/// Two panels: the training loss (mean of every 20 steps) and the validation minFDE and
/// mAP at 8 s, against the step.
pub fn curve_svg(name: &str, history: &History) -> String {
    const W: f64 = 420.0;
    const H: f64 = 260.0;
    const PAD: f64 = 40.0;
    let smooth: Vec<(f64, f64)> = history
        .losses
        .chunks(20)
        .map(|c| {
            let step = c[c.len() / 2].step as f64;
            (step, c.iter().map(|l| f64::from(l.total)).sum::<f64>() / c.len() as f64)
        })
        .collect();
    let fde: Vec<(f64, f64)> = history.validation.iter().map(|v| (v.step as f64, v.min_fde)).collect();
    let map: Vec<(f64, f64)> = history.validation.iter().map(|v| (v.step as f64, v.map)).collect();
    let steps = history.step.max(1) as f64;
    let panel = |x0: f64, title: &str, series: &[(&[(f64, f64)], &str)]| -> String {
        let ys: Vec<f64> = series.iter().flat_map(|(s, _)| s.iter().map(|p| p.1)).collect();
        let (lo, hi) = ys.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &y| (a.min(y), b.max(y)));
        let (lo, hi) = if lo.is_finite() && hi > lo { (lo.min(0.0), hi) } else { (0.0, 1.0) };
        let px = |s: f64| x0 + PAD + (W - 2.0 * PAD) * s / steps;
        let py = |y: f64| H - PAD - (H - 2.0 * PAD) * (y - lo) / (hi - lo);
        let mut out = format!(
            r##"<rect x="{x}" y="{y}" width="{w}" height="{h}" fill="none" stroke="#888"/><text x="{tx}" y="24" font-size="13">{title}</text><text x="{x}" y="{by}" font-size="10">0</text><text x="{rx}" y="{by}" font-size="10" text-anchor="end">{steps} steps</text><text x="{lx}" y="{ty}" font-size="10" text-anchor="end">{hi:.2}</text><text x="{lx}" y="{lyy}" font-size="10" text-anchor="end">{lo:.2}</text>"##,
            x = x0 + PAD,
            y = PAD,
            w = W - 2.0 * PAD,
            h = H - 2.0 * PAD,
            tx = x0 + PAD,
            by = H - PAD + 14.0,
            rx = x0 + W - PAD,
            lx = x0 + PAD - 4.0,
            ty = PAD + 4.0,
            lyy = H - PAD,
        );
        for (points, colour) in series {
            let path: Vec<String> = points.iter().map(|&(s, y)| format!("{:.1},{:.1}", px(s), py(y))).collect();
            out += &format!(
                r#"<polyline points="{}" fill="none" stroke="{colour}" stroke-width="1.5"/>"#,
                path.join(" ")
            );
        }
        out
    };
    let left = panel(0.0, &format!("{name}: training loss"), &[(&smooth, "#1f5fa8")]);
    let right = panel(
        W,
        "validation at 8 s: minFDE (blue, m), mAP×10 (red)",
        &[
            (&fde, "#1f5fa8"),
            (&map.iter().map(|&(s, m)| (s, 10.0 * m)).collect::<Vec<_>>(), "#c0392b"),
        ],
    );
    format!(
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{}" height="{H}" font-family="DejaVu Sans, sans-serif"><rect width="100%" height="100%" fill="white"/>{left}{right}</svg>"#,
        2.0 * W
    )
}

/// Predictions of a weights file through burn (`--backend burn|burn-wgpu`).
pub fn predict_file(
    path: &Path,
    run: crate::run::RunArgs,
    scenarios: &[Scenario],
) -> Result<Vec<prospect_core::metrics::eval::PredictionRecord>, CliError> {
    use prospect_train::predict::Predictor;
    let device = match run.backend {
        crate::run::Backend::BurnWgpu => TrainBackend::BurnWgpu.device()?,
        _ => TrainBackend::Burn.device()?,
    };
    let mut predictor = Predictor::load(path, &device)?;
    run.configure(&mut predictor.config);
    let mode = run.mode_for(&predictor.config);
    let spinner = crate::table::spinner(format!(
        "{} ({} mode, {}): {} scenario(s)",
        path.display(),
        mode.name(),
        run.backend.name(),
        scenarios.len()
    ));
    let records = predictor.predict(scenarios, mode)?;
    spinner.finish_and_clear();
    Ok(records)
}

#[derive(Args)]
pub struct DiagnoseArgs {
    /// Weights files (repeatable), optionally named: NAME=FILE.
    #[arg(long = "model", required = true)]
    models: Vec<String>,
    /// A dataset directory (its --split), or any scenario input with a future.
    #[arg(long)]
    data: PathBuf,
    #[arg(long, default_value = "val", value_parser = ["train", "val", "test"])]
    split: String,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
    /// Also diagnose each source network on its own (`by_network` in --json).
    #[arg(long)]
    by_network: bool,
}

/// `prospect diagnose`: whether the trajectory and the pair scorer learned
/// (`prospect_train::diagnose`), per weights file, and per source network with
/// `--by-network`.
pub fn diagnose(args: DiagnoseArgs) -> Result<(), CliError> {
    use crate::table::Table;
    let scenarios = crate::eval::scenarios(&args.data, &args.split)?;
    let device = Device::flex();
    let networks = if args.by_network { crate::eval::by_network(&scenarios) } else { BTreeMap::new() };
    let mut report = serde_json::Map::new();
    let mut by_network: BTreeMap<&str, serde_json::Map<String, serde_json::Value>> = BTreeMap::new();
    let mut t = Table::new([
        "model",
        "network",
        "scorer",
        "samples",
        "choices",
        "H(target)",
        "CE − H",
        "uniform CE − H",
        "learned",
        "best pair rank: median",
        "p90",
        "within 6",
    ]);
    let mut per_agent = Table::new([
        "model",
        "network",
        "ranked by",
        "agents",
        "N",
        "best candidate's rank: median",
        "mean",
        "ranked first",
        "entropy of p",
        "uniform (ln N)",
    ]);
    let mut by_motion = Table::new([
        "model",
        "network",
        "the future",
        "share of agents",
        "best candidate's rank: median / mean",
        "ranked first",
        "nearest CV: median / mean",
        "ranked first",
        "best candidate's FDE (median, m)",
        "constant velocity's",
    ]);
    let mut reach = Table::new([
        "model",
        "network",
        "the future",
        "nearest of the T targets",
        "its lane reachable",
        "of the top M targets",
        "spread M, 2 m",
        "spread M, 4 m",
        "of the M trajectories",
        "its score rank of M: median",
        "within the first N",
        "of the N candidates",
    ]);
    let mut collisions = Table::new([
        "model",
        "network",
        "pairs",
        "colliding of N²",
        "mass: target D",
        "pair scores",
        "product",
        "first collides: best pair",
        "pair scores",
        "product",
    ]);
    let mut rules = Table::new([
        "model",
        "network",
        "pairs",
        "with a flagged pair",
        "flagged of N²",
        "mass: target D",
        "pair scores",
        "best pair flagged",
    ]);
    for spec in &args.models {
        let (name, file) = match spec.split_once('=') {
            Some((n, f)) if !n.is_empty() => (n.to_string(), f),
            _ => (spec.clone(), spec.as_str()),
        };
        let predictor = prospect_train::predict::Predictor::load(Path::new(file), &device)?;
        let samples = scenarios
            .par_iter()
            .map(|s| PairInput::new(s, &predictor.config))
            .collect::<Result<Vec<_>, _>>()
            .map_err(prospect_train::ModelError::from)?;
        let d = prospect_train::diagnose::diagnose(&predictor, &samples);
        diagnosis_rows([&mut t, &mut per_agent, &mut by_motion, &mut reach, &mut collisions, &mut rules], [&name, "all"], &d);
        report.insert(name.clone(), serde_json::to_value(&d).expect("serialisable"));
        for (network, indices) in &networks {
            let subset: Vec<PairInput> = indices.iter().map(|&i| samples[i].clone()).collect();
            let d = prospect_train::diagnose::diagnose(&predictor, &subset);
            diagnosis_rows([&mut t, &mut per_agent, &mut by_motion, &mut reach, &mut collisions, &mut rules], [&name, network], &d);
            by_network.entry(network).or_default().insert(name.clone(), serde_json::to_value(&d).expect("serialisable"));
        }
    }
    if args.by_network {
        let by: serde_json::Map<String, serde_json::Value> =
            by_network.into_iter().map(|(n, m)| (n.to_string(), serde_json::Value::Object(m))).collect();
        report.insert("by_network".into(), serde_json::Value::Object(by));
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report).expect("serialisable"));
    } else {
        println!("{} scenarios from {} ({} split)", scenarios.len(), args.data.display(), args.split);
        print!("{}", t.render());
        println!("\nEach agent's N final candidates:");
        print!("{}", per_agent.render());
        println!(
            "\nThe same per what the agent's future does (stopped: slower than {} m/s now; a turn: the last second {}° off the heading now):",
            prospect_train::diagnose::STOPPED_SPEED,
            prospect_train::diagnose::TURN_RAD.to_degrees().round()
        );
        print!("{}", by_motion.render());
        println!(
            "\nHow near the true endpoint each step comes, m (medians; targets: target + offset; spread: M targets at least the radius apart):"
        );
        print!("{}", reach.render());
        println!("\nThe final candidate pairs whose boxes overlap (joint models; firsts before the selection's overlap rule):");
        print!("{}", collisions.render());
        if !rules.is_empty() {
            println!("\nThe final candidate pairs the junction's rule between their targets' links flags (joint models with pair_rule):");
            print!("{}", rules.render());
        }
    }
    Ok(())
}

/// One diagnosis as rows: the scorers and the pair rankings in `t`, the per-agent
/// candidate rankings in `per_agent` and per class of motion in `by_motion`, how near
/// each step of the heads comes per class in `reach`, the colliding pairs in
/// `collisions`, the pairs the junction's rule flags in `rules`; `label` is the model
/// and the network.
fn diagnosis_rows(
    [t, per_agent, by_motion, reach, collisions, rules]: [&mut crate::table::Table; 6],
    label: [&str; 2],
    d: &prospect_train::diagnose::Diagnosis,
) {
    use prospect_train::diagnose::{BestPairRank, ScorerFit};
    let [model, network] = label.map(str::to_string);
    let mut row = |scorer: &str, fit: Option<&ScorerFit>, rank: Option<&BestPairRank>| {
        let fit_cell = |f: &dyn Fn(&ScorerFit) -> String| fit.map_or("-".into(), f);
        let rank_cell = |f: &dyn Fn(&BestPairRank) -> String| rank.map_or("-".into(), f);
        t.row([
            model.clone(),
            network.clone(),
            scorer.to_string(),
            fit.map(|f| f.samples).or(rank.map(|r| r.pairs)).unwrap_or(0).to_string(),
            fit.map(|f| f.choices).or(rank.map(|r| r.n2)).unwrap_or(0).to_string(),
            fit_cell(&|f| format!("{:.3}", f.target_entropy)),
            fit_cell(&|f| format!("{:.3}", f.excess)),
            fit_cell(&|f| format!("{:.3}", f.uniform_excess)),
            fit_cell(&|f| format!("{:.1}%", 100.0 * f.learned())),
            rank_cell(&|r| format!("{:.0} of {}", r.median, r.n2)),
            rank_cell(&|r| format!("{:.0}", r.p90)),
            rank_cell(&|r| format!("{:.1}%", 100.0 * r.within_k)),
        ]);
    };
    if let Some(first) = &d.trajectory_scorer_first_pass {
        row("trajectory (M), first pass", Some(first), None);
        row("trajectory (M), joint block", Some(&d.trajectory_scorer), None);
    } else {
        row("trajectory (M)", Some(&d.trajectory_scorer), None);
    }
    if let (Some(fit), Some(rank)) = (&d.pair_scorer, &d.best_pair_rank_joint) {
        row("pair (N²)", Some(fit), Some(rank));
    }
    let rankings = [
        ("product p_A·p_B (N²)", &d.best_pair_rank_product),
        ("nearest constant velocity (N²)", &d.best_pair_rank_constant_velocity),
    ];
    for (ranking, rank) in rankings {
        if let Some(rank) = rank {
            row(ranking, None, Some(rank));
        }
    }
    if let Some(c) = &d.collisions {
        let share = |x: f64| format!("{:.1}%", 100.0 * x);
        let mut row = vec![model.clone(), network.clone(), c.pairs.to_string()];
        row.extend(
            [c.colliding, c.target_mass, c.joint_mass, c.product_mass, c.best_pair, c.top_joint, c.top_product].map(share),
        );
        collisions.row(row);
    }
    if let Some(r) = &d.pair_rule {
        let share = |x: f64| format!("{:.1}%", 100.0 * x);
        let mut row = vec![model.clone(), network.clone(), r.pairs.to_string()];
        row.extend([r.any, r.flagged, r.target_mass, r.joint_mass, r.best_pair].map(share));
        rules.row(row);
    }
    for (ranking, c) in [("probabilities", &d.best_candidate_rank), ("nearest constant velocity", &d.best_candidate_rank_constant_velocity)] {
        per_agent.row([
            model.clone(),
            network.clone(),
            ranking.into(),
            c.agents.to_string(),
            c.n.to_string(),
            format!("{:.0} of {}", c.median, c.n),
            format!("{:.2}", c.mean),
            format!("{:.1}%", 100.0 * c.first),
            c.entropy.map_or("-".into(), |h| format!("{h:.3}")),
            format!("{:.3}", (c.n as f64).ln()),
        ]);
    }
    for m in &d.by_motion {
        let (p, cv) = (&m.by_probability, &m.by_constant_velocity);
        by_motion.row([
            model.clone(),
            network.clone(),
            m.motion.name().into(),
            format!("{:.1}%", 100.0 * m.share),
            format!("{:.0} / {:.2}", p.median, p.mean),
            format!("{:.1}%", 100.0 * p.first),
            format!("{:.0} / {:.2}", cv.median, cv.mean),
            format!("{:.1}%", 100.0 * cv.first),
            format!("{:.2}", m.best_candidate_fde),
            format!("{:.2}", m.constant_velocity_fde),
        ]);
        let metres = |x: f64| format!("{x:.2}");
        reach.row([
            model.clone(),
            network.clone(),
            m.motion.name().into(),
            metres(m.nearest_target),
            format!("{:.1}%", 100.0 * m.nearest_target_reachable),
            metres(m.nearest_top_m_target),
            metres(m.nearest_spread_target[0]),
            metres(m.nearest_spread_target[1]),
            metres(m.nearest_trajectory),
            format!("{:.0}", m.nearest_trajectory_rank),
            format!("{:.1}%", 100.0 * m.nearest_trajectory_within_n),
            metres(m.best_candidate_fde),
        ]);
    }
}
