//! `prospect import-womd`: WOMD TFRecord files → a dataset of shards, streaming.

use crate::CliError;
use crate::table::spinner;
use clap::Args;
use prospect_core::scenario::SourceKind;
use prospect_data::dataset::{
    Dataset, MANIFEST_FILE, Manifest, SourceCount, Split, shard_of, write_shards,
};
use prospect_data::womd::{Dropped, TfRecordScenarios};
use std::collections::HashSet;
use std::path::PathBuf;

#[derive(Args)]
pub struct ImportArgs {
    /// TFRecord files of WOMD `Scenario` protos (interactive splits).
    #[arg(required = true)]
    files: Vec<PathBuf>,
    #[arg(long)]
    out: PathBuf,
    /// The split the scenarios go to.
    #[arg(long, default_value = "val", value_parser = ["train", "val", "test"])]
    split: String,
    #[arg(long, default_value_t = 500)]
    shard_size: usize,
}

pub fn run(args: ImportArgs) -> Result<(), CliError> {
    let split = Split::parse(&args.split).expect("clap checked the value");
    let generator = format!("prospect import-womd {}", env!("CARGO_PKG_VERSION"));
    let mut manifest = if args.out.join(MANIFEST_FILE).is_file() {
        Dataset::open(&args.out)?.manifest
    } else {
        Manifest::new(&generator)
    };
    let split_dir = args.out.join(split.name());
    std::fs::create_dir_all(&split_dir).map_err(|source| CliError::Io {
        path: split_dir.clone(),
        source,
    })?;
    let shard_size = args.shard_size.max(1);
    let (mut total, mut dropped) = (0u64, Dropped::default());
    let mut stems = HashSet::new();
    let mut stale = Vec::new();
    let progress = spinner("importing".into());
    for file in &args.files {
        let network = file
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let stem = network.replace(['.', ' '], "_");
        if !stems.insert(stem.clone()) {
            return Err(CliError::Usage(format!(
                "{}: another input has the same file name; import them into separate datasets",
                file.display()
            )));
        }
        // Re-importing a file replaces what it gave before; its old shard files are
        // removed once the new manifest is written.
        for info in manifest.splits.values_mut() {
            stale.extend(
                info.shards
                    .iter()
                    .filter(|s| shard_of(&s.file, &stem))
                    .map(|s| s.file.clone()),
            );
            info.shards.retain(|s| !shard_of(&s.file, &stem));
            info.scenarios = info.shards.iter().map(|s| s.scenarios).sum();
        }
        manifest.sources.retain(|s| s.network != network);
        let mut scenarios = TfRecordScenarios::open(file)?;
        let target = manifest.splits.entry(split).or_default();
        let mut batch = Vec::with_capacity(shard_size);
        let mut count = 0u64;
        // One shard at a time: a file of any size is never held in memory whole.
        for scenario in scenarios.by_ref() {
            batch.push(scenario?);
            count += 1;
            progress.set_message(format!(
                "importing {} ({} scenarios)",
                file.display(),
                total + count
            ));
            if batch.len() == shard_size {
                write_shards(&args.out, split, &stem, &batch, shard_size, target)?;
                batch.clear();
            }
        }
        write_shards(&args.out, split, &stem, &batch, shard_size, target)?;
        target.shards.sort_by(|a, b| a.file.cmp(&b.file));
        total += count;
        dropped += scenarios.dropped;
        manifest.sources.push(SourceCount {
            split,
            kind: SourceKind::Womd,
            network,
            seeds: vec![],
            scenarios: count,
        });
    }
    progress.finish_and_clear();
    manifest.generator = generator;
    manifest.write(&args.out)?;
    let current: HashSet<&str> = manifest
        .splits
        .values()
        .flat_map(|i| &i.shards)
        .map(|s| s.file.as_str())
        .collect();
    for file in stale.iter().filter(|f| !current.contains(f.as_str())) {
        let _ = std::fs::remove_file(args.out.join(file));
    }
    println!(
        "imported {total} scenarios into {} (dropped: {} polylines of under 2 points, {} references to absent features; not carried: {} polygons)",
        args.out.display(),
        dropped.short_polylines,
        dropped.dangling_references,
        dropped.polygons
    );
    Ok(())
}
