//! `prospect`: the ProspectNet command line.

mod bench;
mod dataset;
mod eval;
mod forward_bench;
mod info;
#[cfg(feature = "model")]
mod model;
mod picture;
mod predict;
mod run;
mod scaling_bench;
mod soak;
mod table;
mod targets;
mod turn_cues;
mod womd;

use clap::{Parser, Subcommand, ValueEnum};
use prospect_core::render::{RenderOptions, ViewFrame};
use prospect_core::scenario::Scenario;
use prospect_data::files::{InputError, read_scenarios};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "prospect",
    version,
    about = "ProspectNet: joint motion prediction for interacting agent pairs"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Summarise a scenario JSON file, a shard, a dataset directory or a directory of JSON files.
    Info {
        /// The input; omit it with --model.
        #[arg(required_unless_present = "model")]
        path: Option<PathBuf>,
        /// A ProspectNet weights file (or `default`, the default config): its config,
        /// parameter count and FLOPs per joint forward of one pair.
        #[arg(long)]
        model: Option<String>,
    },
    /// Convert between scenario JSON (file or directory) and binary shards, both ways.
    ///
    /// OUT ending in `.shard` writes one shard; OUT ending in `.json` (one scenario)
    /// writes one JSON file; anything else is a directory of JSON files.
    Convert { input: PathBuf, output: PathBuf },
    /// Draw a scenario as SVG or PNG (by the output's extension), in the paper's look.
    Render {
        /// Scenario JSON, shard, dataset or JSON directory.
        input: PathBuf,
        #[arg(short, long)]
        output: PathBuf,
        /// Which scenario of a multi-scenario input (0-based).
        #[arg(long, conflicts_with = "id")]
        index: Option<usize>,
        /// Which scenario of a multi-scenario input, by scenario id.
        #[arg(long)]
        id: Option<String>,
        #[arg(long, value_enum, default_value_t = FrameArg::AgentA)]
        frame: FrameArg,
        #[arg(long, default_value_t = 960)]
        width: u32,
        #[arg(long, default_value_t = 720)]
        height: u32,
        /// Pixel density of PNG output (2 = print quality).
        #[arg(long, default_value_t = 2.0)]
        scale: f32,
        /// Draw a predictions file's pairs for the scenario, as a panel titled NAME:
        /// NAME=FILE (JSON Lines). Repeatable: the panels sit side by side.
        #[arg(long = "predictions")]
        predictions: Vec<String>,
    },
    /// Generate synthetic junction scenes (one agent yields to the other) as JSON files,
    /// or as one shard when OUT ends in `.shard`.
    Synthetic {
        #[arg(long, default_value_t = 20)]
        count: u64,
        #[arg(long, default_value_t = 0)]
        first_seed: u64,
        #[arg(long)]
        out: PathBuf,
    },
    /// Predict the interactive pair of every scenario (JSON Lines, one object per scenario).
    Predict(predict::PredictArgs),
    /// WOMD interactive metrics (minADE, minFDE, MR, Overlap, mAP at 3/5/8 s) of the
    /// constant-velocity baseline and of any predictions files.
    Eval(eval::EvalArgs),
    /// The ceiling of the data: joint minFDE / MR of K = 6 pairs when an oracle knows the
    /// route, the exact path or the signal switch times and only the speed is guessed.
    Ceiling(eval::CeilingArgs),
    /// Compare two predictions files by the parity rules (docs/inference.md): pairs and
    /// candidates within 1e-3 m and 1e-4, near-ties counted; exits non-zero on a
    /// disagreement no near-tie explains.
    Compare { reference: PathBuf, other: PathBuf },
    /// Best-mode displacement of the target candidates for several sampling parameter sets.
    Targets(targets::TargetsArgs),
    /// Train ProspectNet on a dataset: the marginal stage, then the joint stage from its
    /// weights, the marginal baseline and the ablation (docs/training.md).
    #[cfg(feature = "model")]
    Train(model::TrainArgs),
    /// Whether the scorers learned: cross-entropy against the soft training targets
    /// minus their entropy, beside a uniform guess, and the best pair's rank among the
    /// N² (docs/training.md).
    #[cfg(feature = "model")]
    Diagnose(model::DiagnoseArgs),
    /// Import Waymo Open Motion Dataset TFRecord files into a dataset of shards.
    ImportWomd(womd::ImportArgs),
    /// Build datasets (SUMO simulation and pair mining).
    #[command(subcommand)]
    Dataset(dataset::DatasetCommand),
    /// Benchmarks whose figures the docs quote.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
}

#[derive(Clone, Copy, ValueEnum)]
enum FrameArg {
    /// Agent A's frame at the current step (A heads right), as in the paper's figures.
    AgentA,
    /// World axes.
    World,
}

