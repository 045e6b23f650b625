//! Idempotent installation of what the demo and the tests need. Each step checks first
//! and does nothing when the tool is already there, so reruns cost seconds.

use crate::{Result, root, run};
use std::process::Command;

const WASM_TARGET: &str = "wasm32-unknown-unknown";
const WASM_BINDGEN_VERSION: &str = "0.2.130";
/// lavapipe (software Vulkan) for the GPU tests, Chromium for the browser tests (SUMO
/// for the data tests installs itself from PyPI on first use).
const TEST_PACKAGES: &[&str] = &["mesa-vulkan-drivers", "libvulkan1", "chromium"];

pub fn for_wasm() -> Result<()> {
    ensure_wasm_target()?;
    ensure_wasm_bindgen()
}

pub fn for_tests() -> Result<()> {
    let mut packages = TEST_PACKAGES.to_vec();
    if !found("node", &["--version"]) {
        packages.extend(["nodejs", "npm"]);
    }
    // The SUMO smoke test installs SUMO into a Python venv.
    if !found("python3", &["-m", "venv", "--help"]) {
        packages.extend(["python3", "python3-venv"]);
    }
    ensure_apt(&packages)?;
    for_wasm()?;
    ensure_npm_packages()
}

/// The environment every test process gets: `CI=true` (missing adapters and browsers
/// fail), Vulkan as the wgpu backend unless the caller chose one, and a runtime
/// directory Mesa is happy with.
pub fn test_env(cmd: &mut Command) {
    cmd.env("CI", "true");
    if std::env::var_os("WGPU_BACKEND").is_none() {
        cmd.env("WGPU_BACKEND", "vulkan");
    }
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        let dir = std::env::temp_dir().join("prospect-xdg-runtime");
        let _ = std::fs::create_dir_all(&dir);
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let _ = std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700));
        }
        cmd.env("XDG_RUNTIME_DIR", dir);
    }
}

fn found(program: &str, args: &[&str]) -> bool {
    Command::new(program)
        .args(args)
        .output()
        .is_ok_and(|o| o.status.success())
}

fn output(program: &str, args: &[&str]) -> Option<String> {
    let out = Command::new(program).args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).into_owned())
}

fn installed_deb(package: &str) -> bool {
    output("dpkg-query", &["-W", "-f=${Status}", package])
        .is_some_and(|s| s.trim() == "install ok installed")
}

fn ensure_apt(packages: &[&str]) -> Result<()> {
    let missing: Vec<&str> = packages
        .iter()
        .copied()
        .filter(|p| !installed_deb(p))
        .collect();
    if missing.is_empty() {
        eprintln!("system packages present: {}", packages.join(", "));
        return Ok(());
    }
    eprintln!("installing system packages: {}", missing.join(", "));
    let is_root = output("id", &["-u"]).is_some_and(|u| u.trim() == "0");
    let apt = |args: &[&str]| {
        let mut cmd = if is_root {
            Command::new("apt-get")
        } else {
            let mut c = Command::new("sudo");
            c.arg("apt-get");
            c
        };
        cmd.args(args).env("DEBIAN_FRONTEND", "noninteractive");
        run(&mut cmd)
    };
    apt(&["update", "-q"])?;
    let mut args = vec!["install", "-y", "-q"];
    args.extend(&missing);
    apt(&args)
}

fn ensure_wasm_target() -> Result<()> {
    let installed = output("rustup", &["target", "list", "--installed"]).unwrap_or_default();
    if installed.lines().any(|l| l.trim() == WASM_TARGET) {
        return Ok(());
    }
    eprintln!("adding the {WASM_TARGET} target");
    run(Command::new("rustup").args(["target", "add", WASM_TARGET]))
}

fn ensure_wasm_bindgen() -> Result<()> {
    let want = format!("wasm-bindgen {WASM_BINDGEN_VERSION}");
    if output("wasm-bindgen", &["--version"]).is_some_and(|v| v.trim() == want) {
        return Ok(());
    }
    // The CLI must match the crate's version exactly; `--locked` is left out on purpose
    // (one locked dependency is missing from some registry mirrors).
    eprintln!("installing wasm-bindgen-cli {WASM_BINDGEN_VERSION} (a few minutes, once)");
    run(Command::new(env!("CARGO")).args([
        "install",
        "wasm-bindgen-cli",
        "--version",
        WASM_BINDGEN_VERSION,
    ]))
}

/// `npm ci` from the committed lock file, unless node_modules already matches it.
fn ensure_npm_packages() -> Result<()> {
    let web = root().join("web");
    let lock = std::fs::read(web.join("package-lock.json"))
        .map_err(|e| format!("web/package-lock.json: {e}"))?;
    let stamp = web.join("node_modules/.prospect-lock-stamp");
    if std::fs::read(&stamp).is_ok_and(|s| s == lock) {
        return Ok(());
    }
    eprintln!("installing npm packages from web/package-lock.json");
    run(Command::new("npm")
        .current_dir(&web)
        .args(["ci", "--no-audit", "--no-fund"]))?;
    std::fs::write(&stamp, lock).map_err(|e| format!("{}: {e}", stamp.display()))
}
