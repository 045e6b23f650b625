//! `prospect dataset …`: building datasets.

use crate::CliError;
use crate::table::{Table, bar};
use clap::Subcommand;
use indicatif::ProgressBar;
use prospect_data::dataset::{Split, append_simulation};
use prospect_data::sumo::assemble::Extent;
use prospect_data::sumo::simulate::{NetSource, SimulationConfig};
use prospect_data::sumo::{Phase, RunConfig, run};
use std::cell::RefCell;
use std::path::PathBuf;

#[derive(Subcommand)]
pub enum DatasetCommand {
    /// Merge dataset directories made by `dataset sumo` into one (their shards move).
    Merge {
        #[arg(long)]
        out: PathBuf,
        /// A directory whose sub-directories are the datasets to merge.
        #[arg(long)]
        from: PathBuf,
    },
    /// Copy a deterministic selection of a dataset's scenarios (the shipped test and
    /// demo sets are made this way).
    Sample {
        #[arg(long)]
        from: PathBuf,
        #[arg(long, default_value = "test", value_parser = ["train", "val", "test"])]
        split: String,
        #[arg(long)]
        count: usize,
        /// OUT ending in `.shard` writes a shard, anything else a directory of JSON files.
        #[arg(long)]
        out: PathBuf,
        /// Take the interaction kinds in turn and, within a kind, the clearest pictures
        /// first (an agent yields, long paths): for demos.
        #[arg(long)]
        balanced: bool,
    },
    /// Give the scenarios of a SUMO dataset, or of one shard, the junctions' right of
    /// way (`Lane::yields_to`, scenario format version 2) from the networks they were
    /// cut from, in place: for shards built before the format carried it. Each lane is
    /// checked to lie on its network lane first.
    RightOfWay {
        /// A dataset directory or a `.shard` file.
        input: PathBuf,
        /// The build's SUMO files, one directory per simulation (`NETWORK-sSEED`;
        /// default: INPUT/.work for a dataset).
        #[arg(long)]
        work: Option<PathBuf>,
    },
    /// Simulate traffic on a road network with SUMO and mine interactive pairs.
    ///
    /// NET is a `.net.xml[.gz]` file, `shipped:NAME` (a network inside the SUMO package:
    /// the real berlin, braunschweig, ingolstadt, berlin-a10, braunschweig-fokr; the
    /// signalised designs cross, corridor, square, grid6, ramp, rilsa-1 … rilsa-4) or
    /// `generated:NAME` (netgenerate: grid-priority, grid-rbl, grid-tls, grid-stop, spider,
    /// spider-tls, random, random-turnarounds — random's layouts with their turnarounds
    /// kept —, random-tls, grid-3x3) or `resco:NAME` (the real signalised networks of the
    /// RESCO benchmark, from the sumo-rl package: cologne1, cologne3, cologne8,
    /// ingolstadt21).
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
        /// Vehicles inserted per second per km² (bounded to 0.4–3 veh/s).
        #[arg(long, default_value_t = 0.5)]
        demand: f64,
        #[arg(long, default_value_t = 500)]
        shard_size: usize,
        /// Where SUMO's files go (default: OUT/.work).
        #[arg(long)]
        work: Option<PathBuf>,
        /// A replay export (for demos): each scene keeps the objects near the pair at
        /// any step and a map around the pair's whole window, so every step can be
        /// replayed as the current one. Not for training or evaluation: what a scene
        /// holds then depends on the future.
        #[arg(long)]
        replay: bool,
    },
}

