//! `cargo xtask <command>`: the project's automation, in Rust so it runs wherever cargo
//! does.
//!
//! - `demo [--port P]`: installs what the demo needs, builds the wasm binding, serves
//!   the web demo on 127.0.0.1 and prints its URL.
//! - `test`: installs what the tests need (idempotently), then runs every test — the
//!   workspace's Rust tests (GPU kernels on lavapipe included) and the browser tests —
//!   with `CI=true`, so a missing GPU adapter or browser fails instead of skipping.
//! - `dataset`: simulates and mines the SUMO dataset.
//! - `train`: trains the shipped weights from the datasets and prints Table 1.

mod dataset;
mod fuzz;
mod train;
mod serve;
mod setup;
mod wasm;

use clap::{Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};
use std::time::Instant;

#[derive(Parser)]
#[command(name = "cargo xtask")]
struct Cli {
    #[command(subcommand)]
    command: Task,
}

#[derive(Subcommand)]
enum Task {
    /// Serve the web demo on 127.0.0.1 (installs what it needs first).
    Demo {
        #[arg(long, default_value_t = 8080)]
        port: u16,
    },
    /// Install test prerequisites, then run every test with CI=true.
    Test,
    /// Build the wasm binding into target/web/pkg.
    Wasm,
    /// The demo's latency in headless Chromium on the wasm CPU path (docs/perf.md).
    BenchWeb,
    /// Remake the demo's scenes (data/demo) as a replay export of the test network.
    DemoSet,
    /// Run the cargo-fuzz targets (each for --runs executions, or --seconds).
    Fuzz {
        #[arg(long, default_value_t = 1_000_000)]
        runs: u64,
        #[arg(long)]
        seconds: Option<u64>,
    },
    /// 10,000 predictions natively on the CPU and the GPU backend and 1,000 in the
    /// browser on each path, memory watched (docs/reliability.md).
    Soak {
        #[arg(long, default_value_t = 10_000)]
        calls: usize,
        #[arg(long, default_value_t = 1_000)]
        browser_calls: usize,
        /// The browser's paths, comma-separated.
        #[arg(long, default_value = "cpu,webgpu")]
        browser_paths: String,
    },
    /// Simulate and mine the full SUMO dataset (about an hour on 2 cores), or another
    /// of the plans of xtask/src/dataset.rs.
    Dataset {
        #[arg(long, value_enum, default_value = "full")]
        plan: dataset::Plan,
        /// Default: datasets/sumo, datasets/heldout, datasets/places,
        /// datasets/places-turnarounds, datasets/signals, datasets/cities,
        /// datasets/heldout-signals or datasets/heldout-cities, by plan.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Also rewrite the shipped sets (data/test, data/demo) from the full plan's
        /// test split.
        #[arg(long)]
        ship: bool,
    },
    /// Train the ProspectNet weights on the SUMO dataset, the place-diverse one and the
    /// signalised one (each built first if missing), then evaluate them on the first
    /// one's test split:
    /// Table 1 (docs/training.md; about six hours of training on 2 cores, after about
    /// two hours of simulation for the data).
    Train {
        /// The project's dataset (`--plan full`): training, validation and test splits.
        #[arg(long, default_value = "datasets/sumo")]
        data: PathBuf,
        /// The place-diverse training pairs (`--plan places`).
        #[arg(long, default_value = "datasets/places")]
        places: PathBuf,
        /// The signalised training pairs (`--plan signals`).
        #[arg(long, default_value = "datasets/signals")]
        signals: PathBuf,
        #[arg(long, default_value = "runs/train")]
        out: PathBuf,
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
}

pub type Result<T> = std::result::Result<T, String>;

fn main() -> ExitCode {
    let cli = Cli::parse();
    let outcome = match cli.command {
        Task::Demo { port } => demo(port),
        Task::Test => test(),
        Task::Wasm => setup::for_wasm().and_then(|()| wasm::build(&root())),
        Task::BenchWeb => bench_web(),
        Task::DemoSet => build_prospect(&root()).and_then(|p| dataset::demo_set(&root(), &p)),
        Task::Fuzz { runs, seconds } => {
            let root = root();
            let budget = seconds.map_or(fuzz::Budget::Runs(runs), fuzz::Budget::Seconds);
            build_prospect(&root).and_then(|p| fuzz::fuzz(&root, &p, budget))
        }
        Task::Soak { calls, browser_calls, browser_paths } => {
            let root = root();
            setup::for_tests()
                .and_then(|()| build_prospect(&root))
                .and_then(|p| soak(&root, &p, calls, browser_calls, &browser_paths))
        }
        Task::Dataset { plan, out, ship } => {
            let out = out.unwrap_or_else(|| plan.default_dir().into());
            let out = if out.is_absolute() {
                out
            } else {
                root().join(out)
            };
            if ship && plan != dataset::Plan::Full {
                Err("--ship makes the shipped sets from the full plan's test split".into())
            } else {
                dataset::build(&root(), &out, &plan.entries(), ship)
            }
        }
        Task::Train { data, places, signals, out, seed } => {
            let absolute = |p: PathBuf| if p.is_absolute() { p } else { root().join(p) };
            let sets = [data, places, signals].map(absolute);
            train::train(&root(), &sets[0], &sets[1], &sets[2], &absolute(out), seed)
        }
    };
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask: error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// The workspace root (xtask's manifest sits one level below it). `cargo run` names
/// the manifest directory at run time; that one wins over the one compiled in, because
/// checkouts that share a target directory share this binary, and cargo does not rebuild
/// it for the other checkout when their sources are alike: the compiled-in path would
/// send a build into the checkout that compiled it.
pub fn root() -> PathBuf {
    root_of(std::env::var_os("CARGO_MANIFEST_DIR"))
}

/// The workspace root for xtask's manifest directory as named at run time, if it is.
fn root_of(manifest_dir_at_run_time: Option<std::ffi::OsString>) -> PathBuf {
    let manifest_dir = manifest_dir_at_run_time
        .map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")), PathBuf::from);
    manifest_dir
        .parent()
        .expect("xtask lives in the workspace")
        .to_path_buf()
}

/// Cargo's target directory: `CARGO_TARGET_DIR` (relative to the workspace root) when
/// set, else `target/` in the workspace.
pub fn target_dir(root: &Path) -> PathBuf {
    match std::env::var_os("CARGO_TARGET_DIR") {
        Some(dir) if !dir.is_empty() => root.join(dir),
        _ => root.join("target"),
    }
}

/// Builds the release `prospect` binary and returns its path.
pub fn build_prospect(root: &Path) -> Result<PathBuf> {
    run(Command::new(env!("CARGO")).current_dir(root).args([
        "build",
        "--release",
        "--package",
        "prospect-cli",
    ]))?;
    Ok(target_dir(&root).join("release/prospect"))
}

/// Runs a command, failing with its name if it fails.
pub fn run(cmd: &mut Command) -> Result<()> {
    let shown = format!("{cmd:?}");
    let status = cmd
        .status()
        .map_err(|e| format!("cannot start {shown}: {e}"))?;
    if status.success() {
        Ok(())
    } else {
        Err(format!("{shown} failed ({status})"))
    }
}

/// Times named phases and prints a summary at the end.
struct Phases {
    started: Instant,
    done: Vec<(String, f64)>,
}

impl Phases {
    fn new() -> Phases {
        Phases {
            started: Instant::now(),
            done: Vec::new(),
        }
    }

    fn run(&mut self, name: &str, f: impl FnOnce() -> Result<()>) -> Result<()> {
        eprintln!("\n==> {name}");
        let t = Instant::now();
        let outcome = f();
        let secs = t.elapsed().as_secs_f64();
        eprintln!(
            "<== {name}: {} in {secs:.1} s",
            if outcome.is_ok() { "ok" } else { "FAILED" }
        );
        self.done.push((name.to_string(), secs));
        outcome
    }

    fn summary(&self) {
        eprintln!("\nphase times:");
        for (name, secs) in &self.done {
            eprintln!("  {secs:>8.1} s  {name}");
        }
        eprintln!("  {:>8.1} s  total", self.started.elapsed().as_secs_f64());
    }
}

fn demo(port: u16) -> Result<()> {
    let root = root();
    setup::for_wasm()?;
    wasm::build(&root)?;
    let server = serve::Server::bind(&root, port)?;
    println!(
        "\nProspectNet demo: http://{}/  (Ctrl-C to stop)",
        server.addr()
    );
    server.serve_forever();
    Ok(())
}

/// The inference stack's contract from the command line: the shipped joint model on
/// the shipped test shard, predicted by the cpu backend of a `prospect` built without
/// burn, by burn, and by the gpu backend (lavapipe here), agrees by the parity rules
/// (`prospect compare`).
fn parity(root: &Path) -> Result<()> {
    let out = target_dir(&root).join("parity");
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    let shard = root.join("data/test/sumo-berlin-test-200.shard");
    let weights = root.join("weights/joint.safetensors");
    let prospect = target_dir(&root).join("debug/prospect");
    let predict = |backend: &str, file: &str| {
        let mut cmd = Command::new(&prospect);
        cmd.arg("predict")
            .arg(&shard)
            .arg("--model")
            .arg(&weights)
            .args(["--backend", backend, "--candidates", "--out"])
            .arg(out.join(file));
        setup::test_env(&mut cmd);
        run(&mut cmd)
    };
    let build = |features: &[&str]| {
        run(Command::new(env!("CARGO"))
            .current_dir(root)
            .args(["build", "--package", "prospect-cli"])
            .args(features))
    };
    build(&[])?;
    predict("burn", "burn.jsonl")?;
    build(&["--no-default-features"])?;
    predict("cpu", "cpu.jsonl")?;
    predict("gpu", "gpu.jsonl")?;
    let compare = |a: &str, b: &str| run(Command::new(&prospect).arg("compare").arg(out.join(a)).arg(out.join(b)));
    compare("burn.jsonl", "cpu.jsonl")?;
    compare("cpu.jsonl", "gpu.jsonl")
}

/// The soak: native on both backends, then in the browser.
fn soak(root: &Path, prospect: &Path, calls: usize, browser_calls: usize, paths: &str) -> Result<()> {
    for backend in ["cpu", "gpu"] {
        let mut cmd = Command::new(prospect);
        cmd.current_dir(root)
            .args(["bench", "soak", "--backend", backend, "--calls", &calls.to_string()])
            // Half the calls at most as the warm-up, so a short soak still measures.
            .args(["--warmup", &(calls / 2).min(100).to_string()]);
        setup::test_env(&mut cmd);
        run(&mut cmd)?;
    }
    wasm::build(root)?;
    let server = serve::Server::bind(root, 0)?;
    let addr = server.addr();
    std::thread::spawn(move || server.serve_forever());
    let mut cmd = Command::new("node");
    cmd.current_dir(root.join("web"))
        .arg("bench/soak.mjs")
        .env("DEMO_URL", format!("http://{addr}/"))
        .env("CALLS", browser_calls.to_string())
        .env("PATHS", paths);
    setup::test_env(&mut cmd);
    run(&mut cmd)
}

fn bench_web() -> Result<()> {
    let root = root();
    setup::for_tests()?;
    wasm::build(&root)?;
    let server = serve::Server::bind(&root, 0)?;
    let addr = server.addr();
    std::thread::spawn(move || server.serve_forever());
    run(Command::new("node")
        .current_dir(root.join("web"))
        .arg("bench/latency.mjs")
        .env("DEMO_URL", format!("http://{addr}/"))
        .env("PROSPECT_BIN", target_dir(&root).join("debug/prospect")))
}

fn test() -> Result<()> {
    let root = root();
    let mut phases = Phases::new();
    let outcome = (|| {
        phases.run(
            "setup: system packages, wasm toolchain, npm packages",
            setup::for_tests,
        )?;
        phases.run(
            "cargo test (workspace, GPU kernels on the system Vulkan adapter)",
            || {
                let mut cmd = Command::new(env!("CARGO"));
                cmd.current_dir(&root)
                    .args(["test", "--workspace", "--exclude", "prospect-wasm"]);
                setup::test_env(&mut cmd);
                run(&mut cmd)
            },
        )?;
        phases.run(
            "parity: prospect predict --backend cpu (a build without burn) vs burn and vs gpu",
            || parity(&root),
        )?;
        phases.run("wasm32 builds of prospect-core and prospect-wgsl-kernels", || {
            run(Command::new(env!("CARGO")).current_dir(&root).args([
                "build",
                "--target",
                "wasm32-unknown-unknown",
                "--package",
                "prospect-core",
                "--package",
                "prospect-wgsl-kernels",
            ]))
        })?;
        phases.run("wasm binding (wasm32 build + wasm-bindgen)", || {
            wasm::build(&root)
        })?;
        phases.run("fuzz, short: 60 s per target", || {
            fuzz::fuzz(&root, &target_dir(&root).join("debug/prospect"), fuzz::Budget::Seconds(60))
        })?;
        phases.run("soak, short: 200 predictions on the CPU, the GPU and in the browser", || {
            soak(&root, &target_dir(&root).join("debug/prospect"), 200, 200, "cpu")
        })?;
        phases.run("browser tests (headless Chromium, WebGPU)", || {
            let server = serve::Server::bind(&root, 0)?;
            let addr = server.addr();
            let handle = std::thread::spawn(move || server.serve_forever());
            let mut cmd = Command::new("node");
            cmd.current_dir(root.join("web"))
                .args(["--test", "--test-concurrency=1", "tests/"])
                .env("DEMO_URL", format!("http://{addr}/"))
                .env("PROSPECT_BIN", target_dir(&root).join("debug/prospect"))
                .env("BROWSER_ARTIFACTS", target_dir(&root).join("browser-artifacts"));
            setup::test_env(&mut cmd);
            let result = run(&mut cmd);
            drop(handle); // the server thread ends with the process
            result
        })
    })();
    phases.summary();
    outcome
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_root_is_the_checkout_cargo_runs_in_not_the_one_that_compiled_xtask() {
        let other_checkout = std::ffi::OsString::from("/elsewhere/checkout/xtask");
        assert_eq!(root_of(Some(other_checkout)), Path::new("/elsewhere/checkout"));
        let compiled_in = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
        assert_eq!(root_of(None), compiled_in);
        assert!(root_of(None).join("Cargo.toml").is_file());
    }
}
