//! `prospect predict`: joint predictions of every scenario of an input, as JSON Lines.

use crate::CliError;
use clap::Args;
use prospect_core::metrics::eval::constant_velocity;
use prospect_data::files::read_scenarios;
use std::io::Write;
use std::path::PathBuf;

#[derive(Args)]
pub struct PredictArgs {
    /// Scenario JSON, shard, dataset or JSON directory.
    input: PathBuf,
    /// `constant-velocity` (built in); trained models come with the model crates.
    #[arg(long)]
    model: String,
    #[arg(long)]
    out: PathBuf,
}

pub fn run(args: PredictArgs) -> Result<(), CliError> {
    if args.model != "constant-velocity" {
        return Err(CliError::Usage(format!(
            "--model {}: this build predicts with `constant-velocity` only (trained ProspectNet weights are not part of it yet)",
            args.model
        )));
    }
    let scenarios = read_scenarios(&args.input)?;
    let io = |source| CliError::Io {
        path: args.out.clone(),
        source,
    };
    let mut out = std::io::BufWriter::new(std::fs::File::create(&args.out).map_err(io)?);
    for s in &scenarios {
        let record = constant_velocity(s)?;
        writeln!(
            out,
            "{}",
            serde_json::to_string(&record).expect("serialisable")
        )
        .map_err(io)?;
    }
    out.flush().map_err(io)?;
    println!(
        "wrote predictions of {} scenario(s) to {}",
        scenarios.len(),
        args.out.display()
    );
    Ok(())
}
