//! `prospect info`: what a scenario file, shard, dataset or JSON directory holds.

use crate::CliError;
use crate::table::Table;
use prospect_core::scenario::{CURRENT_STEP, ObjectType, Scenario};
use prospect_data::dataset::{Dataset, Split};
use prospect_data::files::{InputKind, read_json, read_scenarios};
use prospect_data::shard::read_shard;
use std::collections::BTreeMap;
use std::path::Path;

pub fn run(path: &Path) -> Result<(), CliError> {
    let kind = InputKind::detect(path)?;
    match kind {
        InputKind::JsonFile => print!("{}", scenario_table(&read_json(path)?).render()),
        InputKind::Shard => {
            let scenarios = read_shard(path)?;
            let bytes = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
            println!(
                "shard {}: {} scenarios, {}",
                path.display(),
                scenarios.len(),
                human_bytes(bytes)
            );
            print!("{}", group_table(&[("-", scenarios.as_slice())]).render());
            print_quality(scenarios);
        }
        InputKind::Dataset => {
            let ds = Dataset::open(path)?;
            println!(
                "dataset {} (written by {})",
                path.display(),
                ds.manifest.generator
            );
            let mut files = Table::new(["split", "scenarios", "shards", "size"]);
            for (split, info) in &ds.manifest.splits {
                let bytes: u64 = info.shards.iter().map(|s| s.bytes).sum();
                files.row([
                    split.name().to_string(),
                    info.scenarios.to_string(),
                    info.shards.len().to_string(),
                    human_bytes(bytes),
                ]);
            }
            print!("{}\n", files.render());
            let loaded = ds.load_all()?;
            let groups: Vec<(&str, &[Scenario])> = loaded
                .iter()
                .map(|(s, v): &(Split, Vec<Scenario>)| (s.name(), v.as_slice()))
                .collect();
            print!("{}", group_table(&groups).render());
            println!();
            print!("{}", quality_table(Some(&ds.manifest), &groups).render());
            println!();
            print!("{}", visibility_table(Some(&ds.manifest), &groups).render());
        }
        InputKind::JsonDir | InputKind::TfRecord => {
            let scenarios = read_scenarios(path)?;
            let what = if kind == InputKind::TfRecord {
                "WOMD TFRecord"
            } else {
                "directory"
            };
            let unit = if kind == InputKind::TfRecord {
                "scenarios"
            } else {
                "scenario JSON files"
            };
            println!("{what} {}: {} {unit}", path.display(), scenarios.len());
            print!("{}", group_table(&[("-", scenarios.as_slice())]).render());
            print_quality(scenarios);
        }
    }
    Ok(())
}

fn scenario_table(s: &Scenario) -> Table {
    let mut t = Table::text(["field", "value"]);
    let seed = s
        .source
        .seed
        .map(|v| format!(" · seed {v}"))
        .unwrap_or_default();
    t.row(["scenario".to_string(), s.scenario_id.clone()]);
    t.row([
        "source".to_string(),
        format!(
            "{} · {}{seed} · {:.1}–{:.1} s",
            s.source.kind.name(),
            s.source.network,
            s.source.window_s[0],
            s.source.window_s[1]
        ),
    ]);
    t.row(["generator".to_string(), s.source.generator.clone()]);
    t.row([
        "future".to_string(),
        if s.has_future {
            format!("yes ({} steps)", s.num_steps())
        } else {
            format!("no ({} history steps)", s.num_steps())
        },
    ]);
    let describe = |id: i64| match s.track(id) {
        Some(tr) => format!("track {id} ({})", tr.object_type.name()),
        None => format!("track {id} (missing)"),
    };
    let kind = s
        .interaction
        .map(|k| format!(" · {}", k.name()))
        .unwrap_or_default();
    t.row([
        "pair".to_string(),
        format!(
            "A = {}, B = {}{kind}",
            describe(s.interactive_pair[0]),
            describe(s.interactive_pair[1])
        ),
    ]);
    t.row(["predict".to_string(), format!("{:?}", s.tracks_to_predict)]);
    let mut by_type = BTreeMap::new();
    for tr in &s.tracks {
        *by_type.entry(tr.object_type).or_insert(0usize) += 1;
    }
    let types: Vec<String> = ObjectType::ALL
        .iter()
        .filter_map(|ty| by_type.get(ty).map(|n| format!("{} {n}", ty.name())))
        .collect();
    let now = s
        .tracks
        .iter()
        .filter(|t| t.is_valid_at(CURRENT_STEP))
        .count();
    t.row([
        "tracks".to_string(),
        format!(
            "{} ({}) · {now} valid now",
            s.tracks.len(),
            types.join(", ")
        ),
    ]);
    let junction = s.map.lanes.iter().filter(|l| l.is_junction).count();
    let signals = if s.map.traffic_lights.is_empty() {
        "no signal states".to_string()
    } else {
        format!(
            "signal states for {} lanes",
            s.map.traffic_lights.iter().map(Vec::len).max().unwrap_or(0)
        )
    };
    t.row([
        "map".to_string(),
        format!(
            "{} lanes ({junction} in junctions), {} road edges, {} road lines, {} stop lines, {signals}",
            s.map.lanes.len(),
            s.map.road_edges.len(),
            s.map.road_lines.len(),
            s.map.stop_lines.len()
        ),
    ]);
    let (min, max) = extent(s);
    t.row([
        "extent".to_string(),
        format!(
            "{:.0} × {:.0} m, x {:.1}…{:.1}, y {:.1}…{:.1}",
            max[0] - min[0],
            max[1] - min[1],
            min[0],
            max[0],
            min[1],
            max[1]
        ),
    ]);
    t
}

