//! `cargo xtask train`: the shipped weights from scratch, then Table 1 on the test
//! split. The steps, seed and data are those of the shipped run (docs/training.md):
//! the project's dataset plus the place-diverse one (36 random layouts).

use crate::dataset::Plan;
use crate::{Result, run};
use std::path::Path;
use std::process::Command;

pub const MARGINAL_STEPS: &str = "8000";
pub const JOINT_STEPS: &str = "8000";
pub const EVAL_EVERY: &str = "500";

/// Trains on `data` (the full plan: training, validation and test splits) and `places`
/// (the places plan: training pairs only), building either from its plan if it is
/// missing, and reports Table 1 on `data`'s test split.
pub fn train(root: &Path, data: &Path, places: &Path, out: &Path, seed: u64) -> Result<()> {
    for (dir, plan, name) in [(data, Plan::Full, "full"), (places, Plan::Places, "places")] {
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
