//! `prospect bench …`: measurements the docs quote, reproducible by one command.

use crate::CliError;
use crate::info::human_bytes;
use crate::table::{Table, bar};
use clap::Subcommand;
use prospect_core::scenario::Scenario;
use prospect_core::synthetic::{SyntheticConfig, junction_scenario};
use prospect_data::dataset::{Dataset, Split, write_dataset};
use std::path::PathBuf;
use std::time::Instant;

#[derive(Subcommand)]
pub enum BenchCommand {
    /// Time the ProspectNet forward per pair (inputs built beforehand; the median of
    /// --repeat passes over the scenarios after one warm-up pass).
    Forward(crate::forward_bench::ForwardArgs),
    /// The forward against pairs per forward (1 … 256) and the polyline cap, and the
    /// pair scorer decomposed against naive at N = 8 … 64, on the cpu or gpu backend.
    Scaling(crate::scaling_bench::ScalingArgs),
    /// Many predictions in one process with memory watched: fails if resident memory
    /// (or the GPU buffer pool) grows after the warm-up.
    Soak(crate::soak::SoakArgs),
    /// Size on disk and load time (every split, validated) of an existing dataset.
    Load {
        dataset: PathBuf,
        #[arg(long, default_value_t = 3)]
        repeat: u32,
    },
    /// Size on disk and load time of a dataset of synthetic scenarios in shards.
    Shards {
        #[arg(long, default_value_t = 10_000)]
        scenarios: u64,
        /// Scenarios per shard.
        #[arg(long, default_value_t = 1000)]
        shard_size: usize,
        /// Background objects per scene (min, max): the pair always adds 2.
        #[arg(long, num_args = 2, default_values_t = [20usize, 40])]
        background: Vec<usize>,
        /// Where to write the dataset (default: a temporary directory, removed after).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Load repetitions; the best time is reported.
        #[arg(long, default_value_t = 3)]
        repeat: u32,
    },
}

pub fn run(command: BenchCommand) -> Result<(), CliError> {
    match command {
        BenchCommand::Forward(args) => crate::forward_bench::run(args),
        BenchCommand::Scaling(args) => crate::scaling_bench::run(args),
        BenchCommand::Soak(args) => crate::soak::run(args),
        BenchCommand::Load { dataset, repeat } => load(&dataset, repeat),
        BenchCommand::Shards {
            scenarios,
            shard_size,
            background,
            out,
            repeat,
        } => shards(
            scenarios,
            shard_size,
            (background[0], background[1].max(background[0])),
            out,
            repeat,
        ),
    }
}

fn shards(
    count: u64,
    shard_size: usize,
    background: (usize, usize),
    out: Option<PathBuf>,
    repeat: u32,
) -> Result<(), CliError> {
    let config = SyntheticConfig { background };
    let progress = bar(count, "generating");
    let scenarios: Vec<Scenario> = (0..count)
        .map(|seed| {
            progress.inc(1);
            junction_scenario(seed, &config)
        })
        .collect();
    progress.finish_and_clear();

    let temp;
    let dir = match out {
        Some(dir) => dir,
        None => {
            temp =
                std::env::temp_dir().join(format!("prospect-bench-shards-{}", std::process::id()));
            temp
        }
    };
    let json_bytes: u64 = scenarios
        .iter()
        .map(|s| s.to_json_string().len() as u64)
        .sum();
    let started = Instant::now();
    let manifest = write_dataset(
        &dir,
        &[(Split::Train, &scenarios)],
        shard_size,
        "prospect bench shards",
    )?;
    let write_s = started.elapsed().as_secs_f64();
    let bytes = manifest.bytes();

    let mut best = f64::INFINITY;
    for _ in 0..repeat.max(1) {
        let started = Instant::now();
        let loaded = Dataset::open(&dir)?.load(Split::Train)?;
        best = best.min(started.elapsed().as_secs_f64());
        if loaded.len() as u64 != count || loaded != scenarios {
            return Err(CliError::Usage(
                "loaded scenarios differ from the written ones".into(),
            ));
        }
    }
    let tracks: usize = scenarios.iter().map(|s| s.tracks.len()).sum();
    let lanes: usize = scenarios.iter().map(|s| s.map.lanes.len()).sum();
    let n = count.max(1) as f64;

    let mut t = Table::text(["measure", "value"]);
    t.row([
        "scenarios".to_string(),
        format!(
            "{count} in {} shards",
            manifest.splits[&Split::Train].shards.len()
        ),
    ]);
    t.row([
        "objects / lanes per scenario".to_string(),
        format!("{:.1} / {:.1}", tracks as f64 / n, lanes as f64 / n),
    ]);
    t.row(["JSON size (compact)".to_string(), human_bytes(json_bytes)]);
    t.row([
        "shard size".to_string(),
        format!(
            "{} ({:.1} kB / scenario)",
            human_bytes(bytes),
            bytes as f64 / n / 1e3
        ),
    ]);
    t.row(["write time".to_string(), format!("{write_s:.2} s")]);
    t.row([
        "load time (validated, best of {repeat})".replace("{repeat}", &repeat.to_string()),
        format!("{best:.2} s"),
    ]);
    t.row(["threads".to_string(), rayon_threads().to_string()]);
    print!("{}", t.render());
    if !dir.starts_with(std::env::temp_dir()) {
        println!("dataset kept at {}", dir.display());
    } else {
        let _ = std::fs::remove_dir_all(&dir);
    }
    Ok(())
}

fn load(dir: &std::path::Path, repeat: u32) -> Result<(), CliError> {
    let ds = Dataset::open(dir)?;
    let bytes = ds.manifest.bytes();
    let mut best = f64::INFINITY;
    let mut count = 0usize;
    let mut objects = 0usize;
    let mut lanes = 0usize;
    for _ in 0..repeat.max(1) {
        let started = Instant::now();
        let loaded = ds.load_all()?;
        best = best.min(started.elapsed().as_secs_f64());
        count = loaded.iter().map(|(_, v)| v.len()).sum();
        objects = loaded
            .iter()
            .flat_map(|(_, v)| v)
            .map(|s| s.tracks.len())
            .sum();
        lanes = loaded
            .iter()
            .flat_map(|(_, v)| v)
            .map(|s| s.map.lanes.len())
            .sum();
    }
    let n = count.max(1) as f64;
    let mut t = Table::text(["measure", "value"]);
    t.row(["scenarios".to_string(), count.to_string()]);
    t.row([
        "objects / lanes per scenario".to_string(),
        format!("{:.1} / {:.1}", objects as f64 / n, lanes as f64 / n),
    ]);
    t.row([
        "size".to_string(),
        format!(
            "{} ({:.1} kB / scenario)",
            human_bytes(bytes),
            bytes as f64 / n / 1e3
        ),
    ]);
    t.row([
        format!("load time (validated, best of {repeat})"),
        format!("{best:.2} s"),
    ]);
    t.row([
        "per 10,000 scenarios".to_string(),
        format!(
            "{}, {:.2} s",
            human_bytes((bytes as f64 / n * 1e4) as u64),
            best / n * 1e4
        ),
    ]);
    print!("{}", t.render());
    Ok(())
}

fn rayon_threads() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}