fn extent(s: &Scenario) -> ([f64; 2], [f64; 2]) {
    let mut min = [f64::INFINITY; 2];
    let mut max = [f64::NEG_INFINITY; 2];
    for p in s.map.lanes.iter().flat_map(|l| l.points.iter()) {
        for i in 0..2 {
            min[i] = min[i].min(p[i]);
            max[i] = max[i].max(p[i]);
        }
    }
    (min, max)
}

/// One row per (group, source network): counts and means.
fn group_table(groups: &[(&str, &[Scenario])]) -> Table {
    let mut t = Table::new([
        "split",
        "network",
        "scenarios",
        "with future",
        "tracks/scn",
        "lanes/scn",
        "interactions",
    ]);
    for (name, scenarios) in groups {
        let mut by_network: BTreeMap<&str, Vec<&Scenario>> = BTreeMap::new();
        for s in *scenarios {
            by_network
                .entry(s.source.network.as_str())
                .or_default()
                .push(s);
        }
        for (network, list) in by_network {
            let n = list.len() as f64;
            let tracks: usize = list.iter().map(|s| s.tracks.len()).sum();
            let lanes: usize = list.iter().map(|s| s.map.lanes.len()).sum();
            let future = list.iter().filter(|s| s.has_future).count();
            let mut kinds: BTreeMap<String, usize> = BTreeMap::new();
            for s in &list {
                let k = s.interaction.map(|k| k.name().to_string());
                *kinds
                    .entry(k.unwrap_or_else(|| "unlabelled".into()))
                    .or_default() += 1;
            }
            let kinds: Vec<String> = kinds
                .iter()
                .map(|(k, c)| format!("{k} {:.0}%", 100.0 * *c as f64 / n))
                .collect();
            t.row([
                name.to_string(),
                network.to_string(),
                list.len().to_string(),
                future.to_string(),
                format!("{:.1}", tracks as f64 / n),
                format!("{:.1}", lanes as f64 / n),
                kinds.join(", "),
            ]);
        }
    }
    t
}

/// The quality tables of scenarios outside a dataset (no simulated hours known).
fn print_quality(scenarios: Vec<Scenario>) {
    let groups = [("-", scenarios.as_slice())];
    println!();
    print!("{}", quality_table(None, &groups).render());
    println!();
    print!("{}", visibility_table(None, &groups).render());
}

/// Per network: what the scenes show of what decides the future (docs/data.md), the
/// state of signalised links as SUMO's vehicles entered them, the marginal-stage agent
/// samples, and SUMO's cost.
fn visibility_table(
    manifest: Option<&prospect_data::Manifest>,
    groups: &[(&str, &[Scenario])],
) -> Table {
    use prospect_data::quality::{agent_samples, visibility_by_network};
    let mut t = Table::new([
        "network",
        "split",
        "signals",
        "stop signs",
        "standing now",
        "of which start",
        "stop later",
        "8 s end mapped",
        "entries go/caution/stop",
        "agent samples",
        "SUMO s per sim h",
    ]);
    let pct = |n: usize, d: usize| format!("{:.1}%", 100.0 * n as f64 / d.max(1) as f64);
    for (name, scenarios) in groups {
        for (network, v) in visibility_by_network(*scenarios) {
            let sims = simulations(manifest, &network, name);
            let mut entries = prospect_data::sumo::signals::LinkEntries::default();
            for r in &sims {
                entries.merge(&r.link_entries);
            }
            let total = entries.total() as usize;
            let entries_text = if total == 0 {
                "-".to_string()
            } else {
                format!(
                    "{} / {} / {} of {total}",
                    pct(entries.go as usize, total),
                    pct(entries.caution as usize, total),
                    pct(entries.stop as usize, total)
                )
            };
            let hours: f64 = sims.iter().map(|r| r.simulated_s).sum::<f64>() / 3600.0;
            let wall: f64 = sims.iter().map(|r| r.sumo_wall_s).sum();
            let cost = if wall > 0.0 {
                format!("{:.0}", wall / hours)
            } else {
                "-".into()
            };
            let of_network = scenarios.iter().filter(|s| s.source.network == network);
            t.row([
                network.clone(),
                name.to_string(),
                pct(v.with_signals, v.scenes),
                pct(v.with_stop_signs, v.scenes),
                pct(v.standing_now, v.agents),
                pct(v.starting, v.standing_now),
                pct(v.stopping, v.agents),
                pct(v.endpoint_mapped, v.agents),
                entries_text,
                agent_samples(of_network).to_string(),
                cost,
            ]);
        }
    }
    t
}

