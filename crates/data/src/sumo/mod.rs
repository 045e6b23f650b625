//! The SUMO pipeline: a road network and simulated traffic become interactive scenarios.
//!
//! `net` reads the road network, `simulate` makes demand and runs SUMO (installed on
//! first use by `install`), `tracks` turns floating-car data into tracks, `mining` finds
//! the interacting pairs and `assemble` cuts one scenario per pair.

pub mod assemble;
pub mod install;
pub mod mining;
pub mod net;
pub mod right_of_way;
pub mod signals;
pub mod simulate;
pub mod tracks;

use crate::dataset::SimulationRecord;
use assemble::{CropConfig, CropMap, Extent, Provenance, assemble};
use install::{InstallError, Sumo, cache_dir};
use mining::{MiningConfig, mine};
use net::{Net, NetError};
use prospect_core::scenario::{Scenario, ScenarioError};
use simulate::{NetSource, SimulationConfig, simulate, vehicle_class};
use std::path::{Path, PathBuf};
use tracks::{DT, FcdError, read_fcd_csv, split_tracks};

#[derive(Debug, thiserror::Error)]
pub enum SumoError {
    #[error(transparent)]
    Install(#[from] InstallError),
    #[error(transparent)]
    Net(#[from] NetError),
    #[error(transparent)]
    Fcd(#[from] FcdError),
    #[error(transparent)]
    Signals(#[from] signals::SignalError),
    #[error("scenario {scenario_id} built from the simulation is invalid: {source}")]
    Invalid {
        scenario_id: String,
        source: ScenarioError,
    },
}

#[derive(Debug, Clone, Default)]
pub struct RunConfig {
    /// The split the simulation's scenarios are meant for (recorded with them).
    pub split: crate::dataset::Split,
    pub simulation: SimulationConfig,
    pub mining: MiningConfig,
    pub crop: CropConfig,
    /// What each scenario covers (a replay export for demos).
    pub extent: Extent,
}

/// Progress of a run, for bars and logs.
#[derive(Debug, Clone, Copy)]
pub enum Phase<'a> {
    Step(&'a str),
    Simulated { seconds: f64, end: f64 },
}

/// What one simulation gave.
#[derive(Debug, Clone)]
pub struct SumoRun {
    pub scenarios: Vec<Scenario>,
    pub record: SimulationRecord,
    pub work_dir: PathBuf,
}

/// Simulates `source` and mines its interactive pairs into scenarios.
pub fn run(
    source: &NetSource,
    work_dir: &Path,
    config: &RunConfig,
    progress: &dyn Fn(Phase),
) -> Result<SumoRun, SumoError> {
    let sumo = Sumo::ensure(&cache_dir(), &|line| progress(Phase::Step(line)))?;
    let seed = config.simulation.seed;
    let name = source.name();
    // SUMO resolves the output paths of a config against the config's directory, so
    // a relative work directory would be taken twice.
    let work_dir = work_dir.join(format!("{name}-s{seed}"));
    let work_dir = std::fs::create_dir_all(&work_dir)
        .and_then(|()| std::path::absolute(&work_dir))
        .map_err(|e| InstallError::Spawn {
            program: work_dir.display().to_string(),
            source: e,
        })?;
    let net_path = source.materialise(&sumo, &work_dir, seed)?;
    progress(Phase::Step("reading the network"));
    let net = Net::read(&net_path)?;
    let end = config.simulation.end_s();
    let sim = simulate(
        &sumo,
        &net_path,
        &net,
        &work_dir,
        &config.simulation,
        &|t| progress(Phase::Simulated { seconds: t, end }),
    )?;
    progress(Phase::Step("reading floating-car data"));
    let lane_index = |id: &str| net.by_id.get(id).map(|&i| i as u32);
    let to_world = |x: f64, y: f64| net.to_world(x, y);
    let vehicles = read_fcd_csv(&sim.fcd, &vehicle_class, &lane_index, &to_world)?;
    let (tracks, split) = split_tracks(vehicles);
    progress(Phase::Step("reading signal states"));
    // SUMO writes no switch file for a net without lights.
    let plan = if net.links.iter().any(|l| l.signal.is_some()) {
        signals::SignalPlan::read(&sim.signals)?
    } else {
        signals::SignalPlan::default()
    };
    let link_entries = link_entries(&net, &plan, &tracks);
    progress(Phase::Step("mining interactive pairs"));
    let mining = MiningConfig {
        first_step: (config.simulation.warmup_s / DT).round() as u32,
        ..config.mining.clone()
    };
    let pairs = mine(&tracks, &mining);
    progress(Phase::Step("cutting scenarios"));
    let crop = CropMap::new(&net, config.crop.clone()).with_signals(&plan);
    let provenance = Provenance {
        network: name.clone(),
        seed,
        generator: format!(
            "prospect-data {} sumo {}",
            env!("CARGO_PKG_VERSION"),
            install::SUMO_VERSION
        ),
    };
    let scenarios: Vec<Scenario> = pairs
        .iter()
        .map(|p| {
            assemble(
                &crop,
                &tracks,
                p,
                &provenance,
                config.extent,
                mining.min_top_speed,
            )
        })
        .collect();
    for s in &scenarios {
        s.validate().map_err(|source| SumoError::Invalid {
            scenario_id: s.scenario_id.clone(),
            source,
        })?;
    }
    // Keep the bulky floating-car data only when asked to.
    if std::env::var_os("PROSPECT_KEEP_FCD").is_none() {
        let _ = std::fs::remove_file(&sim.fcd);
    }
    let record = SimulationRecord {
        network: name,
        split: config.split,
        seed,
        simulated_s: config.simulation.hours * 3600.0,
        insertion_rate: sim.rate,
        vehicles: split.vehicles as u64,
        tracks: split.tracks as u64,
        teleport_splits: split.jumps as u64,
        gap_splits: split.gaps as u64,
        pairs: scenarios.len() as u64,
        sumo_wall_s: sim.sumo_wall_s,
        link_entries,
    };
    Ok(SumoRun {
        scenarios,
        record,
        work_dir,
    })
}

/// The state of each signalised link at the step a vehicle moves onto its via lane from
/// the incoming lane: how often SUMO's drivers enter on green, yellow and red.
fn link_entries(
    net: &Net,
    plan: &signals::SignalPlan,
    tracks: &[tracks::SimTrack],
) -> signals::LinkEntries {
    let links = signals::SignalLinks::new(net, plan);
    let mut entries = signals::LinkEntries::default();
    for track in tracks {
        for pair in track.samples.windows(2) {
            if let (Some(from), Some(to)) = (pair[0].lane, pair[1].lane) {
                if from != to {
                    let time = f64::from(pair[1].step) * DT;
                    if let Some(state) = links.state(from as usize, to as usize, time) {
                        entries.add(state);
                    }
                }
            }
        }
    }
    entries
}
