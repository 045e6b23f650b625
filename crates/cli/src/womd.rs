//! `prospect import-womd`: WOMD TFRecord files → a dataset of shards, streaming.

use crate::CliError;
use crate::table::spinner;
use clap::Args;
use prospect_core::scenario::{Scenario, SourceKind};
use prospect_data::dataset::{Dataset, Manifest, ShardInfo, SourceCount, Split};
use prospect_data::shard::{SHARD_EXTENSION, write_shard};
use prospect_data::womd::{Dropped, TfRecordScenarios};
use std::path::{Path, PathBuf};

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

fn write(
    out: &Path,
    split: Split,
    stem: &str,
    index: usize,
    batch: &mut Vec<Scenario>,
) -> Result<ShardInfo, CliError> {
    let file = format!("{}/{stem}-{index:05}.{SHARD_EXTENSION}", split.name());
    let bytes = write_shard(&out.join(&file), batch)?;
    let info = ShardInfo {
        file,
        scenarios: batch.len() as u64,
        bytes,
    };
    batch.clear();
    Ok(info)
}

pub fn run(args: ImportArgs) -> Result<(), CliError> {
    let split = Split::parse(&args.split).expect("clap checked the value");
    let generator = format!("prospect import-womd {}", env!("CARGO_PKG_VERSION"));
    let mut manifest = if args
        .out
        .join(prospect_data::dataset::MANIFEST_FILE)
        .is_file()
    {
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
    let mut total = 0u64;
    let mut dropped = Dropped::default();
    let progress = spinner("importing".into());
    for file in &args.files {
        let network = file
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let stem = network.replace(['.', ' '], "_");
        // Re-importing a file replaces what it gave before.
        for info in manifest.splits.values_mut() {
            info.shards
                .retain(|s| !s.file.contains(&format!("/{stem}-")));
            info.scenarios = info.shards.iter().map(|s| s.scenarios).sum();
        }
        manifest.sources.retain(|s| s.network != network);
        let mut scenarios = TfRecordScenarios::open(file)?;
        let (mut batch, mut shards, mut count) = (Vec::with_capacity(shard_size), Vec::new(), 0u64);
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
                shards.push(write(&args.out, split, &stem, shards.len(), &mut batch)?);
            }
        }
        if !batch.is_empty() {
            shards.push(write(&args.out, split, &stem, shards.len(), &mut batch)?);
        }
        total += count;
        dropped += scenarios.dropped;
        let target = manifest.splits.entry(split).or_default();
        target.scenarios += count;
        target.shards.extend(shards);
        target.shards.sort_by(|a, b| a.file.cmp(&b.file));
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
    println!(
        "imported {total} scenarios into {} (dropped: {} polylines of under 2 points, {} references to absent features; not carried: {} polygons)",
        args.out.display(),
        dropped.short_polylines,
        dropped.dangling_references,
        dropped.polygons
    );
    Ok(())
}