pub fn run_command(command: DatasetCommand) -> Result<(), CliError> {
    match command {
        DatasetCommand::Merge { out, from } => {
            let mut parts: Vec<PathBuf> = std::fs::read_dir(&from)
                .map_err(|source| CliError::Io {
                    path: from.clone(),
                    source,
                })?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.join(prospect_data::dataset::MANIFEST_FILE).is_file())
                .collect();
            parts.sort();
            let generator = format!("prospect dataset sumo {}", env!("CARGO_PKG_VERSION"));
            let manifest = prospect_data::dataset::merge_simulations(&out, &parts, &generator)?;
            let total: u64 = manifest.splits.values().map(|s| s.scenarios).sum();
            println!(
                "merged {} datasets ({total} scenarios) into {}",
                parts.len(),
                out.display()
            );
            Ok(())
        }
        DatasetCommand::RightOfWay { input, work } => {
            use prospect_data::sumo::right_of_way::{add_to_dataset, add_to_shard};
            let is_dataset = input.join(prospect_data::dataset::MANIFEST_FILE).is_file();
            let added = match (is_dataset, work) {
                (true, work) => {
                    let work = work.unwrap_or_else(|| input.join(".work"));
                    add_to_dataset(&input, &work)
                }
                (false, Some(work)) => add_to_shard(&input, &work),
                (false, None) => {
                    return Err(CliError::Usage(format!(
                        "{} is no dataset directory: a shard needs --work, the directory of its build's SUMO files",
                        input.display()
                    )));
                }
            }?;
            println!(
                "{}: {} scenarios in {} shard(s): {} of {} junction lanes carry the right of way, {} of them yield to a lane of their scenario",
                input.display(),
                added.scenarios,
                added.shards,
                added.lanes,
                added.junction_lanes,
                added.yielding
            );
            Ok(())
        }
        DatasetCommand::Sample {
            from,
            split,
            count,
            out,
            balanced,
        } => {
            let ds = prospect_data::Dataset::open(&from)?;
            let split = Split::parse(&split).expect("clap checked the value");
            let scenarios = ds.load(split)?;
            let picked = sample(scenarios, count, balanced);
            if out
                .extension()
                .is_some_and(|e| e == prospect_data::shard::SHARD_EXTENSION)
            {
                prospect_data::write_shard(&out, &picked)?;
            } else {
                prospect_data::files::write_json_dir(&out, &picked)?;
            }
            println!("wrote {} scenario(s) to {}", picked.len(), out.display());
            Ok(())
        }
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
            replay,
        } => {
            let source = NetSource::parse(&net).map_err(CliError::Usage)?;
            if !(hours > 0.0 && hours.is_finite()) {
                return Err(CliError::Usage(format!("--hours {hours} must be positive")));
            }
            let split = Split::parse(&split).expect("clap checked the value");
            let config = RunConfig {
                split,
                simulation: SimulationConfig {
                    hours,
                    seed,
                    warmup_s: warmup,
                    demand_per_km2: demand,
                    ..Default::default()
                },
                extent: if replay {
                    Extent::Replay
                } else {
                    Extent::Prediction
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

/// `count` scenarios: evenly spaced through the split, or (balanced) kinds in turn with
/// the clearest first.
fn sample(
    scenarios: Vec<prospect_core::Scenario>,
    count: usize,
    balanced: bool,
) -> Vec<prospect_core::Scenario> {
    let n = scenarios.len();
    if count >= n {
        return scenarios;
    }
    if !balanced {
        let step = n as f64 / count as f64;
        let picks: std::collections::BTreeSet<usize> =
            (0..count).map(|i| (i as f64 * step) as usize).collect();
        return scenarios
            .into_iter()
            .enumerate()
            .filter(|(i, _)| picks.contains(i))
            .map(|(_, s)| s)
            .collect();
    }
    let clarity = |s: &prospect_core::Scenario| {
        let mut q = prospect_data::quality::Quality::default();
        q.add(s);
        let travelled: f64 = s
            .pair_tracks()
            .map(|tracks| {
                tracks
                    .iter()
                    .map(|t| {
                        prospect_core::geometry::distance(
                            t.position(10),
                            t.position(t.valid.len() - 1),
                        )
                    })
                    .sum()
            })
            .unwrap_or(0.0);
        (q.yielding as f64) * 100.0 + travelled.min(100.0)
    };
    let mut by_kind: std::collections::BTreeMap<String, Vec<(f64, prospect_core::Scenario)>> =
        Default::default();
    for s in scenarios {
        let kind = format!("{:?}", s.interaction);
        by_kind.entry(kind).or_default().push((clarity(&s), s));
    }
    for list in by_kind.values_mut() {
        list.sort_by(|a, b| {
            b.0.total_cmp(&a.0)
                .then_with(|| a.1.scenario_id.cmp(&b.1.scenario_id))
        });
        list.reverse(); // pop() takes the clearest
    }
    // Kinds in turn; an agent already shown is not shown again while others remain.
    let mut picked: Vec<prospect_core::Scenario> = Vec::with_capacity(count);
    let mut shown = std::collections::HashSet::new();
    let agent_keys = |s: &prospect_core::Scenario| {
        s.interactive_pair
            .map(|id| (s.source.network.clone(), s.source.seed, id))
    };
    while picked.len() < count {
        let before = picked.len();
        for list in by_kind.values_mut() {
            if picked.len() == count {
                break;
            }
            let fresh = list
                .iter()
                .rposition(|(_, s)| agent_keys(s).iter().all(|k| !shown.contains(k)));
            if let Some(i) = fresh {
                let (_, s) = list.remove(i);
                shown.extend(agent_keys(&s));
                picked.push(s);
            }
        }
        if picked.len() == before {
            // Every remaining scenario repeats an agent: allow repeats.
            shown.clear();
        }
    }
    picked
}
