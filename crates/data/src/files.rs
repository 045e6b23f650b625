//! Finding scenarios on disk: a JSON file, a directory of JSON files, a shard, or a
//! dataset directory — the inputs every `prospect` command accepts.

use crate::dataset::{Dataset, DatasetError, MANIFEST_FILE, Split};
use crate::shard::{SHARD_EXTENSION, ShardError, read_shard, write_shard};
use prospect_core::scenario::{Scenario, ScenarioError};
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum InputError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {source}")]
    Scenario {
        path: PathBuf,
        source: ScenarioError,
    },
    #[error(transparent)]
    Shard(#[from] ShardError),
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error(transparent)]
    Womd(#[from] crate::womd::WomdError),
    #[error(
        "{path}: not a scenario JSON file, shard, dataset directory or directory of JSON files"
    )]
    Unrecognised { path: PathBuf },
    #[error(
        "{path}: no scenario JSON files in this directory{}",
        if *shards > 0 { format!(", but {shards} shard(s): give one shard, or the dataset directory (with manifest.json) above them") } else { String::new() }
    )]
    NoScenarios { path: PathBuf, shards: usize },
    #[error(
        "{path}: two scenarios share the file name of id {scenario_id}; a JSON directory needs unique ids"
    )]
    DuplicateId { path: PathBuf, scenario_id: String },
}

/// What a path holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputKind {
    JsonFile,
    Shard,
    Dataset,
    JsonDir,
    /// WOMD `Scenario` protos in a TFRecord file (`*.tfrecord`, `*.tfrecord-00000-of-00150`).
    TfRecord,
}

impl InputKind {
    pub fn detect(path: &Path) -> Result<InputKind, InputError> {
        if path.is_dir() {
            return Ok(if path.join(MANIFEST_FILE).is_file() {
                InputKind::Dataset
            } else {
                InputKind::JsonDir
            });
        }
        if !path.exists() {
            return Err(InputError::Io {
                path: path.to_path_buf(),
                source: std::io::Error::new(
                    std::io::ErrorKind::NotFound,
                    "no such file or directory",
                ),
            });
        }
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        if name.ends_with(".tfrecord") || name.contains(".tfrecord-") {
            return Ok(InputKind::TfRecord);
        }
        match path.extension().and_then(|e| e.to_str()) {
            Some("json") => Ok(InputKind::JsonFile),
            Some(SHARD_EXTENSION) => Ok(InputKind::Shard),
            _ => Err(InputError::Unrecognised {
                path: path.to_path_buf(),
            }),
        }
    }
}

pub fn read_json(path: &Path) -> Result<Scenario, InputError> {
    // The size first: a file beyond the JSON limit is refused before it is read.
    if let Ok(meta) = std::fs::metadata(path) {
        let max = prospect_core::scenario::limits::MAX_JSON_BYTES as u64;
        if meta.len() > max {
            return Err(InputError::Scenario {
                path: path.to_path_buf(),
                source: prospect_core::ScenarioError::Limit {
                    what: "scenario JSON".into(),
                    found: format!("{} bytes", meta.len()),
                    limit: format!("{max} bytes"),
                },
            });
        }
    }
    let text = std::fs::read_to_string(path).map_err(|source| InputError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    Scenario::from_json_str(&text).map_err(|source| InputError::Scenario {
        path: path.to_path_buf(),
        source,
    })
}

/// The `*.json` files of a directory, sorted by name.
pub fn json_files(dir: &Path) -> Result<Vec<PathBuf>, InputError> {
    let io = |source| InputError::Io {
        path: dir.to_path_buf(),
        source,
    };
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let path = entry.map_err(io)?.path();
        if path.is_file()
            && path.extension().is_some_and(|e| e == "json")
            && !path.ends_with(MANIFEST_FILE)
        {
            files.push(path);
        }
    }
    files.sort();
    Ok(files)
}

/// Every scenario at `path`, whatever holds it (a dataset: all splits, in order).
pub fn read_scenarios(path: &Path) -> Result<Vec<Scenario>, InputError> {
    Ok(match InputKind::detect(path)? {
        InputKind::JsonFile => vec![read_json(path)?],
        InputKind::Shard => read_shard(path)?,
        InputKind::Dataset => {
            let ds = Dataset::open(path)?;
            let mut all = Vec::new();
            for split in Split::ALL.into_iter().filter(|&s| ds.has_split(s)) {
                all.extend(ds.load(split)?);
            }
            all
        }
        InputKind::JsonDir => {
            let files = json_files(path)?;
            if files.is_empty() {
                // Shards in a directory without a manifest are a dataset's split, not
                // a dataset: say so rather than read nothing.
                let shards = std::fs::read_dir(path)
                    .map_err(|source| InputError::Io { path: path.to_path_buf(), source })?
                    .filter_map(|e| e.ok())
                    .filter(|e| e.path().extension().is_some_and(|x| x == SHARD_EXTENSION))
                    .count();
                return Err(InputError::NoScenarios { path: path.to_path_buf(), shards });
            }
            files.iter().map(|f| read_json(f)).collect::<Result<_, _>>()?
        }
        InputKind::TfRecord => crate::womd::read_tfrecord(path)?,
    })
}

/// Writes one JSON file per scenario (compact: per-step arrays make indented JSON
/// three times larger and no easier to read), named after its id.
pub fn write_json_dir(dir: &Path, scenarios: &[Scenario]) -> Result<Vec<PathBuf>, InputError> {
    std::fs::create_dir_all(dir).map_err(|source| InputError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut seen = std::collections::HashSet::new();
    for s in scenarios {
        if !seen.insert(sanitize(&s.scenario_id)) {
            return Err(InputError::DuplicateId {
                path: dir.to_path_buf(),
                scenario_id: s.scenario_id.clone(),
            });
        }
        s.validate().map_err(|source| InputError::Scenario {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    scenarios
        .iter()
        .map(|s| {
            let path = dir.join(format!("{}.json", sanitize(&s.scenario_id)));
            std::fs::write(&path, s.to_json_string() + "\n").map_err(|source| InputError::Io {
                path: path.clone(),
                source,
            })?;
            Ok(path)
        })
        .collect()
}

/// A file name from a scenario id (ids are free text).
fn sanitize(id: &str) -> String {
    id.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// What a conversion produced.
#[derive(Debug, Clone, PartialEq)]
pub struct Converted {
    pub scenarios: usize,
    pub outputs: Vec<PathBuf>,
}

/// `prospect convert IN OUT`: JSON file or directory → shard (OUT ends in `.shard`),
/// shard or dataset → directory of JSON files, JSON file → JSON file (re-validated,
/// normalised).
pub fn convert(input: &Path, output: &Path) -> Result<Converted, InputError> {
    let scenarios = read_scenarios(input)?;
    let to_shard = output.extension().is_some_and(|e| e == SHARD_EXTENSION);
    let to_json_file = output.extension().is_some_and(|e| e == "json");
    let outputs = if to_shard {
        if let Some(parent) = output.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(|source| InputError::Io {
                path: parent.to_path_buf(),
                source,
            })?;
        }
        write_shard(output, &scenarios)?;
        vec![output.to_path_buf()]
    } else if to_json_file && scenarios.len() == 1 {
        std::fs::write(output, scenarios[0].to_json_string_pretty() + "\n").map_err(|source| {
            InputError::Io {
                path: output.to_path_buf(),
                source,
            }
        })?;
        vec![output.to_path_buf()]
    } else {
        write_json_dir(output, &scenarios)?
    };
    Ok(Converted {
        scenarios: scenarios.len(),
        outputs,
    })
}
