//! `prospect predict`: joint predictions of every scenario of an input, as JSON Lines
//! or as a WOMD challenge submission.

use crate::CliError;
use clap::{Args, ValueEnum};
use prospect_data::files::read_scenarios;
use prospect_data::womd::{SubmissionInfo, submission};
use prost::Message;
use std::io::Write;
use std::path::PathBuf;

#[derive(Args)]
pub struct PredictArgs {
    /// Scenario JSON, shard, dataset, JSON directory or WOMD TFRecord.
    input: PathBuf,
    /// `constant-velocity` or `kinematic` (built in, docs/metrics.md), or a ProspectNet
    /// weights file (`.safetensors`).
    #[arg(long)]
    model: String,
    /// Also write each agent's marginal candidates (a weights file's N, the kinematic
    /// baseline's six modes).
    #[arg(long)]
    candidates: bool,
    #[command(flatten)]
    run: crate::run::RunArgs,
    #[arg(long)]
    out: PathBuf,
    #[arg(long, value_enum, default_value_t = Format::Jsonl)]
    format: Format,
    /// Submission fields (with --format womd-submission).
    #[arg(long, default_value = "")]
    account_name: String,
    #[arg(long, default_value = "")]
    method_name: String,
    /// Repeatable.
    #[arg(long = "author")]
    authors: Vec<String>,
    #[arg(long, default_value = "")]
    affiliation: String,
    #[arg(long, default_value = "")]
    description: String,
    #[arg(long, default_value = "")]
    method_link: String,
    #[arg(long)]
    uses_lidar_data: bool,
    #[arg(long)]
    uses_camera_data: bool,
    #[arg(long)]
    uses_public_model_pretraining: bool,
    /// Repeatable.
    #[arg(long = "public-model-name")]
    public_model_names: Vec<String>,
    #[arg(long, default_value = "")]
    num_model_parameters: String,
}

#[derive(Clone, Copy, ValueEnum)]
enum Format {
    /// One JSON object per scenario (docs/metrics.md).
    Jsonl,
    /// A serialized `MotionChallengeSubmission` (INTERACTION_PREDICTION).
    WomdSubmission,
}

pub fn run(args: PredictArgs) -> Result<(), CliError> {
    let scenarios = read_scenarios(&args.input)?;
    let mut records = crate::run::predict_model(&args.model, args.run, &scenarios)?;
    if !args.candidates {
        for r in &mut records {
            r.candidates = None;
        }
    }
    let io = |source| CliError::Io {
        path: args.out.clone(),
        source,
    };
    match args.format {
        Format::Jsonl => {
            let mut out = std::io::BufWriter::new(std::fs::File::create(&args.out).map_err(io)?);
            for record in &records {
                writeln!(
                    out,
                    "{}",
                    serde_json::to_string(record).expect("serialisable")
                )
                .map_err(io)?;
            }
            out.flush().map_err(io)?;
        }
        Format::WomdSubmission => {
            let info = SubmissionInfo {
                account_name: args.account_name.clone(),
                method_name: args.method_name.clone(),
                authors: args.authors.clone(),
                affiliation: args.affiliation.clone(),
                description: args.description.clone(),
                method_link: args.method_link.clone(),
                uses_lidar_data: args.uses_lidar_data,
                uses_camera_data: args.uses_camera_data,
                uses_public_model_pretraining: args.uses_public_model_pretraining,
                public_model_names: args.public_model_names.clone(),
                num_model_parameters: args.num_model_parameters.clone(),
            };
            std::fs::write(&args.out, submission(&records, &info)?.encode_to_vec()).map_err(io)?;
        }
    }
    println!(
        "wrote predictions of {} scenario(s) to {}",
        scenarios.len(),
        args.out.display()
    );
    Ok(())
}
