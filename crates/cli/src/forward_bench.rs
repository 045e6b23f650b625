//! `prospect bench forward`: the forward per pair on one backend, inputs built
//! beforehand; every forward (one batch of pairs: on the GPU one submit and one
//! readback) is timed, over `--repeat` passes after one warm-up pass, and the median
//! forward divided by its pairs is reported (docs/perf.md).

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use prospect_core::model::Mode;
use prospect_core::model::block_on;
use prospect_core::model::input::PairInput;
use prospect_data::files::read_scenarios;

use crate::CliError;
use crate::run::{Backend, RunArgs, load_model};
use crate::table::Table;

#[derive(Args)]
pub struct ForwardArgs {
    /// Weights file.
    #[arg(long, default_value = "weights/joint.safetensors")]
    model: PathBuf,
    /// Scenarios (any input `prospect` reads).
    #[arg(long, default_value = "data/test/sumo-berlin-test-200.shard")]
    data: PathBuf,
    /// Use the first this many scenarios.
    #[arg(long, default_value_t = 50)]
    count: usize,
    /// Pairs per forward.
    #[arg(long, default_value_t = 1)]
    batch: usize,
    /// Timed passes over the scenarios.
    #[arg(long, default_value_t = 5)]
    repeat: usize,
    #[command(flatten)]
    run: RunArgs,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
}

/// What a timed run measured.
pub struct Timing {
    /// Milliseconds per pair of every timed forward.
    pub passes_ms: Vec<f64>,
    /// FLOPs per pair the backend actually executed, when it counts them.
    pub flops_per_pair: Option<f64>,
    /// What ran, for the report (threads, adapter).
    pub detail: String,
}

/// Times `forward` (one call per batch of pairs) over `pairs`, `repeat` times after
/// one untimed pass; milliseconds per pair of every timed call.
pub fn time_passes(
    pairs: &[PairInput],
    batch: usize,
    repeat: usize,
    mut forward: impl FnMut(&[&PairInput]) -> Result<(), CliError>,
) -> Result<Vec<f64>, CliError> {
    let refs: Vec<&PairInput> = pairs.iter().collect();
    let mut calls = Vec::new();
    for pass in 0..=repeat.max(1) {
        for chunk in refs.chunks(batch.max(1)) {
            let started = Instant::now();
            forward(chunk)?;
            if pass > 0 {
                calls.push(started.elapsed().as_secs_f64() * 1e3 / chunk.len() as f64);
            }
        }
    }
    Ok(calls)
}

pub fn run(args: ForwardArgs) -> Result<(), CliError> {
    let mut scenarios = read_scenarios(&args.data)?;
    scenarios.truncate(args.count);
    if scenarios.is_empty() {
        return Err(CliError::Usage(format!("{}: no scenarios", args.data.display())));
    }
    let (timing, mode) = match args.run.backend {
        Backend::Cpu => {
            let model = load_model(&args.model)?;
            let before = model.backend().flops();
            let (passes, mode, pairs) = time_model(&args, &scenarios, &model)?;
            let runs = (args.repeat.max(1) + 1) * pairs;
            let timing = Timing {
                passes_ms: passes,
                flops_per_pair: Some((model.backend().flops() - before) as f64 / runs as f64),
                detail: "1 thread".into(),
            };
            (timing, mode)
        }
        Backend::Gpu => {
            let model = crate::run::gpu_model(&args.model)?;
            let (passes, mode, _) = time_model(&args, &scenarios, &model)?;
            let timing = Timing {
                passes_ms: passes,
                flops_per_pair: None,
                detail: model.backend().context().describe(),
            };
            (timing, mode)
        }
        Backend::Burn | Backend::BurnWgpu => burn_timing(&args, &scenarios)?,
    };
    report(&args, mode, &timing);
    Ok(())
}

