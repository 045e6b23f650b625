//! `cargo xtask dataset`: the full SUMO dataset, reproducibly, and the small sets the
//! repository ships (`--ship`).
//!
//! Splits are by network and seed, never by window: the test split is one whole
//! real-world network (Berlin) that no training or validation run touches.

use crate::{Result, run};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

/// (network, seed, simulated hours, split). Real networks first: synthetic ones make
/// at most 30 % of the training pairs (docs/data.md has the measured pairs per hour and
/// SUMO seconds per simulated hour of each network this plan was sized from).
pub const PLAN: &[(&str, u64, f64, &str)] = &[
    // Largest jobs first, so the two workers finish together. Congested networks
    // (berlin-a10, random) run in short simulations: their cost per simulated hour grows
    // as traffic builds up.
    ("shipped:berlin", 1, 0.5, "test"),
    ("shipped:braunschweig", 1, 0.8, "train"),
    ("shipped:braunschweig", 2, 0.8, "train"),
    ("shipped:braunschweig", 3, 0.8, "train"),
    ("shipped:braunschweig", 4, 0.8, "train"),
    ("shipped:braunschweig", 5, 0.8, "train"),
    ("shipped:berlin-a10", 1, 0.3, "train"),
    ("shipped:berlin-a10", 2, 0.3, "train"),
    ("shipped:ingolstadt", 1, 2.0, "train"),
    ("shipped:ingolstadt", 2, 2.0, "train"),
    ("shipped:ingolstadt", 3, 2.0, "train"),
    ("shipped:ingolstadt", 4, 2.0, "train"),
    ("shipped:ingolstadt", 5, 2.0, "train"),
    ("shipped:ingolstadt", 6, 2.0, "train"),
    ("shipped:ingolstadt", 7, 2.0, "train"),
    ("shipped:ingolstadt", 8, 2.0, "train"),
    ("shipped:ingolstadt", 9, 2.0, "train"),
    ("shipped:ingolstadt", 10, 2.0, "train"),
    ("shipped:ingolstadt", 11, 2.0, "train"),
    ("shipped:braunschweig-fokr", 1, 2.0, "train"),
    ("shipped:braunschweig-fokr", 2, 2.0, "train"),
    ("shipped:braunschweig-fokr", 3, 2.0, "train"),
    ("shipped:braunschweig-fokr", 4, 2.0, "train"),
    ("shipped:braunschweig-fokr", 5, 2.0, "train"),
    ("shipped:braunschweig-fokr", 6, 2.0, "train"),
    ("shipped:braunschweig-fokr", 7, 2.0, "train"),
    ("shipped:braunschweig-fokr", 8, 2.0, "train"),
    ("generated:random", 1, 0.15, "train"),
    ("generated:grid-tls", 1, 2.0, "train"),
    ("generated:grid-tls", 2, 2.0, "train"),
    ("generated:grid-stop", 1, 2.0, "train"),
    ("generated:grid-stop", 2, 2.0, "train"),
    ("shipped:braunschweig", 101, 0.3, "val"),
    ("shipped:ingolstadt", 101, 1.0, "val"),
    ("shipped:braunschweig-fokr", 101, 1.0, "val"),
    ("generated:grid-tls", 101, 0.5, "val"),
];

/// The held-out-place validation set (`cargo xtask dataset --plan heldout`): layouts that
/// no split of `PLAN` holds — three generated families never trained on and two random
/// layouts (netgenerate's seed is the layout) of the one family that is — to tell
/// whether what the model learned transfers to a place it has not seen. `PLAN`'s
/// validation split holds the training networks' own places in other seeds, so it
/// cannot show that; the test network is never used to choose.
pub const HELDOUT_PLAN: &[(&str, u64, f64, &str)] = &[
    ("generated:random", 101, 0.15, "val"),
    ("generated:random", 102, 0.15, "val"),
    ("generated:grid-rbl", 101, 0.5, "val"),
    ("generated:spider", 101, 0.5, "val"),
    ("generated:grid-priority", 101, 0.5, "val"),
];

