//! `cargo xtask train`: the shipped weights from scratch, then Table 1 on the test
//! split. The steps are those of the shipped run (docs/training.md).

use crate::{Result, run};
use std::path::Path;
use std::process::Command;

pub const MARGINAL_STEPS: &str = "8000";
pub const JOINT_STEPS: &str = "8000";
pub const EVAL_EVERY: &str = "500";

pub fn train(root: &Path, data: &Path, out: &Path, seed: u64) -> Result<()> {
    if !data.join("manifest.json").exists() {
        eprintln!("{} has no dataset: building it first", data.display());
        crate::dataset::build(root, data, crate::dataset::PLAN, false)?;
    }
    let prospect = crate::build_prospect(root)?;
    run(Command::new(&prospect)
        .arg("train")
        .arg("--data")
        .arg(data)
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
