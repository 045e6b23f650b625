//! Dataset directories: `{train,val,test}/*.shard` plus `manifest.json`.
//!
//! The manifest records what is in each split (scenario counts, shard files and sizes),
//! where the scenarios came from (network and seeds per split), and which generator
//! wrote them. Loading checks the shards against it.

use crate::shard::{SHARD_EXTENSION, ShardError, read_shard, write_shard};
use prospect_core::scenario::{Scenario, SourceKind};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

pub const MANIFEST_FILE: &str = "manifest.json";
pub const MANIFEST_VERSION: u32 = 1;

#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default, Serialize, Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum Split {
    #[default]
    Train,
    Val,
    Test,
}

impl Split {
    pub const ALL: [Split; 3] = [Split::Train, Split::Val, Split::Test];

    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Val => "val",
            Split::Test => "test",
        }
    }

    pub fn parse(name: &str) -> Option<Split> {
        Split::ALL.into_iter().find(|s| s.name() == name)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub manifest_version: u32,
    /// Tool and version that wrote the dataset.
    pub generator: String,
    pub splits: BTreeMap<Split, SplitInfo>,
    /// Scenario counts per (split, source kind, network), with the seeds seen.
    pub sources: Vec<SourceCount>,
    /// The simulations the scenarios were mined from (SUMO datasets).
    #[serde(default)]
    pub simulations: Vec<SimulationRecord>,
}

impl Manifest {
    pub fn new(generator: &str) -> Manifest {
        Manifest {
            manifest_version: MANIFEST_VERSION,
            generator: generator.to_string(),
            splits: BTreeMap::new(),
            sources: Vec::new(),
            simulations: Vec::new(),
        }
    }

    /// Bytes of all shards.
    pub fn bytes(&self) -> u64 {
        self.splits
            .values()
            .flat_map(|s| &s.shards)
            .map(|s| s.bytes)
            .sum()
    }

    /// Writes `dir/manifest.json`.
    pub fn write(&self, dir: &Path) -> Result<(), DatasetError> {
        let path = dir.join(MANIFEST_FILE);
        let text = serde_json::to_string_pretty(self).expect("a manifest always serialises");
        std::fs::write(&path, text + "\n").map_err(|source| DatasetError::Io { path, source })
    }
}

/// Writes `scenarios` as shards `dir/<split>/<stem>-NNNNN.shard` of at most
/// `shard_size`, numbered from `info`'s shards of that stem on, adding them to `info`.
pub fn write_shards(
    dir: &Path,
    split: Split,
    stem: &str,
    scenarios: &[Scenario],
    shard_size: usize,
    info: &mut SplitInfo,
) -> Result<(), DatasetError> {
    let first = info
        .shards
        .iter()
        .filter(|s| shard_of(&s.file, stem))
        .count();
    for (i, chunk) in scenarios.chunks(shard_size.max(1)).enumerate() {
        let i = first + i;
        let file = format!("{}/{stem}-{i:05}.{SHARD_EXTENSION}", split.name());
        let bytes = write_shard(&dir.join(&file), chunk)?;
        info.scenarios += chunk.len() as u64;
        info.shards.push(ShardInfo {
            file,
            scenarios: chunk.len() as u64,
            bytes,
        });
    }
    Ok(())
}

/// Whether shard path `file` (`<split>/<stem>-NNNNN.shard`) belongs to `stem`.
pub fn shard_of(file: &str, stem: &str) -> bool {
    file.split_once('/')
        .and_then(|(_, name)| {
            name.strip_prefix(stem)?
                .strip_prefix('-')?
                .strip_suffix(&format!(".{SHARD_EXTENSION}"))
        })
        .is_some_and(|n| n.len() == 5 && n.bytes().all(|b| b.is_ascii_digit()))
}