/// Place diversity for training (`cargo xtask dataset --plan places`): 36 random
/// layouts (netgenerate seeds 1001–1036, apart from the held-out 101 and 102), 0.15 h
/// each, as a second training dataset beside the full one (`prospect train --data
/// datasets/sumo --data datasets/places`; docs/training.md).
pub fn places_plan() -> Vec<(&'static str, u64, f64, &'static str)> {
    (1001..=1036).map(|seed| ("generated:random", seed, 0.15, "train")).collect()
}

/// The places plan's 36 layouts with their turnarounds (`cargo xtask dataset --plan
/// places-turnarounds`): the same netgenerate seeds and hours, the turnaround
/// connections kept (`generated:random-turnarounds`). The real networks keep theirs,
/// and on a real city no run trains on a sixth of the agents turn around
/// (docs/training.md, "The agents that turn around"); the places hold none.
pub fn places_turnarounds_plan() -> Vec<(&'static str, u64, f64, &'static str)> {
    (1001..=1036).map(|seed| ("generated:random-turnarounds", seed, 0.15, "train")).collect()
}

/// Signalised places for training (`cargo xtask dataset --plan signals`): the places
/// plan's layouts are unsignalised, the test network is not (40 % of its scenes have a
/// signal state). 24 random layouts whose busier junctions are signalised (netgenerate
/// seeds 2001–2024), and the signalised designs SUMO ships — five game networks and three
/// RiLSA intersections, two demand seeds each (the fourth RiLSA design is held out;
/// grid6's lights never let two meeting movements go together, so it gives no pairs).
pub fn signals_plan() -> Vec<(&'static str, u64, f64, &'static str)> {
    let designs = [
        "shipped:cross",
        "shipped:corridor",
        "shipped:square",
        "shipped:grid6",
        "shipped:ramp",
        "shipped:rilsa-1",
        "shipped:rilsa-2",
        "shipped:rilsa-3",
    ];
    let layouts = (2001..=2024).map(|seed| ("generated:random-tls", seed, 0.15, "train"));
    layouts
        .chain(designs.into_iter().flat_map(|net| [1, 2].map(|seed| (net, seed, 0.5, "train"))))
        .collect()
}

/// Signalised places no training plan holds, to choose by (`cargo xtask dataset --plan
/// heldout-signals`): two more random-tls layouts (seeds 2101, 2102), a signalised
/// spider (a family no plan trains on) and the held-out RiLSA design.
pub const HELDOUT_SIGNALS_PLAN: &[(&str, u64, f64, &str)] = &[
    ("generated:random-tls", 2101, 0.15, "val"),
    ("generated:random-tls", 2102, 0.15, "val"),
    ("generated:spider-tls", 101, 0.5, "val"),
    ("shipped:rilsa-4", 101, 0.5, "val"),
];

/// A real city to train on (`cargo xtask dataset --plan cities`): RESCO's Ingolstadt
/// network (InTAS; 21 signalised junctions in 2.7 × 2.7 km, real signal programs), eight
/// demand seeds of 0.25 h — 10,810 pairs in about half an hour on 2 cores (seed 1: 1,254
/// pairs, 1,536 SUMO seconds per simulated hour; docs/data.md). The training plans' real
/// networks are small but for Braunschweig's; this one is a city's worth of junctions.
pub fn cities_plan() -> Vec<(&'static str, u64, f64, &'static str)> {
    (1..=8).map(|seed| ("resco:ingolstadt21", seed, 0.25, "train")).collect()
}

/// Real cities no training plan holds, to choose by (`cargo xtask dataset --plan
/// heldout-cities`): the three Cologne networks of the RESCO benchmark, three separate
/// signalised parts of a city no plan trains on. The held-out places are generated
/// layouts and validation holds the training networks' own places; neither is the kind
/// of place the test network is — an OSM-derived city never seen — and this set is
/// (docs/training.md, "On real cities the model has not seen").
pub const HELDOUT_CITIES_PLAN: &[(&str, u64, f64, &str)] = &[
    ("resco:cologne8", 101, 0.5, "val"),
    ("resco:cologne3", 101, 0.5, "val"),
    ("resco:cologne1", 101, 0.5, "val"),
];