/// Times `model`'s forward over the scenarios: per-forward milliseconds per pair, the
/// mode, the number of pairs.
fn time_model<B: prospect_core::model::Backend>(
    args: &ForwardArgs,
    scenarios: &[prospect_core::Scenario],
    model: &prospect_core::model::Model<B>,
) -> Result<(Vec<f64>, Mode, usize), CliError> {
    let mode = args.run.mode_for(model.config());
    model.check_mode(mode).map_err(|source| CliError::Predict {
        path: args.model.clone(),
        source,
    })?;
    let pairs = inputs(scenarios, model.config())?;
    let forward = model.forward();
    let passes = time_passes(&pairs, args.batch, args.repeat, |chunk| {
        block_on(forward.run(chunk, mode)).map(|_| ()).map_err(|e| CliError::Usage(e.to_string()))
    })?;
    Ok((passes, mode, pairs.len()))
}

fn inputs(scenarios: &[prospect_core::Scenario], config: &prospect_core::model::config::ModelConfig) -> Result<Vec<PairInput>, CliError> {
    scenarios
        .iter()
        .map(|s| {
            PairInput::new(s, config).map_err(|e| CliError::Usage(format!("scenario {}: {e}", s.scenario_id)))
        })
        .collect()
}

#[cfg(feature = "model")]
fn burn_timing(args: &ForwardArgs, scenarios: &[prospect_core::Scenario]) -> Result<(Timing, Mode), CliError> {
    use crate::model::TrainBackend;
    let device = match args.run.backend {
        Backend::BurnWgpu => TrainBackend::BurnWgpu.device()?,
        _ => TrainBackend::Burn.device()?,
    };
    let predictor = prospect_train::predict::Predictor::load(&args.model, &device)?;
    let mode = args.run.mode_for(&predictor.config);
    predictor.check_mode(mode)?;
    let pairs = inputs(scenarios, &predictor.config)?;
    let passes = time_passes(&pairs, args.batch, args.repeat, |chunk| {
        predictor.predict_samples(chunk, mode);
        Ok(())
    })?;
    let threads = std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "default".into());
    Ok((
        Timing {
            passes_ms: passes,
            flops_per_pair: None,
            detail: format!("RAYON_NUM_THREADS={threads}"),
        },
        mode,
    ))
}

#[cfg(not(feature = "model"))]
fn burn_timing(args: &ForwardArgs, _: &[prospect_core::Scenario]) -> Result<(Timing, Mode), CliError> {
    Err(CliError::Usage(format!(
        "--backend {}: this build has no burn backend (built without the `model` feature)",
        args.run.backend.name()
    )))
}

fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    if v.is_empty() { f64::NAN } else { v[v.len() / 2] }
}

fn report(args: &ForwardArgs, mode: Mode, timing: &Timing) {
    let ms = median(&timing.passes_ms);
    let min = timing.passes_ms.iter().copied().fold(f64::INFINITY, f64::min);
    let mflop = timing.flops_per_pair.map(|f| f / 1e6);
    let gflops = timing.flops_per_pair.map(|f| f / (ms * 1e-3) / 1e9);
    if args.json {
        let out = serde_json::json!({
            "backend": args.run.backend.name(),
            "detail": timing.detail,
            "mode": mode.name(),
            "model": args.model.display().to_string(),
            "pairs": args.count,
            "batch": args.batch,
            "timed_forwards": timing.passes_ms.len(),
            "median_ms_per_pair": ms,
            "min_ms_per_pair": min,
            "mflop_per_pair": mflop,
            "gflop_per_s": gflops,
        });
        println!("{out}");
        return;
    }
    let mut t = Table::text(["measure", "value"]);
    t.row(["backend".to_string(), format!("{} ({})", args.run.backend.name(), timing.detail)]);
    t.row(["mode".to_string(), mode.name().to_string()]);
    t.row(["pairs, batch".to_string(), format!("{} pairs, {} per forward, {} timed forwards", args.count, args.batch, timing.passes_ms.len())]);
    t.row(["median per pair".to_string(), format!("{ms:.3} ms (best forward {min:.3} ms per pair)")]);
    if let (Some(m), Some(g)) = (mflop, gflops) {
        t.row(["executed per pair".to_string(), format!("{m:.1} MFLOP ({g:.1} GFLOP/s)")]);
    }
    print!("{}", t.render());
}