/// One simulation run of a dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationRecord {
    pub network: String,
    pub split: Split,
    pub seed: u64,
    /// Simulated time mined for pairs (after the warm-up), seconds.
    pub simulated_s: f64,
    /// Vehicles inserted per second.
    pub insertion_rate: f64,
    pub vehicles: u64,
    pub tracks: u64,
    /// Tracks split at a position jump (SUMO teleports).
    pub teleport_splits: u64,
    /// Tracks split at missing steps.
    pub gap_splits: u64,
    pub pairs: u64,
    /// Wall-clock seconds SUMO ran (0 in manifests that predate it).
    #[serde(default)]
    pub sumo_wall_s: f64,
    /// The state of each signalised link as vehicles entered it.
    #[serde(default)]
    pub link_entries: crate::sumo::signals::LinkEntries,
}

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SplitInfo {
    pub scenarios: u64,
    pub shards: Vec<ShardInfo>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShardInfo {
    /// Path relative to the dataset directory.
    pub file: String,
    pub scenarios: u64,
    pub bytes: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SourceCount {
    pub split: Split,
    pub kind: SourceKind,
    pub network: String,
    pub seeds: Vec<u64>,
    pub scenarios: u64,
}

#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error(transparent)]
    Shard(#[from] ShardError),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: invalid manifest: {message}")]
    BadManifest { path: PathBuf, message: String },
    #[error("{path}: manifest version {found} is not supported (this build reads {supported})")]
    UnsupportedManifest {
        path: PathBuf,
        found: u32,
        supported: u32,
    },
    #[error("{path}: the manifest lists {expected} scenarios, the shard holds {found}")]
    CountMismatch {
        path: PathBuf,
        expected: u64,
        found: u64,
    },
    #[error("{dir}: the dataset has no `{split}` split")]
    MissingSplit { dir: PathBuf, split: &'static str },
}

/// An opened dataset directory.
#[derive(Debug, Clone)]
pub struct Dataset {
    pub dir: PathBuf,
    pub manifest: Manifest,
}

impl Dataset {
    pub fn open(dir: &Path) -> Result<Dataset, DatasetError> {
        let path = dir.join(MANIFEST_FILE);
        let text = std::fs::read_to_string(&path).map_err(|source| DatasetError::Io {
            path: path.clone(),
            source,
        })?;
        let manifest: Manifest =
            serde_json::from_str(&text).map_err(|e| DatasetError::BadManifest {
                path: path.clone(),
                message: e.to_string(),
            })?;
        if manifest.manifest_version != MANIFEST_VERSION {
            return Err(DatasetError::UnsupportedManifest {
                path,
                found: manifest.manifest_version,
                supported: MANIFEST_VERSION,
            });
        }
        Ok(Dataset {
            dir: dir.to_path_buf(),
            manifest,
        })
    }

    pub fn has_split(&self, split: Split) -> bool {
        self.manifest.splits.contains_key(&split)
    }

    /// Loads every scenario of `split`, shards in parallel, in manifest order.
    pub fn load(&self, split: Split) -> Result<Vec<Scenario>, DatasetError> {
        let info = self
            .manifest
            .splits
            .get(&split)
            .ok_or(DatasetError::MissingSplit {
                dir: self.dir.clone(),
                split: split.name(),
            })?;
        let parts: Vec<Vec<Scenario>> = info
            .shards
            .par_iter()
            .map(|shard| {
                let path = self.dir.join(&shard.file);
                let scenarios = read_shard(&path)?;
                if scenarios.len() as u64 != shard.scenarios {
                    return Err(DatasetError::CountMismatch {
                        path,
                        expected: shard.scenarios,
                        found: scenarios.len() as u64,
                    });
                }
                Ok(scenarios)
            })
            .collect::<Result<_, DatasetError>>()?;
        Ok(parts.into_iter().flatten().collect())
    }

    /// Loads every split there is.
    pub fn load_all(&self) -> Result<Vec<(Split, Vec<Scenario>)>, DatasetError> {
        self.manifest
            .splits
            .keys()
            .map(|&split| Ok((split, self.load(split)?)))
            .collect()
    }
}

/// Writes a dataset directory: each split's scenarios in shards of at most
/// `shard_size`, then the manifest. Existing shards of a written split are replaced.
pub fn write_dataset(
    dir: &Path,
    splits: &[(Split, &[Scenario])],
    shard_size: usize,
    generator: &str,
) -> Result<Manifest, DatasetError> {
    let shard_size = shard_size.max(1);
    let mut manifest = Manifest::new(generator);
    for &(split, scenarios) in splits {
        let split_dir = dir.join(split.name());
        std::fs::create_dir_all(&split_dir).map_err(|source| DatasetError::Io {
            path: split_dir.clone(),
            source,
        })?;
        remove_old_shards(&split_dir)?;
        let mut info = SplitInfo::default();
        write_shards(dir, split, split.name(), scenarios, shard_size, &mut info)?;
        manifest.splits.insert(split, info);
        manifest.sources.extend(count_sources(split, scenarios));
    }
    manifest.write(dir)?;
    Ok(manifest)
}

/// Adds the scenarios of one simulation to the dataset at `dir` (created if missing) as
/// shards of `split`. Running the same (network, seed) again replaces its shards, so a
/// dataset can be rebuilt piece by piece.
pub fn append_simulation(
    dir: &Path,
    split: Split,
    scenarios: &[Scenario],
    record: SimulationRecord,
    shard_size: usize,
    generator: &str,
) -> Result<Manifest, DatasetError> {
    let mut manifest = if dir.join(MANIFEST_FILE).is_file() {
        Dataset::open(dir)?.manifest
    } else {
        Manifest::new(generator)
    };
    let stem = format!("{}-s{}", record.network, record.seed);
    // What this (network, seed) contributed before, in whichever split it was: shard
    // names are exactly `<split>/<stem>-NNNNN.shard`.
    let is_ours = |file: &str| shard_of(file, &stem);
    let old: Vec<String> = manifest
        .splits
        .values()
        .flat_map(|i| &i.shards)
        .map(|s| s.file.clone())
        .filter(|f| is_ours(f))
        .collect();
    for info in manifest.splits.values_mut() {
        info.shards.retain(|s| !is_ours(&s.file));
        info.scenarios = info.shards.iter().map(|s| s.scenarios).sum();
    }
    manifest
        .simulations
        .retain(|r| !(r.network == record.network && r.seed == record.seed));
    let split_dir = dir.join(split.name());
    std::fs::create_dir_all(&split_dir).map_err(|source| DatasetError::Io {
        path: split_dir.clone(),
        source,
    })?;
    // New shards first; old files are removed only once the manifest no longer lists them.
    let info = manifest.splits.entry(split).or_default();
    write_shards(dir, split, &stem, scenarios, shard_size, info)?;
    info.shards.sort_by(|a, b| a.file.cmp(&b.file));
    let written: std::collections::HashSet<String> =
        info.shards.iter().map(|s| s.file.clone()).collect();
    manifest.simulations.push(record);
    manifest
        .simulations
        .sort_by(|a, b| (&a.network, a.seed).cmp(&(&b.network, b.seed)));
    manifest.generator = generator.to_string();
    manifest.sources = sources_of_simulations(&manifest);
    manifest.write(dir)?;
    for file in old.iter().filter(|f| !written.contains(*f)) {
        let _ = std::fs::remove_file(dir.join(file));
    }
    Ok(manifest)
}

/// Merges simulated datasets (each made by [`append_simulation`]) into `out`, linking
/// their shards (copying where links cannot be made), so the parts stay whole and a
/// build can merge again after adding parts. A shard already in `out` with the size its
/// part's manifest records while the part lacks it was moved there by an earlier merge
/// and is kept. Shards in `out` that no part lists are removed. Parts must not share a
/// (network, seed).
pub fn merge_simulations(
    out: &Path,
    parts: &[PathBuf],
    generator: &str,
) -> Result<Manifest, DatasetError> {
    // Open and check every part before moving anything.
    let opened: Vec<Dataset> = parts
        .iter()
        .map(|p| Dataset::open(p))
        .collect::<Result<_, _>>()?;
    let mut seen = std::collections::HashSet::new();
    for ds in &opened {
        for shard in ds.manifest.splits.values().flat_map(|s| &s.shards) {
            if !seen.insert(shard.file.clone()) {
                return Err(DatasetError::BadManifest {
                    path: ds.dir.join(MANIFEST_FILE),
                    message: format!(
                        "shard {} is also in another part (the same network and seed twice?)",
                        shard.file
                    ),
                });
            }
        }
    }
    let mut manifest = Manifest::new(generator);
    for ds in opened {
        for (split, info) in ds.manifest.splits {
            let target = manifest.splits.entry(split).or_default();
            for shard in info.shards {
                let (from, to) = (ds.dir.join(&shard.file), out.join(&shard.file));
                let io = |source| DatasetError::Io {
                    path: to.clone(),
                    source,
                };
                std::fs::create_dir_all(to.parent().expect("shards sit in a split directory"))
                    .map_err(io)?;
                let size = |p: &Path| std::fs::metadata(p).ok().map(|m| m.len());
                if from.is_file() {
                    if to.exists() {
                        std::fs::remove_file(&to).map_err(io)?;
                    }
                    if std::fs::hard_link(&from, &to).is_err() {
                        std::fs::copy(&from, &to).map_err(io)?;
                    }
                } else if size(&to) != Some(shard.bytes) {
                    return Err(DatasetError::Io {
                        path: from,
                        source: std::io::Error::from(std::io::ErrorKind::NotFound),
                    });
                }
                target.scenarios += shard.scenarios;
                target.shards.push(shard);
            }
            target.shards.sort_by(|a, b| a.file.cmp(&b.file));
        }
        manifest.simulations.extend(ds.manifest.simulations);
    }
    manifest
        .simulations
        .sort_by(|a, b| (&a.network, a.seed).cmp(&(&b.network, b.seed)));
    manifest.sources = sources_of_simulations(&manifest);
    manifest.write(out)?;
    let listed: std::collections::HashSet<PathBuf> = manifest
        .splits
        .values()
        .flat_map(|i| &i.shards)
        .map(|s| out.join(&s.file))
        .collect();
    for split in manifest.splits.keys() {
        let Ok(entries) = std::fs::read_dir(out.join(split.name())) else {
            continue;
        };
        for path in entries.filter_map(|e| e.ok().map(|e| e.path())) {
            if path.extension().is_some_and(|e| e == SHARD_EXTENSION) && !listed.contains(&path) {
                let _ = std::fs::remove_file(&path);
            }
        }
    }
    Ok(manifest)
}

/// Source counts of a simulated dataset, from its simulation records (each record's
/// pairs are its scenarios) and the split its shards are in.
fn sources_of_simulations(manifest: &Manifest) -> Vec<SourceCount> {
    let mut sources: Vec<SourceCount> = Vec::new();
    for record in &manifest.simulations {
        match sources
            .iter_mut()
            .find(|c| c.split == record.split && c.network == record.network)
        {
            Some(c) => {
                c.scenarios += record.pairs;
                if let Err(at) = c.seeds.binary_search(&record.seed) {
                    c.seeds.insert(at, record.seed);
                }
            }
            None => sources.push(SourceCount {
                split: record.split,
                kind: SourceKind::Sumo,
                network: record.network.clone(),
                seeds: vec![record.seed],
                scenarios: record.pairs,
            }),
        }
    }
    sources.sort_by(|a, b| (a.split, &a.network).cmp(&(b.split, &b.network)));
    sources
}

fn remove_old_shards(split_dir: &Path) -> Result<(), DatasetError> {
    let io = |source| DatasetError::Io {
        path: split_dir.to_path_buf(),
        source,
    };
    for entry in std::fs::read_dir(split_dir).map_err(io)? {
        let path = entry.map_err(io)?.path();
        if path.extension().is_some_and(|e| e == SHARD_EXTENSION) {
            std::fs::remove_file(&path).map_err(|source| DatasetError::Io { path, source })?;
        }
    }
    Ok(())
}

fn count_sources(split: Split, scenarios: &[Scenario]) -> Vec<SourceCount> {
    let mut by_network: BTreeMap<(String, String), SourceCount> = BTreeMap::new();
    for s in scenarios {
        let key = (format!("{:?}", s.source.kind), s.source.network.clone());
        let entry = by_network.entry(key).or_insert_with(|| SourceCount {
            split,
            kind: s.source.kind,
            network: s.source.network.clone(),
            seeds: Vec::new(),
            scenarios: 0,
        });
        entry.scenarios += 1;
        if let Some(seed) = s.source.seed {
            if let Err(at) = entry.seeds.binary_search(&seed) {
                entry.seeds.insert(at, seed);
            }
        }
    }
    by_network.into_values().collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use prospect_core::synthetic::{SyntheticConfig, junction_scenario};

    #[test]
    fn dataset_round_trip_and_manifest_counts() {
        let dir = tempfile::tempdir().unwrap();
        let config = SyntheticConfig::default();
        let train: Vec<Scenario> = (0..11).map(|s| junction_scenario(s, &config)).collect();
        let test: Vec<Scenario> = (100..103).map(|s| junction_scenario(s, &config)).collect();
        let manifest = write_dataset(
            dir.path(),
            &[(Split::Train, &train), (Split::Test, &test)],
            4,
            "test",
        )
        .unwrap();
        assert_eq!(manifest.splits[&Split::Train].shards.len(), 3);
        assert_eq!(manifest.splits[&Split::Train].scenarios, 11);
        assert_eq!(manifest.sources[0].seeds.len(), 11);

        let ds = Dataset::open(dir.path()).unwrap();
        assert_eq!(ds.manifest, manifest);
        assert_eq!(ds.load(Split::Train).unwrap(), train);
        assert_eq!(ds.load(Split::Test).unwrap(), test);
        assert!(matches!(
            ds.load(Split::Val),
            Err(DatasetError::MissingSplit { split: "val", .. })
        ));
    }

    #[test]
    fn appending_simulations_replaces_a_rerun_and_keeps_the_rest() {
        let dir = tempfile::tempdir().unwrap();
        let config = SyntheticConfig::default();
        let scenes = |seeds: std::ops::Range<u64>| {
            seeds
                .map(|s| junction_scenario(s, &config))
                .collect::<Vec<_>>()
        };
        let record = |network: &str, split, seed, pairs| SimulationRecord {
            network: network.into(),
            split,
            seed,
            simulated_s: 3600.0,
            insertion_rate: 1.0,
            vehicles: 10,
            tracks: 11,
            teleport_splits: 1,
            gap_splits: 0,
            pairs,
            sumo_wall_s: 0.0,
            link_entries: Default::default(),
        };
        // Synthetic scenes stand in for mined ones; the stem comes from the record.
        append_simulation(
            dir.path(),
            Split::Train,
            &scenes(0..5),
            record("grid", Split::Train, 1, 5),
            2,
            "t",
        )
        .unwrap();
        append_simulation(
            dir.path(),
            Split::Test,
            &scenes(5..8),
            record("city", Split::Test, 1, 3),
            2,
            "t",
        )
        .unwrap();
        let m = append_simulation(
            dir.path(),
            Split::Train,
            &scenes(10..14),
            record("grid", Split::Train, 1, 4),
            2,
            "t",
        )
        .unwrap();
        assert_eq!(
            m.splits[&Split::Train].scenarios,
            4,
            "the rerun replaced the first run"
        );
        assert_eq!(m.splits[&Split::Test].scenarios, 3);
        assert_eq!(m.simulations.len(), 2);
        let ds = Dataset::open(dir.path()).unwrap();
        assert_eq!(ds.load(Split::Train).unwrap(), scenes(10..14));
        assert_eq!(
            m.sources
                .iter()
                .map(|s| (s.split, s.network.as_str(), s.scenarios))
                .collect::<Vec<_>>(),
            [(Split::Train, "grid", 4), (Split::Test, "city", 3)]
        );
        let files = std::fs::read_dir(dir.path().join("train")).unwrap().count();
        assert_eq!(files, 2, "old shards are removed");
    }

    #[test]
    fn merging_again_after_adding_a_part_keeps_every_shard() {
        let root = tempfile::tempdir().unwrap();
        let (parts, out) = (root.path().join("parts"), root.path().join("out"));
        let config = SyntheticConfig::default();
        let part = |network: &str, seed: u64, scenes: std::ops::Range<u64>| {
            let scenarios: Vec<_> = scenes.map(|s| junction_scenario(s, &config)).collect();
            let record = SimulationRecord {
                network: network.into(),
                split: Split::Train,
                seed,
                simulated_s: 3600.0,
                insertion_rate: 1.0,
                vehicles: 10,
                tracks: 10,
                teleport_splits: 0,
                gap_splits: 0,
                pairs: scenarios.len() as u64,
                sumo_wall_s: 0.0,
                link_entries: Default::default(),
            };
            let dir = parts.join(format!("{network}-s{seed}"));
            append_simulation(&dir, Split::Train, &scenarios, record, 2, "t").unwrap();
            dir
        };
        let a = part("grid", 1, 0..3);
        let m = merge_simulations(&out, std::slice::from_ref(&a), "t").unwrap();
        assert_eq!(m.splits[&Split::Train].scenarios, 3);
        // A stale shard of an earlier plan goes.
        std::fs::write(out.join("train/old-s9-00000.shard"), b"stale").unwrap();
        let b = part("city", 2, 3..8);
        let m = merge_simulations(&out, &[a.clone(), b.clone()], "t").unwrap();
        assert_eq!(m.splits[&Split::Train].scenarios, 8);
        assert!(!out.join("train/old-s9-00000.shard").exists());
        for dir in [&a, &b, &out] {
            Dataset::open(dir).unwrap().load(Split::Train).unwrap();
        }
        // Shards an earlier merge moved out of a part are found in the output.
        for shard in &Dataset::open(&a).unwrap().manifest.splits[&Split::Train].shards {
            std::fs::remove_file(a.join(&shard.file)).unwrap();
        }
        let m = merge_simulations(&out, &[a.clone(), b], "t").unwrap();
        assert_eq!(m.splits[&Split::Train].scenarios, 8);
        assert_eq!(Dataset::open(&out).unwrap().load(Split::Train).unwrap().len(), 8);
        // A part missing a shard the output does not hold either is an error.
        let of_a = m.splits[&Split::Train].shards.iter().find(|s| s.file.contains("grid-s1"));
        std::fs::remove_file(out.join(&of_a.unwrap().file)).unwrap();
        assert!(merge_simulations(&out, &[a], "t").is_err());
    }

    #[test]
    fn shard_names_belong_to_exactly_one_stem() {
        assert!(shard_of("train/grid-s1-00003.shard", "grid-s1"));
        assert!(
            !shard_of("train/grid-s1-s2-00003.shard", "grid-s1"),
            "network grid-s1 with seed 2 is not seed 1 of grid"
        );
        assert!(!shard_of("train/grid-s1-0003.shard", "grid-s1"));
        assert!(!shard_of("train/a-b-00000.shard", "a"));
    }

    #[test]
    fn a_shard_that_disagrees_with_the_manifest_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let config = SyntheticConfig::default();
        let train: Vec<Scenario> = (0..3).map(|s| junction_scenario(s, &config)).collect();
        write_dataset(dir.path(), &[(Split::Train, &train)], 10, "test").unwrap();
        write_shard(&dir.path().join("train/train-00000.shard"), &train[..2]).unwrap();
        let e = Dataset::open(dir.path())
            .unwrap()
            .load(Split::Train)
            .unwrap_err();
        assert!(
            matches!(
                e,
                DatasetError::CountMismatch {
                    expected: 3,
                    found: 2,
                    ..
                }
            ),
            "{e}"
        );
    }
}
