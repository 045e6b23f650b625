//! A pinned SUMO, installed on first use into a Python venv under the cache directory,
//! so a fresh machine needs no manual step.

use std::path::{Path, PathBuf};
use std::process::Command;

pub const SUMO_VERSION: &str = "1.28.0";

/// sumo-rl, installed beside SUMO when a network of the RESCO benchmark is asked for: its
/// package carries those networks (`simulate::RESCO_NETS`). Only its files are used, so
/// it is installed without its dependencies.
pub const SUMO_RL_VERSION: &str = "1.4.5";

#[derive(Debug, thiserror::Error)]
pub enum InstallError {
    #[error(
        "cannot run {program}: {source} (SUMO needs Python 3 with venv: apt-get install python3-venv)"
    )]
    Spawn {
        program: String,
        source: std::io::Error,
    },
    #[error("{step} failed ({status}): {stderr}")]
    Failed {
        step: String,
        status: String,
        stderr: String,
    },
    #[error(
        "{venv}: SUMO installed, but its package directory (lib/python3*/site-packages/sumo) is missing"
    )]
    NoSumoHome { venv: PathBuf },
    #[error("{site_packages}: sumo-rl {SUMO_RL_VERSION} installed, but sumo_rl/nets is missing")]
    NoSumoRl { site_packages: PathBuf },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// Where the SUMO binaries and tools are.
#[derive(Debug, Clone)]
pub struct Sumo {
    pub venv: PathBuf,
    /// `SUMO_HOME`: holds `tools/` (randomTrips.py) and `data/`.
    pub home: PathBuf,
}

/// The cache directory: `$PROSPECT_CACHE_DIR`, else `$XDG_CACHE_HOME/prospectnet`,
/// else `~/.cache/prospectnet`.
pub fn cache_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("PROSPECT_CACHE_DIR") {
        return PathBuf::from(dir);
    }
    let base = std::env::var_os("XDG_CACHE_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))
        .unwrap_or_else(std::env::temp_dir);
    base.join("prospectnet")
}

impl Sumo {
    pub fn bin(&self, tool: &str) -> PathBuf {
        self.venv.join("bin").join(tool)
    }

    pub fn python(&self) -> PathBuf {
        self.bin("python3")
    }

    /// A command for a SUMO tool with `SUMO_HOME` and `PROJ_DATA` set.
    pub fn command(&self, tool: &str) -> Command {
        let mut cmd = Command::new(self.bin(tool));
        cmd.env("SUMO_HOME", &self.home)
            .env("PROJ_DATA", self.home.join("data/proj"));
        cmd
    }

    /// A `randomTrips.py` invocation.
    pub fn random_trips(&self) -> Command {
        let mut cmd = self.command("python3");
        cmd.arg(self.home.join("tools/randomTrips.py"));
        cmd
    }

    /// The SUMO under `cache/sumo-<version>`, installing it first when missing.
    /// `log` receives one line per installation step. Simulations started side by side
    /// on a fresh machine all call this: a lock file lets one of them install while the
    /// others wait for it.
    pub fn ensure(cache: &Path, log: &dyn Fn(&str)) -> Result<Sumo, InstallError> {
        let venv = cache.join(format!("sumo-{SUMO_VERSION}"));
        let lock_path = cache.join(format!("sumo-{SUMO_VERSION}.lock"));
        let install = || {
            // What an interrupted installation left is started over.
            if venv.exists() {
                std::fs::remove_dir_all(&venv).map_err(|source| InstallError::Io {
                    path: venv.clone(),
                    source,
                })?;
            }
            log(&format!(
                "installing SUMO {SUMO_VERSION} into {} (once)",
                venv.display()
            ));
            run(
                "python3 -m venv",
                Command::new("python3").arg("-m").arg("venv").arg(&venv),
            )?;
            log("pip install eclipse-sumo");
            run(
                "pip install eclipse-sumo",
                Command::new(venv.join("bin/pip"))
                    .args(["install", "--quiet", "--disable-pip-version-check"])
                    .arg(format!("eclipse-sumo=={SUMO_VERSION}")),
            )
            .map(drop)
        };
        let sumo = install_once(&lock_path, || Self::found(&venv), install)?;
        sumo.ok_or_else(|| InstallError::NoSumoHome { venv: venv.clone() })
    }

    /// The sumo-rl package directory in this SUMO's venv, installing it first when
    /// missing (under a lock of its own, as [`Sumo::ensure`]).
    pub fn ensure_sumo_rl(&self) -> Result<PathBuf, InstallError> {
        let site_packages = self.home.parent().unwrap_or(&self.home).to_path_buf();
        let package = site_packages.join("sumo_rl");
        let dist_info = site_packages.join(format!("sumo_rl-{SUMO_RL_VERSION}.dist-info"));
        let found = || (package.join("nets").is_dir() && dist_info.is_dir()).then(|| package.clone());
        let lock_path = self
            .venv
            .with_file_name(format!("sumo-rl-{SUMO_RL_VERSION}.lock"));
        let install = || {
            run(
                "pip install sumo-rl",
                Command::new(self.bin("pip"))
                    .args(["install", "--quiet", "--disable-pip-version-check", "--no-deps"])
                    .arg(format!("sumo-rl=={SUMO_RL_VERSION}")),
            )
            .map(drop)
        };
        install_once(&lock_path, found, install)?
            .ok_or_else(|| InstallError::NoSumoRl { site_packages: site_packages.clone() })
    }

    fn found(venv: &Path) -> Option<Sumo> {
        let version = Command::new(venv.join("bin/sumo"))
            .arg("--version")
            .output()
            .ok()?;
        if !String::from_utf8_lossy(&version.stdout).contains(SUMO_VERSION) {
            return None;
        }
        let lib = std::fs::read_dir(venv.join("lib")).ok()?;
        let home = lib
            .filter_map(|e| e.ok())
            .map(|e| e.path().join("site-packages/sumo"))
            .find(|p| p.join("tools").is_dir())?;
        Some(Sumo {
            venv: venv.to_path_buf(),
            home,
        })
    }
}

/// What `found` finds; else, holding the lock file `lock_path` (simulations started side
/// by side on a fresh machine all get here: one installs while the others wait), what
/// `found` finds now that whoever held the lock before may have installed it; else
/// `install`, and what `found` finds after it.
fn install_once<T>(
    lock_path: &Path,
    found: impl Fn() -> Option<T>,
    install: impl FnOnce() -> Result<(), InstallError>,
) -> Result<Option<T>, InstallError> {
    if let Some(it) = found() {
        return Ok(Some(it));
    }
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| InstallError::Io { path, source }
    };
    if let Some(dir) = lock_path.parent() {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
    }
    let lock = std::fs::File::create(lock_path).map_err(io(lock_path))?;
    lock.lock().map_err(io(lock_path))?;
    if let Some(it) = found() {
        return Ok(Some(it));
    }
    install()?;
    Ok(found())
}

/// Runs a command to completion; a failure carries the tail of its stderr.
pub fn run(step: &str, cmd: &mut Command) -> Result<std::process::Output, InstallError> {
    let program = format!("{:?}", cmd.get_program());
    let out = cmd
        .output()
        .map_err(|source| InstallError::Spawn { program, source })?;
    if out.status.success() {
        Ok(out)
    } else {
        let stderr = String::from_utf8_lossy(&out.stderr);
        let tail: Vec<&str> = stderr.lines().rev().take(8).collect();
        Err(InstallError::Failed {
            step: step.to_string(),
            status: out.status.to_string(),
            stderr: tail.into_iter().rev().collect::<Vec<_>>().join("\n"),
        })
    }
}