/// Which plan `cargo xtask dataset` builds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Plan {
    /// `PLAN`: the project's dataset.
    Full,
    /// `HELDOUT_PLAN`: places no training run saw, to choose by.
    Heldout,
    /// `places_plan`: many random layouts for training.
    Places,
    /// `places_turnarounds_plan`: the places' layouts with their turnarounds.
    PlacesTurnarounds,
    /// `signals_plan`: signalised layouts and designs for training.
    Signals,
    /// `HELDOUT_SIGNALS_PLAN`: signalised places no training run saw, to choose by.
    HeldoutSignals,
    /// `cities_plan`: a real signalised city to train on.
    Cities,
    /// `HELDOUT_CITIES_PLAN`: real cities no training run saw, to choose by.
    HeldoutCities,
}

impl Plan {
    pub fn entries(self) -> Vec<(&'static str, u64, f64, &'static str)> {
        match self {
            Plan::Full => PLAN.to_vec(),
            Plan::Heldout => HELDOUT_PLAN.to_vec(),
            Plan::Places => places_plan(),
            Plan::PlacesTurnarounds => places_turnarounds_plan(),
            Plan::Signals => signals_plan(),
            Plan::HeldoutSignals => HELDOUT_SIGNALS_PLAN.to_vec(),
            Plan::Cities => cities_plan(),
            Plan::HeldoutCities => HELDOUT_CITIES_PLAN.to_vec(),
        }
    }

    pub fn default_dir(self) -> &'static str {
        match self {
            Plan::Full => "datasets/sumo",
            Plan::Heldout => "datasets/heldout",
            Plan::Places => "datasets/places",
            Plan::PlacesTurnarounds => "datasets/places-turnarounds",
            Plan::Signals => "datasets/signals",
            Plan::HeldoutSignals => "datasets/heldout-signals",
            Plan::Cities => "datasets/cities",
            Plan::HeldoutCities => "datasets/heldout-cities",
        }
    }
}

/// Whether an earlier, interrupted build already made this plan entry's part: its
/// manifest records exactly this simulation (so a build resumes where it stopped).
fn part_is_done(part: &Path, net: &str, seed: u64, hours: f64, split: &str) -> bool {
    let Ok(text) = std::fs::read_to_string(part.join("manifest.json")) else {
        return false;
    };
    let Ok(manifest) = serde_json::from_str::<serde_json::Value>(&text) else {
        return false;
    };
    let name = net.split_once(':').map_or(net, |(_, n)| n);
    matches!(manifest["simulations"].as_array().map(Vec::as_slice), Some([sim])
        if sim["network"] == name
            && sim["seed"] == seed
            && sim["split"] == split
            && sim["simulated_s"].as_f64().is_some_and(|s| (s - hours * 3600.0).abs() < 1e-6))
}

pub fn build(root: &Path, out: &Path, plan: &[(&str, u64, f64, &str)], ship: bool) -> Result<()> {
    let prospect = crate::build_prospect(root)?;
    // Two simulations at a time (SUMO is single-threaded; the machine has 2 cores).
    let jobs = Mutex::new(plan.iter());
    let failures = Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..2 {
            scope.spawn(|| {
                loop {
                    let Some(&(net, seed, hours, split)) = jobs.lock().unwrap().next() else {
                        break;
                    };
                    // Each job writes its own dataset directory; they are merged below, so
                    // parallel jobs never write one manifest at once.
                    let part = out
                        .join(".parts")
                        .join(format!("{}-s{seed}", net.replace(':', "-")));
                    if part_is_done(&part, net, seed, hours, split) {
                        eprintln!("[dataset] {net} seed {seed}: {hours} h → {split}: done before, kept");
                        continue;
                    }
                    eprintln!("[dataset] {net} seed {seed}: {hours} h → {split}");
                    let started = std::time::Instant::now();
                    let outcome = run(Command::new(&prospect)
                        .args(["dataset", "sumo", "--net", net, "--seed", &seed.to_string()])
                        .args(["--hours", &hours.to_string(), "--split", split])
                        .arg("--out")
                        .arg(&part)
                        .arg("--work")
                        .arg(out.join(".work")));
                    match outcome {
                        Ok(()) => eprintln!(
                            "[dataset] {net} seed {seed}: finished in {:.0} s",
                            started.elapsed().as_secs_f64()
                        ),
                        Err(e) => failures.lock().unwrap().push(e),
                    }
                }
            });
        }
    });
    let failures = failures.into_inner().unwrap();
    if !failures.is_empty() {
        return Err(failures.join("\n"));
    }
    run(Command::new(&prospect)
        .args(["dataset", "merge", "--out"])
        .arg(out)
        .arg("--from")
        .arg(out.join(".parts")))?;
    run(Command::new(&prospect).arg("info").arg(out))?;
    if ship {
        ship_fixtures(root, &prospect, out)?;
    }
    Ok(())
}

