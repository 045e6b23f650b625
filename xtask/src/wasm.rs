//! Building the wasm binding: `cargo build --target wasm32-unknown-unknown` (with
//! `+simd128`, `.cargo/config.toml`) then `wasm-bindgen --target web` (JS and
//! TypeScript types) into `target/web/pkg`, which the demo serves at `/pkg/`; the
//! module's size, raw and gzipped, is printed.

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
    let module = crate::target_dir(&root).join("wasm32-unknown-unknown/release/prospect_wasm.wasm");
    let out = crate::target_dir(&root).join("web/pkg");
    run(Command::new("wasm-bindgen")
        .arg("--target")
        .arg("web")
        .arg("--out-dir")
        .arg(&out)
        .arg(&module))?;
    let wasm = std::fs::read(out.join("prospect_wasm_bg.wasm")).map_err(|e| format!("the built module: {e}"))?;
    let gzipped = {
        use std::io::Write;
        let mut z = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
        z.write_all(&wasm).and_then(|()| z.finish()).map_err(|e| e.to_string())?
    };
    eprintln!(
        "wasm binding: {} — prospect_wasm_bg.wasm {:.0} kB, {:.0} kB gzipped (weights not included)",
        out.display(),
        wasm.len() as f64 / 1e3,
        gzipped.len() as f64 / 1e3
    );
    Ok(())
}
