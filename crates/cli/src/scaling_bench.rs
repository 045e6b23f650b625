//! `prospect bench scaling`: how a backend's forward scales with the pairs per forward
//! (1 … 256) and the polyline cap, and the pair scorer decomposed against naive at
//! N = 8, 16, 32, 64 (docs/perf.md). Every figure is the median of at least 20 timed
//! calls after a warm-up call; on the GPU a call is one submit and one readback.

use std::time::Instant;

use clap::Args;
use prospect_core::cpu::{CpuBackend, CpuTensor};
use prospect_core::model::backend::{Backend, CandidateSet};
use prospect_core::model::config::ModelConfig;
use prospect_core::model::input::PairInput;
use prospect_core::model::{Mode, Model, Weights, block_on};
use prospect_core::scenario::{FUTURE_STEPS, Scenario};
use prospect_data::files::read_scenarios;
use prospect_wgsl_kernels::{GpuBackend, GpuTensor};

use crate::CliError;
use crate::run::Backend as BackendArg;
use crate::table::Table;

#[derive(Args)]
pub struct ScalingArgs {
    #[arg(long, value_enum, default_value_t = BackendArg::Cpu)]
    backend: BackendArg,
    #[arg(long, default_value = "weights/joint.safetensors")]
    model: std::path::PathBuf,
    #[arg(long, default_value = "data/test/sumo-berlin-test-200.shard")]
    data: std::path::PathBuf,
    /// Timed calls per figure.
    #[arg(long, default_value_t = 20)]
    calls: usize,
    /// Pairs per forward to time.
    #[arg(long, value_delimiter = ',', default_values_t = [1usize, 4, 16, 64, 256])]
    batches: Vec<usize>,
    /// Timed calls for batches above 16 (a software GPU takes minutes per call there).
    #[arg(long)]
    large_batch_calls: Option<usize>,
    #[arg(long)]
    json: bool,
}

