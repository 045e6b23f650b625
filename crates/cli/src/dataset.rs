//! `prospect dataset …`: building datasets.

use crate::CliError;
use crate::table::{Table, bar};
use clap::Subcommand;
use indicatif::ProgressBar;
use prospect_data::dataset::{Split, append_simulation};
use prospect_data::sumo::simulate::{NetSource, SimulationConfig};
use prospect_data::sumo::{Phase, RunConfig, run};
use std::cell::RefCell;
use std::path::PathBuf;

#[derive(Subcommand)]
pub enum DatasetCommand {
    /// Simulate traffic on a road network with SUMO and mine interactive pairs.
    ///
    /// NET is a `.net.xml[.gz]` file, `shipped:NAME` (a real network inside the SUMO
    /// package: berlin, braunschweig, ingolstadt, berlin-a10) or `generated:NAME`
    /// (netgenerate: grid-priority, grid-rbl, grid-tls, spider, random, grid-3x3).
    /// SUMO 1.28.0 is installed into the cache directory on first use.
    Sumo {
        #[arg(long)]
        net: String,
        /// Simulated hours (after the warm-up).
        #[arg(long, default_value_t = 1.0)]
        hours: f64,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// The dataset directory (created, or extended: a rerun of the same net and
        /// seed replaces its shards).
        #[arg(long)]
        out: PathBuf,
        /// Which split the scenarios go to.
        #[arg(long, default_value = "train", value_parser = ["train", "val", "test"])]
        split: String,
        /// Seconds simulated before recording starts.
        #[arg(long, default_value_t = 120.0)]
        warmup: f64,
        /// Vehicles inserted per second per km² (bounded to 0.45–4 veh/s).
        #[arg(long, default_value_t = 0.75)]
        demand: f64,
        #[arg(long, default_value_t = 500)]
        shard_size: usize,
        /// Where SUMO's files go (default: OUT/.work).
        #[arg(long)]
        work: Option<PathBuf>,
    },
}

pub fn run_command(command: DatasetCommand) -> Result<(), CliError> {
    match command {
        DatasetCommand::Sumo {
            net,
            hours,
            seed,
            out,
            split,
            warmup,
            demand,
            shard_size,
            work,
        } => {
            let source = NetSource::parse(&net).map_err(CliError::Usage)?;
            if !(hours > 0.0 && hours.is_finite()) {
                return Err(CliError::Usage(format!("--hours {hours} must be positive")));
            }
            let split = Split::parse(&split).expect("clap checked the value");
            let config = RunConfig {
                simulation: SimulationConfig {
                    hours,
                    seed,
                    warmup_s: warmup,
                    demand_per_km2: demand,
                    ..Default::default()
                },
                ..Default::default()
            };
            let work = work.unwrap_or_else(|| out.join(".work"));
            let sim_bar: RefCell<Option<ProgressBar>> = RefCell::new(None);
            let spinner = crate::table::spinner(format!("{}: preparing", source.name()));
            let result = run(&source, &work, &config, &|phase| match phase {
                Phase::Step(text) => {
                    if let Some(b) = sim_bar.borrow_mut().take() {
                        b.finish_and_clear();
                    }
                    spinner.set_message(format!("{}: {text}", source.name()));
                }
                Phase::Simulated { seconds, end } => {
                    let mut slot = sim_bar.borrow_mut();
                    let b = slot.get_or_insert_with(|| bar(end.round() as u64, "simulating s"));
                    b.set_position(seconds.round() as u64);
                }
            });
            if let Some(b) = sim_bar.borrow_mut().take() {
                b.finish_and_clear();
            }
            spinner.finish_and_clear();
            let done = result.map_err(|e| CliError::Usage(e.to_string()))?;
            let generator = format!("prospect dataset sumo {}", env!("CARGO_PKG_VERSION"));
            let record = done.record.clone();
            append_simulation(
                &out,
                split,
                &done.scenarios,
                done.record,
                shard_size,
                &generator,
            )?;
            let mut t = Table::text([
                "network",
                "seed",
                "split",
                "simulated",
                "vehicles",
                "teleport splits",
                "pairs",
            ]);
            t.row([
                record.network.clone(),
                record.seed.to_string(),
                split.name().to_string(),
                format!("{:.2} h", record.simulated_s / 3600.0),
                record.vehicles.to_string(),
                record.teleport_splits.to_string(),
                record.pairs.to_string(),
            ]);
            print!("{}", t.render());
            println!(
                "dataset: {} (SUMO files in {})",
                out.display(),
                done.work_dir.display()
            );
            Ok(())
        }
    }
}
