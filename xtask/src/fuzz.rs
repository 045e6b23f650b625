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

/// Seed inputs from the shipped files, so the fuzzer starts from valid ones.
fn seed(root: &Path, prospect: &Path) -> Result<()> {
    let corpus = root.join("fuzz/corpus");
    let dir = |t: &str| {
        let d = corpus.join(t);
        std::fs::create_dir_all(&d).map(|()| d).map_err(|e| e.to_string())
    };
    let copy = |from: &Path, to: &Path| std::fs::copy(from, to).map(|_| ()).map_err(|e| format!("{}: {e}", from.display()));
    let mut demo: Vec<_> = std::fs::read_dir(root.join("data/demo"))
        .map_err(|e| e.to_string())?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    demo.sort();
    let scenes = dir("scenario_predict")?;
    for (i, f) in demo.iter().take(3).enumerate() {
        copy(f, &scenes.join(format!("demo-{i}.json")))?;
    }
    let shards = dir("shard_decode")?;
    run(Command::new(prospect).arg("convert").arg(&demo[0]).arg(shards.join("one.shard")))?;
    copy(&root.join("weights/marginal.safetensors"), &dir("weights_load")?.join("marginal.safetensors"))?;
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
