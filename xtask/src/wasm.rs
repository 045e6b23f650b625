//! Building the wasm binding: `cargo build --target wasm32-unknown-unknown` then
//! `wasm-bindgen --target web` into `target/web/pkg`, which the demo serves at `/pkg/`.

use crate::{Result, run};
use std::path::Path;
use std::process::Command;

pub fn build(root: &Path) -> Result<()> {
    run(Command::new(env!("CARGO")).current_dir(root).args([
        "build",
        "--release",
        "--package",
        "prospect-wasm",
        "--target",
        "wasm32-unknown-unknown",
    ]))?;
    let module = root.join("target/wasm32-unknown-unknown/release/prospect_wasm.wasm");
    let out = root.join("target/web/pkg");
    run(Command::new("wasm-bindgen")
        .arg("--target")
        .arg("web")
        .arg("--no-typescript")
        .arg("--out-dir")
        .arg(&out)
        .arg(&module))?;
    let size = std::fs::metadata(out.join("prospect_wasm_bg.wasm"))
        .map(|m| m.len())
        .unwrap_or(0);
    eprintln!("wasm binding: {} ({} kB)", out.display(), size / 1024);
    Ok(())
}