/// The sets the repository ships: 200 test scenarios (one shard) and 20 demo scenarios
/// (JSON, kinds in turn, clearest first), both from the test-only network; the demo's
/// as a replay export (`demo_set`).
fn ship_fixtures(root: &Path, prospect: &PathBuf, dataset: &Path) -> Result<()> {
    let test_shard = root.join("data/test/sumo-berlin-test-200.shard");
    std::fs::create_dir_all(test_shard.parent().unwrap()).map_err(|e| e.to_string())?;
    run(Command::new(prospect)
        .args([
            "dataset", "sample", "--split", "test", "--count", "200", "--from",
        ])
        .arg(dataset)
        .arg("--out")
        .arg(&test_shard))?;
    let _ = dataset;
    demo_set(root, prospect)
}

/// The demo's 20 scenes: the test network's simulation (the plan's Berlin job, so the
/// same pairs) exported for replays — every object near the pair at any step, a map
/// around its whole window — then the same balanced sample.
pub fn demo_set(root: &Path, prospect: &Path) -> Result<()> {
    let &(net, seed, hours, split) = PLAN
        .iter()
        .find(|p| p.3 == "test")
        .ok_or("the plan has no test network")?;
    let export = crate::target_dir(&root).join("demo-export");
    if export.is_dir() {
        std::fs::remove_dir_all(&export).map_err(|e| e.to_string())?;
    }
    run(Command::new(prospect)
        .args(["dataset", "sumo", "--net", net, "--seed", &seed.to_string()])
        .args(["--hours", &hours.to_string(), "--split", split, "--replay"])
        .arg("--out")
        .arg(&export))?;
    let demo = root.join("data/demo");
    if demo.is_dir() {
        std::fs::remove_dir_all(&demo).map_err(|e| e.to_string())?;
    }
    run(Command::new(prospect)
        .args([
            "dataset",
            "sample",
            "--split",
            "test",
            "--count",
            "20",
            "--balanced",
            "--from",
        ])
        .arg(&export)
        .arg("--out")
        .arg(&demo))
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::ValueEnum;

    /// The real networks that only score: the test network and the held-out cities. (A
    /// generated family can be held out by its seed, which is the layout; a real network
    /// cannot.)
    #[test]
    fn no_plan_trains_on_a_real_network_that_scores() {
        let scored: Vec<&str> = PLAN
            .iter()
            .filter(|p| p.3 == "test")
            .chain(HELDOUT_CITIES_PLAN)
            .map(|p| p.0)
            .collect();
        assert_eq!(scored.len(), 4, "Berlin and the three Cologne networks");
        for plan in Plan::value_variants() {
            for (net, seed, _, split) in plan.entries() {
                if split == "train" {
                    assert!(!scored.contains(&net), "{plan:?} trains on {net} (seed {seed})");
                }
            }
        }
        // Nor validates on one: validation chooses the model.
        for (net, _, _, split) in PLAN.iter().chain(HELDOUT_PLAN).chain(HELDOUT_SIGNALS_PLAN) {
            if *split == "val" {
                assert!(!scored.contains(net), "{net} is in a validation split");
            }
        }
    }
}