#[derive(Debug, thiserror::Error)]
pub enum CliError {
    #[error(transparent)]
    Input(#[from] InputError),
    #[error(transparent)]
    Scenario(#[from] prospect_core::ScenarioError),
    #[error(transparent)]
    ModelInput(#[from] prospect_core::model::input::InputError),
    #[error(transparent)]
    Dataset(#[from] prospect_data::DatasetError),
    #[error(transparent)]
    Shard(#[from] prospect_data::ShardError),
    #[error(transparent)]
    RightOfWay(#[from] prospect_data::sumo::right_of_way::RightOfWayError),
    #[error(transparent)]
    Eval(#[from] prospect_core::metrics::eval::EvalError),
    #[error(transparent)]
    Womd(#[from] prospect_data::womd::WomdError),
    #[error("{0}")]
    Picture(String),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{0}")]
    Usage(String),
    #[error("{path}: {source}")]
    Weights {
        path: PathBuf,
        source: prospect_core::model::WeightsError,
    },
    #[error(transparent)]
    Gpu(#[from] prospect_wgsl_kernels::GpuError),
    #[error("{path}: {source}")]
    Predict {
        path: PathBuf,
        source: prospect_core::model::PredictError,
    },
    #[cfg(feature = "model")]
    #[error(transparent)]
    Model(#[from] prospect_train::ModelError),
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Info { path, model } => match (path, model) {
            (_, Some(model)) => info::model(&model),
            (Some(path), None) => info::run(&path),
            (None, None) => unreachable!("clap requires one"),
        },
        Command::Convert { input, output } => {
            let spinner = table::spinner(format!("converting {}", input.display()));
            let done = prospect_data::convert(&input, &output)?;
            spinner.finish_and_clear();
            println!(
                "wrote {} scenario(s) to {}",
                done.scenarios,
                output.display()
            );
            Ok(())
        }
        Command::Render {
            input,
            output,
            index,
            id,
            frame,
            width,
            height,
            scale,
            predictions,
        } => {
            let scenario = pick(read_scenarios(&input)?, index, id.as_deref())?;
            let frame = match frame {
                FrameArg::AgentA => ViewFrame::AgentA,
                FrameArg::World => ViewFrame::World,
            };
            let options = RenderOptions {
                frame,
                width,
                height,
                ..RenderOptions::default()
            };
            let svg = if predictions.is_empty() {
                prospect_core::render::render_svg(&scenario, &options)?
            } else {
                let mut panels = Vec::new();
                for spec in &predictions {
                    let (name, file) = spec
                        .split_once('=')
                        .unwrap_or((spec.as_str(), spec.as_str()));
                    let text = std::fs::read_to_string(file).map_err(|source| CliError::Io {
                        path: file.into(),
                        source,
                    })?;
                    let records = prospect_core::metrics::eval::parse_predictions(name, &text)?;
                    let record = records.get(&scenario.scenario_id).cloned().ok_or_else(|| {
                        CliError::Usage(format!(
                            "{file}: no predictions for scenario {}",
                            scenario.scenario_id
                        ))
                    })?;
                    panels.push((name.to_string(), record));
                }
                let panels: Vec<(&str, &prospect_core::metrics::eval::PredictionRecord)> =
                    panels.iter().map(|(n, r)| (n.as_str(), r)).collect();
                prospect_core::render::render_predictions_svg(&scenario, &options, &panels)?
            };
            picture::write(&svg, &output, scale)?;
            println!("wrote {} ({})", output.display(), scenario.scenario_id);
            Ok(())
        }
        Command::Synthetic {
            count,
            first_seed,
            out,
        } => {
            let config = prospect_core::synthetic::SyntheticConfig::default();
            let scenarios: Vec<Scenario> = (first_seed..first_seed + count)
                .map(|seed| prospect_core::synthetic::junction_scenario(seed, &config))
                .collect();
            if out
                .extension()
                .is_some_and(|e| e == prospect_data::shard::SHARD_EXTENSION)
            {
                prospect_data::write_shard(&out, &scenarios)?;
            } else {
                prospect_data::files::write_json_dir(&out, &scenarios)?;
            }
            println!(
                "wrote {} synthetic scenario(s) to {}",
                scenarios.len(),
                out.display()
            );
            Ok(())
        }
        Command::Bench(command) => bench::run(command),
        Command::Dataset(command) => dataset::run_command(command),
        Command::Eval(args) => eval::run(args),
        Command::Ceiling(args) => eval::ceiling(args),
        Command::Compare { reference, other } => compare(&reference, &other),
        Command::Predict(args) => predict::run(args),
        Command::ImportWomd(args) => womd::run(args),
        Command::Targets(args) => targets::run(args),
        #[cfg(feature = "model")]
        Command::Train(args) => model::train(args),
        #[cfg(feature = "model")]
        Command::Diagnose(args) => model::diagnose(args),
    }
}

fn compare(reference: &std::path::Path, other: &std::path::Path) -> Result<(), CliError> {
    use prospect_core::model::compare::{Tolerances, compare};
    let read = |path: &std::path::Path| -> Result<Vec<prospect_core::metrics::eval::PredictionRecord>, CliError> {
        let text = std::fs::read_to_string(path).map_err(|source| CliError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let name = path.display().to_string();
        Ok(prospect_core::metrics::eval::parse_predictions(&name, &text)?.into_values().collect())
    };
    let result = compare(&read(reference)?, &read(other)?, &Tolerances::default());
    println!("{}", result.summary());
    if result.passed() {
        Ok(())
    } else {
        Err(CliError::Usage(format!(
            "{} and {} disagree beyond the parity tolerances in {} scenario(s)",
            reference.display(),
            other.display(),
            result.failures.len()
        )))
    }
}

fn pick(
    scenarios: Vec<Scenario>,
    index: Option<usize>,
    id: Option<&str>,
) -> Result<Scenario, CliError> {
    let count = scenarios.len();
    if let Some(id) = id {
        return scenarios
            .into_iter()
            .find(|s| s.scenario_id == id)
            .ok_or_else(|| CliError::Usage(format!("no scenario with id {id:?} among {count}")));
    }
    let index = index.unwrap_or(0);
    scenarios.into_iter().nth(index).ok_or_else(|| {
        CliError::Usage(format!(
            "--index {index} is out of range: the input holds {count} scenario(s)"
        ))
    })
}
