//! `cargo xtask train`: the shipped weights from scratch, then Table 1 on the test
//! split. The steps, seed and data are those of the shipped run (docs/training.md):
//! the project's dataset, the place-diverse one (36 random layouts) and the signalised
//! one (signalised layouts and designs).

use crate::dataset::Plan;
use crate::{Result, run};
use std::path::Path;
use std::process::Command;

pub const MARGINAL_STEPS: &str = "12000";
pub const JOINT_STEPS: &str = "12000";
pub const EVAL_EVERY: &str = "500";

/// Trains on `data` (the full plan: training, validation and test splits), `places`
/// (the places plan) and `signals` (the signals plan: training pairs only), building
/// each from its plan if it is missing, and reports Table 1 on `data`'s test split.
pub fn train(root: &Path, data: &Path, places: &Path, signals: &Path, out: &Path, seed: u64) -> Result<()> {
    let sets = [(data, Plan::Full, "full"), (places, Plan::Places, "places"), (signals, Plan::Signals, "signals")];
    for (dir, plan, name) in sets {
        if !dir.join("manifest.json").exists() {
            eprintln!("{} has no dataset: building it first (--plan {name})", dir.display());
            crate::dataset::build(root, dir, &plan.entries(), false)?;
        }
    }
    let prospect = crate::build_prospect(root)?;
    run(Command::new(&prospect)
        .arg("train")
        .arg("--data")
        .arg(data)
        .arg("--data")
        .arg(places)
        .arg("--data")
        .arg(signals)
        // The three sets' features would not fit 24 GB at once: each batch computes its own.
        .args(["--train-features", "per-batch"])
        .arg("--out")
        .arg(out)
        .args(["--marginal-steps", MARGINAL_STEPS, "--joint-steps", JOINT_STEPS])
        .args(["--eval-every", EVAL_EVERY, "--seed", &seed.to_string()])
        // The three stages from the marginal stage at once, as the shipped ones were trained.
        .arg("--side-by-side"))?;
    let weights = |name: &str| format!("{name}={}", out.join(format!("{name}.safetensors")).display());
    run(Command::new(&prospect)
        .arg("eval")
        .arg("--data")
        .arg(data)
        .args(["--split", "test"])
        .args(["--model", &weights("marginal"), "--model", &weights("joint")])
        .args(["--model", &weights("joint-no-candidates"), "--model", "kinematic"])
        .arg("--model")
        .arg(format!("marginal-pool={}:marginal-pool", out.join("marginal.safetensors").display()))
        .args(["--ci", "joint-marginal", "--ci", "joint-marginal-pool"])
        .args(["--ci", "joint-joint-no-candidates", "--ci", "joint-kinematic"])
        .args(["--ci", "joint-constant_velocity", "--ci", "marginal-pool-marginal"]))
}