/// The manifest's simulations of one network and split.
fn simulations<'a>(
    manifest: Option<&'a prospect_data::Manifest>,
    network: &str,
    split: &str,
) -> Vec<&'a prospect_data::dataset::SimulationRecord> {
    manifest
        .iter()
        .flat_map(|m| m.simulations.iter())
        .filter(|r| r.network == network && r.split.name() == split)
        .collect()
}

/// Per network: pairs per simulated hour, kinds, yielding, smoothness, teleports.
fn quality_table(
    manifest: Option<&prospect_data::Manifest>,
    groups: &[(&str, &[Scenario])],
) -> Table {
    let mut t = Table::new([
        "network",
        "split",
        "sim h",
        "pairs",
        "pairs/h",
        "crossing",
        "turn/oncoming",
        "merge",
        "following",
        "yield",
        "|jerk| p95",
        "teleport splits",
    ]);
    for (name, scenarios) in groups {
        for (network, q) in prospect_data::quality::by_network(*scenarios) {
            let sims = simulations(manifest, &network, name);
            let hours: f64 = sims.iter().map(|r| r.simulated_s).sum::<f64>() / 3600.0;
            let teleports: u64 = sims.iter().map(|r| r.teleport_splits).sum();
            let pct = |v: f64| format!("{:.0}%", 100.0 * v);
            let (hours_text, rate, teleports) = if sims.is_empty() {
                ("-".to_string(), "-".to_string(), "-".to_string())
            } else {
                (
                    format!("{hours:.2}"),
                    format!("{:.0}", q.pairs as f64 / hours.max(1e-9)),
                    teleports.to_string(),
                )
            };
            t.row([
                network.clone(),
                name.to_string(),
                hours_text,
                q.pairs.to_string(),
                rate,
                pct(q.share("crossing")),
                pct(q.share("turn_vs_oncoming")),
                pct(q.share("merge")),
                pct(q.share("following")),
                pct(q.yield_share()),
                format!("{:.2}", q.jerk_p95()),
                teleports,
            ]);
        }
    }
    t
}

pub fn human_bytes(bytes: u64) -> String {
    let b = bytes as f64;
    if b >= 1e9 {
        format!("{:.2} GB", b / 1e9)
    } else if b >= 1e6 {
        format!("{:.1} MB", b / 1e6)
    } else if b >= 1e3 {
        format!("{:.1} kB", b / 1e3)
    } else {
        format!("{bytes} B")
    }
}

/// `prospect info --model FILE|default`: the config of a weights file, its parameter
/// count and the FLOPs of one joint forward of one pair.
pub fn model(spec: &str) -> Result<(), CliError> {
    use prospect_core::model::config::ModelConfig;
    let (config, params) = if spec == "default" {
        (ModelConfig::default(), None)
    } else {
        model_file(spec)?
    };
    let flops = config.flops();
    println!(
        "{}",
        serde_json::to_string_pretty(&config).expect("serializable")
    );
    let mut t = Table::new(["part", "MFLOP per pair"]);
    let m = |f: u64| format!("{:.1}", f as f64 / 1e6);
    t.row(["encoder (both agents)".to_string(), m(flops.encoder)]);
    t.row([
        "marginal heads (every prediction)".to_string(),
        m(flops.marginal_heads),
    ]);
    t.row(["joint block".to_string(), m(flops.joint_block)]);
    t.row(["pair scoring".to_string(), m(flops.pair_scoring)]);
    t.row(["total".to_string(), m(flops.total())]);
    print!("{}", t.render());
    if let Some(p) = params {
        println!("{p} parameters ({} stage)", config.stage.name());
    }
    Ok(())
}

/// A weights file through core's loader: its config and parameter count.
fn model_file(
    path: &str,
) -> Result<(prospect_core::model::config::ModelConfig, Option<usize>), CliError> {
    let model = crate::run::load_model(path.as_ref())?;
    Ok((model.config().clone(), Some(model.parameter_count())))
}
