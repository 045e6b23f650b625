//! `cargo xtask fuzz`: the cargo-fuzz targets of `fuzz/` (scenario JSON → predict,
//! shard decode, weights load, TFRecord read), each for a number of executions or
//! seconds, seeded from the shipped files. cargo-fuzz comes from crates.io; it needs
//! nightly flags, which the one stable toolchain of a fresh machine takes with
//! `RUSTC_BOOTSTRAP=1`. A crash stops the run with the input that caused it in
//! `fuzz/artifacts/` (docs/reliability.md).

use crate::{Result, run};
use std::path::Path;
use std::process::Command;

pub const TARGETS: [&str; 4] = ["scenario_predict", "shard_decode", "weights_load", "tfrecord_read"];

/// How long each target runs.
pub enum Budget {
    Runs(u64),
    Seconds(u64),
}

fn ensure_cargo_fuzz() -> Result<()> {
    let installed = Command::new(env!("CARGO"))
        .args(["fuzz", "--version"])
        .output()
        .is_ok_and(|o| o.status.success());
    if installed {
        return Ok(());
    }
    eprintln!("installing cargo-fuzz from crates.io (a minute or two, once)");
    run(Command::new(env!("CARGO")).args(["install", "cargo-fuzz", "--version", "0.13.2"]))
}

/// Seed inputs, small and valid, so the fuzzer starts from inputs that go deep: the
/// minimal example scenario and a synthetic scene, a one-scene shard, a tiny model,
/// the official WOMD fixture.
fn seed(root: &Path, prospect: &Path) -> Result<()> {
    let corpus = root.join("fuzz/corpus");
    let dir = |t: &str| {
        let d = corpus.join(t);
        std::fs::create_dir_all(&d).map(|()| d).map_err(|e| e.to_string())
    };
    let copy = |from: &Path, to: &Path| std::fs::copy(from, to).map(|_| ()).map_err(|e| format!("{}: {e}", from.display()));
    let write = |to: &Path, bytes: &[u8]| std::fs::write(to, bytes).map_err(|e| format!("{}: {e}", to.display()));
    let scenes = dir("scenario_predict")?;
    copy(&root.join("docs/examples/minimal-scenario.json"), &scenes.join("minimal.json"))?;
    let synthetic = prospect_core::synthetic::junction_scenario(1, &prospect_core::synthetic::SyntheticConfig { background: (0, 2) });
    write(&scenes.join("synthetic.json"), synthetic.to_json_string().as_bytes())?;
    let shards = dir("shard_decode")?;
    run(Command::new(prospect).arg("convert").arg(scenes.join("synthetic.json")).arg(shards.join("one.shard")))?;
    let mut tiny = prospect_core::model::config::ModelConfig { hidden: 4, m: 6, n: 3, ..Default::default() };
    tiny.features.max_polylines = 6;
    tiny.features.max_vectors = 4;
    tiny.features.targets.count = 24;
    let weights = prospect_core::model::Weights::random(&tiny, 1).to_safetensors();
    write(&dir("weights_load")?.join("tiny.safetensors"), &weights)?;
    let records = dir("tfrecord_read")?;
    copy(
        &root.join("crates/data/tests/fixtures/womd/official-interactive.tfrecord"),
        &records.join("official.tfrecord"),
    )
}

pub fn fuzz(root: &Path, prospect: &Path, budget: Budget) -> Result<()> {
    ensure_cargo_fuzz()?;
    seed(root, prospect)?;
    let limit = match budget {
        Budget::Runs(n) => format!("-runs={n}"),
        Budget::Seconds(s) => format!("-max_total_time={s}"),
    };
    for target in TARGETS {
        eprintln!("[fuzz] {target} ({limit})");
        let corpus = root.join("fuzz/corpus").join(target);
        let out = Command::new(env!("CARGO"))
            .current_dir(root.join("fuzz"))
            .env("RUSTC_BOOTSTRAP", "1")
            .args(["fuzz", "run", target])
            .arg(&corpus)
            .args(["--", &limit, "-rss_limit_mb=2048", "-timeout=10", "-print_final_stats=1"])
            .output()
            .map_err(|e| format!("cargo fuzz: {e}"))?;
        let log = String::from_utf8_lossy(&out.stderr);
        let done = log.lines().filter(|l| l.starts_with("Done ") || l.starts_with("stat::number_of_executed_units")).collect::<Vec<_>>().join("; ");
        eprintln!("[fuzz] {target}: {}", if done.is_empty() { "no summary" } else { &done });
        if !out.status.success() {
            let tail: Vec<&str> = log.lines().rev().take(40).collect();
            return Err(format!(
                "cargo fuzz run {target} failed ({}); the input is in fuzz/artifacts/{target}/:\n{}",
                out.status,
                tail.into_iter().rev().collect::<Vec<_>>().join("\n")
            ));
        }
    }
    Ok(())
}
