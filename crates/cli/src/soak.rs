//! `prospect bench soak`: many predictions in one process, memory watched (docs/reliability.md).
//! Resident memory (and on the GPU the buffer pool) is sampled after a warm-up and at
//! the end; growth beyond the tolerance is a failure (exit 1).

use std::path::PathBuf;

use clap::Args;
use prospect_core::model::{Mode, Model, block_on};
use prospect_core::scenario::Scenario;
use prospect_data::files::read_scenarios;

use crate::CliError;
use crate::run::{Backend, load_model};

#[derive(Args)]
pub struct SoakArgs {
    #[arg(long, value_enum, default_value_t = Backend::Cpu)]
    backend: Backend,
    #[arg(long, default_value = "weights/joint.safetensors")]
    model: PathBuf,
    /// Scenarios to cycle through.
    #[arg(long, default_value = "data/demo")]
    data: PathBuf,
    #[arg(long, default_value_t = 10_000)]
    calls: usize,
    /// Calls before the baseline sample.
    #[arg(long, default_value_t = 100)]
    warmup: usize,
    /// Allowed growth of resident memory after the warm-up, percent.
    #[arg(long, default_value_t = 5.0)]
    tolerance: f64,
}

/// Resident set size in bytes (Linux; 0 elsewhere).
fn resident_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/statm")
        .ok()
        .and_then(|s| s.split_whitespace().nth(1).and_then(|p| p.parse::<u64>().ok()))
        .map_or(0, |pages| pages * 4096)
}

fn soak<B: prospect_core::model::Backend>(
    model: &Model<B>,
    scenarios: &[Scenario],
    args: &SoakArgs,
    extra: &dyn Fn() -> u64,
) -> Result<(), CliError> {
    let mode = Mode::of_stage(model.config().stage);
    let mut baseline = None;
    let mut peak = 0u64;
    let started = std::time::Instant::now();
    for i in 0..args.calls {
        let p = block_on(model.predict(&scenarios[i % scenarios.len()], mode)).map_err(|source| CliError::Predict {
            path: args.model.clone(),
            source,
        })?;
        if p.pairs.is_empty() {
            return Err(CliError::Usage(format!("call {i}: an empty prediction")));
        }
        if i + 1 == args.warmup.min(args.calls) {
            baseline = Some((resident_bytes(), extra()));
        }
        if i >= args.warmup {
            peak = peak.max(resident_bytes());
        }
    }
    let (rss0, extra0) = baseline.unwrap_or((resident_bytes(), extra()));
    let (rss1, extra1) = (resident_bytes(), extra());
    let growth = 100.0 * (peak.max(rss1) as f64 - rss0 as f64) / rss0.max(1) as f64;
    println!(
        "{} calls on {} in {:.1} s: resident {:.1} MB after {} warm-up calls, peak {:.1} MB after ({growth:+.1}%), end {:.1} MB; pool {extra0} → {extra1} bytes",
        args.calls,
        args.backend.name(),
        started.elapsed().as_secs_f64(),
        rss0 as f64 / 1e6,
        args.warmup,
        peak as f64 / 1e6,
        rss1 as f64 / 1e6,
    );
    if growth > args.tolerance || extra1 > extra0 {
        return Err(CliError::Usage(format!(
            "memory grew after warm-up: resident {growth:+.1}% (tolerance {}%), pool {extra0} → {extra1} bytes",
            args.tolerance
        )));
    }
    Ok(())
}

pub fn run(args: SoakArgs) -> Result<(), CliError> {
    if args.calls <= args.warmup {
        return Err(CliError::Usage(format!(
            "--calls {} with --warmup {}: no call after the warm-up, nothing would be measured",
            args.calls, args.warmup
        )));
    }
    let scenarios = read_scenarios(&args.data)?;
    if scenarios.is_empty() {
        return Err(CliError::Usage(format!("{}: no scenarios", args.data.display())));
    }
    match args.backend {
        Backend::Cpu => soak(&load_model(&args.model)?, &scenarios, &args, &|| 0),
        Backend::Gpu => {
            let model = crate::run::gpu_model(&args.model)?;
            let pool = || model.backend().pool_stats().bytes;
            soak(&model, &scenarios, &args, &pool)
        }
        other => Err(CliError::Usage(format!("soak runs on cpu or gpu, not {}", other.name()))),
    }
}