/// Median milliseconds of `calls` timed runs of `f` after one untimed run.
fn median_ms(calls: usize, mut f: impl FnMut() -> Result<(), CliError>) -> Result<f64, CliError> {
    f()?;
    let mut times = Vec::with_capacity(calls);
    for _ in 0..calls.max(1) {
        let started = Instant::now();
        f()?;
        times.push(started.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    Ok(times[times.len() / 2])
}

fn err(e: impl std::fmt::Display) -> CliError {
    CliError::Usage(e.to_string())
}

/// `count` pairs, cycling through the scenarios.
fn pairs_of(scenarios: &[Scenario], config: &ModelConfig, count: usize) -> Result<Vec<PairInput>, CliError> {
    let base: Vec<PairInput> = scenarios.iter().map(|s| PairInput::new(s, config).map_err(err)).collect::<Result<_, _>>()?;
    Ok((0..count).map(|i| base[i % base.len()].clone()).collect())
}

struct Row {
    what: String,
    ms: f64,
    per_pair_ms: f64,
}

fn forward_rows<B: Backend>(
    model: &Model<B>,
    label: &str,
    scenarios: &[Scenario],
    batches: &[usize],
    calls: usize,
    large_batch_calls: Option<usize>,
) -> Result<Vec<Row>, CliError> {
    let mut rows = Vec::new();
    for &batch in batches {
        let calls = if batch > 16 { large_batch_calls.unwrap_or(calls) } else { calls };
        let pairs = pairs_of(scenarios, model.config(), batch)?;
        let refs: Vec<&PairInput> = pairs.iter().collect();
        let forward = model.forward();
        let ms = median_ms(calls, || block_on(forward.run(&refs, Mode::Joint)).map(|_| ()).map_err(err))?;
        rows.push(Row {
            what: format!("{label}, {batch} pair(s) per forward ({calls} calls)"),
            ms,
            per_pair_ms: ms / batch as f64,
        });
    }
    Ok(rows)
}

/// N candidates per agent for `batch` rows, spread out (the scorer's cost does not
/// depend on the values).
fn candidates(n: usize, batch: usize, seed: u32) -> CandidateSet<CpuTensor> {
    let mut s = seed;
    let mut next = move || {
        s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        (s >> 8) as f32 / (1u32 << 24) as f32 - 0.5
    };
    CandidateSet {
        trajectories: CpuTensor::new((0..batch * n * FUTURE_STEPS * 2).map(|_| next() * 80.0).collect(), &[batch, n, FUTURE_STEPS, 2]),
        probs: CpuTensor::new(vec![1.0 / n as f32; batch * n], &[batch, n]),
        targets: CpuTensor::new((0..batch * n).map(|i| (i % n) as f32).collect(), &[batch, n]),
        margins: CpuTensor::new(vec![1.0; batch * 2], &[batch, 2]),
    }
}

fn pair_rows(backend: BackendArg, calls: usize, gpu: Option<&GpuBackend>) -> Result<Vec<Row>, CliError> {
    let batch = 16;
    let mut rows = Vec::new();
    for n in [8usize, 16, 32, 64] {
        let config = ModelConfig {
            n,
            m: n.max(50),
            ..ModelConfig::default()
        };
        let weights = Weights::random(&config, 1);
        let (a, b) = (candidates(n, batch, 1), candidates(n, batch, 2));
        let h = config.hidden;
        let agent = CpuTensor::new((0..batch * h).map(|i| ((i % 7) as f32 - 3.0) / 3.0).collect(), &[batch, h]);
        let (split, naive) = match (backend, gpu) {
            (BackendArg::Gpu, Some(gpu)) => {
                let params = gpu.prepare(&weights.params(), &config).map_err(err)?;
                let up = |c: &CandidateSet<CpuTensor>| -> Result<CandidateSet<GpuTensor>, CliError> {
                    Ok(CandidateSet {
                        trajectories: gpu.upload(&c.trajectories.data, &c.trajectories.shape).map_err(err)?,
                        probs: gpu.upload(&c.probs.data, &c.probs.shape).map_err(err)?,
                        targets: gpu.upload(&c.targets.data, &c.targets.shape).map_err(err)?,
                        margins: gpu.upload(&c.margins.data, &c.margins.shape).map_err(err)?,
                    })
                };
                let (ga, gb) = (up(&a)?, up(&b)?);
                let g_agent = gpu.upload(&agent.data, &agent.shape).map_err(err)?;
                let split = median_ms(calls, || {
                    let l = gpu.pair_scorer(&params, &ga, &gb, [&g_agent, &g_agent], None).map_err(err)?;
                    block_on(gpu.read(&[&l])).map(|_| ()).map_err(err)
                })?;
                let naive = median_ms(calls, || {
                    let l = gpu.pair_scorer_naive(&params, &ga, &gb, [&g_agent, &g_agent], None).map_err(err)?;
                    block_on(gpu.read(&[&l])).map(|_| ()).map_err(err)
                })?;
                (split, naive)
            }
            _ => {
                let cpu = CpuBackend::new();
                let params = cpu.prepare(&weights.params(), &config).map_err(err)?;
                let agents = [&agent, &agent];
                let split = median_ms(calls, || cpu.pair_scorer(&params, &a, &b, agents, None).map(|_| ()).map_err(err))?;
                let naive = median_ms(calls, || cpu.pair_scorer_naive(&params, &a, &b, agents, None).map(|_| ()).map_err(err))?;
                (split, naive)
            }
        };
        for (form, ms) in [("decomposed", split), ("naive", naive)] {
            rows.push(Row {
                what: format!("pair scorer {form}, N = {n} ({} pairs) × {batch}", n * n),
                ms,
                per_pair_ms: ms / batch as f64,
            });
        }
    }
    Ok(rows)
}

pub fn run(args: ScalingArgs) -> Result<(), CliError> {
    let scenarios = read_scenarios(&args.data)?;
    let weights = Weights::from_safetensors(&crate::run::read_weights(&args.model)?).map_err(|source| CliError::Weights {
        path: args.model.clone(),
        source,
    })?;
    let batches = args.batches.clone();
    let polylines = [16usize, 32, 64, 128];
    let mut rows = Vec::new();
    let mut adapter = "the CPU (1 thread)".to_string();
    let gpu = match args.backend {
        BackendArg::Gpu => Some(block_on(GpuBackend::create())?),
        BackendArg::Cpu => None,
        other => return Err(CliError::Usage(format!("bench scaling runs on cpu or gpu, not {}", other.name()))),
    };
    match &gpu {
        Some(_) => {
            let make = |w: &Weights| -> Result<Model<GpuBackend>, CliError> {
                Ok(Model::new(block_on(GpuBackend::create())?, w)?)
            };
            let model = make(&weights)?;
            adapter = model.backend().context().describe();
            rows.extend(forward_rows(&model, "joint model", &scenarios, &batches, args.calls, args.large_batch_calls)?);
            for &p in &polylines {
                let mut config = weights.config.clone();
                config.features.max_polylines = p;
                rows.extend(forward_rows(&make(&Weights::random(&config, 2))?, &format!("{p} polylines"), &scenarios, &[16], args.calls, None)?);
            }
        }
        None => {
            let model = Model::on_cpu(&weights);
            rows.extend(forward_rows(&model, "joint model", &scenarios, &batches, args.calls, args.large_batch_calls)?);
            for &p in &polylines {
                let mut config = weights.config.clone();
                config.features.max_polylines = p;
                rows.extend(forward_rows(&Model::on_cpu(&Weights::random(&config, 2)), &format!("{p} polylines"), &scenarios, &[16], args.calls, None)?);
            }
        }
    }
    rows.extend(pair_rows(args.backend, args.calls, gpu.as_ref())?);
    if args.json {
        let out: Vec<serde_json::Value> = rows
            .iter()
            .map(|r| serde_json::json!({"what": r.what, "median_ms": r.ms, "ms_per_pair": r.per_pair_ms, "backend": args.backend.name(), "adapter": adapter}))
            .collect();
        println!("{}", serde_json::Value::Array(out));
        return Ok(());
    }
    println!("{} on {adapter}; medians of {} timed calls", args.backend.name(), args.calls);
    let mut t = Table::new(["what", "median per call (ms)", "per pair (ms)"]);
    for r in &rows {
        t.row([r.what.clone(), format!("{:.3}", r.ms), format!("{:.4}", r.per_pair_ms)]);
    }
    print!("{}", t.render());
    Ok(())
}
