//! `prospect eval`: WOMD interactive metrics of any predictions, beside the
//! constant-velocity baseline, with paired-bootstrap intervals.

use crate::CliError;
use crate::table::{Table, bar};
use clap::{Args, ValueEnum};
use prospect_core::Scenario;
use prospect_core::metrics::eval::{
    MethodScores, PredictionRecord, constant_velocity, group_of, paired_bootstrap,
    parse_predictions,
};
use prospect_core::metrics::group::top_prediction_overlaps_itself;
use prospect_core::metrics::{Bucketing, Group, MetricsConfig, smoothness};
use prospect_data::dataset::{Dataset, Split};
use prospect_data::files::{InputKind, read_scenarios};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Args)]
pub struct EvalArgs {
    /// A dataset directory (its --split), or any scenario input.
    #[arg(long)]
    data: PathBuf,
    #[arg(long, default_value = "test", value_parser = ["train", "val", "test"])]
    split: String,
    /// A predictions file (JSON Lines), optionally named: NAME=FILE. Repeatable.
    #[arg(long = "predictions")]
    predictions: Vec<String>,
    /// A ProspectNet weights file to run and score, optionally named: NAME=FILE
    /// (its stage's mode unless --mode says otherwise), or a built-in predictor
    /// (`kinematic`). Repeatable.
    #[arg(long = "model")]
    models: Vec<String>,
    #[command(flatten)]
    run: crate::run::RunArgs,
    /// Paired-bootstrap 95% interval of A − B (method names). Repeatable.
    #[arg(long = "ci")]
    ci: Vec<String>,
    #[arg(long, default_value_t = 1000)]
    resamples: usize,
    /// Trajectory-type bucketing of mAP.
    #[arg(long, value_enum, default_value_t = BucketingArg::Official)]
    bucketing: BucketingArg,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
    /// Also score each source network on its own (`by_network` in --json).
    #[arg(long)]
    by_network: bool,
}

#[derive(Clone, Copy, ValueEnum)]
enum BucketingArg {
    /// waymo-open-dataset 1.6.7, the current challenge.
    Official,
    /// The 2022 release the paper used.
    #[value(name = "2022")]
    Release2022,
}

/// The indices of `scenarios` by source network, networks in name order.
pub fn by_network(scenarios: &[Scenario]) -> BTreeMap<&str, Vec<usize>> {
    let mut networks: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
    for (i, s) in scenarios.iter().enumerate() {
        networks.entry(s.source.network.as_str()).or_default().push(i);
    }
    networks
}

pub fn scenarios(path: &Path, split: &str) -> Result<Vec<Scenario>, CliError> {
    if InputKind::detect(path)? == InputKind::Dataset {
        let split = Split::parse(split).expect("clap checked the value");
        return Ok(Dataset::open(path)?.load(split)?);
    }
    Ok(read_scenarios(path)?)
}

/// `NAME=FILE`, or a bare FILE named `default`.
fn named<'a>(spec: &'a str, default: &str) -> (String, &'a str) {
    match spec.split_once('=') {
        Some((name, file)) if !name.is_empty() => (name.to_string(), file),
        _ => (default.to_string(), spec),
    }
}

fn check_unique(methods: &[(String, Vec<Group>)], name: &str) -> Result<(), CliError> {
    if methods.iter().any(|(n, _)| n == name) {
        return Err(CliError::Usage(format!(
            "two methods are named {name:?}: name them, NAME=FILE"
        )));
    }
    Ok(())
}

fn groups(
    method: &str,
    scenarios: &[Scenario],
    records: &BTreeMap<String, PredictionRecord>,
) -> Result<Vec<Group>, CliError> {
    scenarios
        .iter()
        .map(|s| {
            let record = records.get(&s.scenario_id).ok_or_else(|| {
                prospect_core::metrics::eval::EvalError::MissingPrediction {
                    method: method.into(),
                    scenario_id: s.scenario_id.clone(),
                }
            })?;
            Ok(group_of(method, s, record)?)
        })
        .collect()
}

pub fn run(args: EvalArgs) -> Result<(), CliError> {
    let config = MetricsConfig {
        bucketing: match args.bucketing {
            BucketingArg::Official => Bucketing::Official,
            BucketingArg::Release2022 => Bucketing::Release2022,
        },
        ..MetricsConfig::default()
    };
    let scenarios = scenarios(&args.data, &args.split)?;
    if scenarios.is_empty() {
        return Err(CliError::Usage(format!(
            "{}: no scenarios to evaluate",
            args.data.display()
        )));
    }
    let mut methods: Vec<(String, Vec<Group>)> = Vec::new();
    // |jerk| p95 of every method's K pairs (docs/metrics.md, smoothness).
    let mut jerk: BTreeMap<String, f64> = BTreeMap::new();
    let mut add_jerk = |name: &str, records: &BTreeMap<String, PredictionRecord>| {
        let trajectories = records.values().flat_map(|r| r.pairs.iter().flat_map(|p| p.trajectories.iter()));
        jerk.insert(name.to_string(), smoothness::trajectories_p95(trajectories));
    };
    let baseline: BTreeMap<String, PredictionRecord> = scenarios
        .iter()
        .map(|s| constant_velocity(s).map(|r| (r.scenario_id.clone(), r)))
        .collect::<Result<_, _>>()?;
    methods.push((
        "constant_velocity".into(),
        groups("constant_velocity", &scenarios, &baseline)?,
    ));
    add_jerk("constant_velocity", &baseline);
    for spec in &args.models {
        let (name, file) = named(spec, "model");
        let name = if crate::run::BUILT_IN.contains(&file) && name == "model" {
            file.replace('-', "_")
        } else {
            name
        };
        check_unique(&methods, &name)?;
        let records: BTreeMap<String, PredictionRecord> =
            crate::run::predict_model(file, args.run, &scenarios)?
                .into_iter()
                .map(|r| (r.scenario_id.clone(), r))
                .collect();
        methods.push((name.clone(), groups(&name, &scenarios, &records)?));
        add_jerk(&name, &records);
    }
    for spec in &args.predictions {
        let (name, file) = named(spec, "predictions");
        check_unique(&methods, &name)?;
        let text = std::fs::read_to_string(file).map_err(|source| CliError::Io {
            path: file.into(),
            source,
        })?;
        let records = parse_predictions(&name, &text)?;
        methods.push((name.clone(), groups(&name, &scenarios, &records)?));
        add_jerk(&name, &records);
    }
    let progress = bar(methods.len() as u64, "scoring");
    let scored: Vec<(String, MethodScores)> = methods
        .iter()
        .map(|(name, g)| {
            progress.inc(1);
            (name.clone(), MethodScores::score(g, &config))
        })
        .collect();
    progress.finish_and_clear();

    let truth_jerk = smoothness::truth_p95(&scenarios);
    // How often the most confident pair's two predictions overlap each other.
    let self_overlap: BTreeMap<&str, f64> = methods
        .iter()
        .map(|(name, g)| {
            let flags: Vec<bool> = g.iter().filter_map(|g| top_prediction_overlaps_itself(g, &config)).collect();
            let share = flags.iter().filter(|&&f| f).count() as f64 / flags.len().max(1) as f64;
            (name.as_str(), share)
        })
        .collect();
    let mut report = serde_json::Map::new();
    for (name, scores) in &scored {
        let mut value = serde_json::to_value(scores.report(&config)).expect("serialisable");
        value["jerk_p95"] = jerk[name].into();
        value["self_overlap_rate"] = self_overlap[name.as_str()].into();
        report.insert(name.clone(), value);
    }
    report.insert("truth_jerk_p95".into(), truth_jerk.into());
    let networks = by_network(&scenarios);
    let per_network: Vec<(&str, usize, Vec<(String, prospect_core::metrics::eval::MethodReport)>)> = if args.by_network {
        networks
            .iter()
            .map(|(network, indices)| {
                let rows = methods
                    .iter()
                    .map(|(name, g)| {
                        let subset: Vec<Group> = indices.iter().map(|&i| g[i].clone()).collect();
                        (name.clone(), MethodScores::score(&subset, &config).report(&config))
                    })
                    .collect();
                (*network, indices.len(), rows)
            })
            .collect()
    } else {
        Vec::new()
    };
    if args.by_network {
        let mut by = serde_json::Map::new();
        for (network, _, rows) in &per_network {
            let mut m = serde_json::Map::new();
            for (name, r) in rows {
                m.insert(name.clone(), serde_json::to_value(r).expect("serialisable"));
            }
            by.insert(network.to_string(), serde_json::Value::Object(m));
        }
        report.insert("by_network".into(), serde_json::Value::Object(by));
    }
    let mut intervals = serde_json::Map::new();
    for spec in &args.ci {
        let find = |n: &str| scored.iter().find(|(name, _)| name == n).map(|(_, s)| s);
        // Names may hold '-' themselves: take the split whose both sides are methods.
        let (a, b) = spec
            .match_indices('-')
            .find_map(|(i, _)| Some((find(&spec[..i])?, find(&spec[i + 1..])?)))
            .ok_or_else(|| {
                CliError::Usage(format!(
                    "--ci {spec}: expected A-B with two method names of this evaluation"
                ))
            })?;
        let ci = paired_bootstrap(a, b, &config, args.resamples, 2026);
        intervals.insert(
            spec.clone(),
            serde_json::to_value(ci).expect("serialisable"),
        );
    }
    if !intervals.is_empty() {
        report.insert("ci".into(), serde_json::Value::Object(intervals.clone()));
    }
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&report).expect("serialisable")
        );
        return Ok(());
    }
    println!("{} scenarios from {}", scenarios.len(), args.data.display());
    let mut t = Table::new([
        "method", "horizon", "minADE", "minFDE", "MR", "Overlap", "mAP",
    ]);
    for (name, scores) in &scored {
        let r = scores.report(&config);
        for (horizon, v) in r
            .steps
            .iter()
            .map(|(k, v)| (format!("{k} s"), v))
            .chain(std::iter::once(("mean".to_string(), &r.mean)))
        {
            t.row([
                name.clone(),
                horizon,
                format!("{:.3}", v.min_ade),
                format!("{:.3}", v.min_fde),
                format!("{:.3}", v.miss_rate),
                format!("{:.3}", v.overlap_rate),
                format!("{:.3}", v.map),
            ]);
        }
    }
    print!("{}", t.render());
    if !per_network.is_empty() {
        println!("\nBy network (8 s, and mAP over 3/5/8 s):");
        let mut t = Table::new(["network", "pairs", "method", "minFDE 8 s", "MR 8 s", "mAP 8 s", "mAP mean"]);
        for (network, count, rows) in &per_network {
            for (name, r) in rows {
                let at8 = r.steps.get("8").copied().unwrap_or(r.mean);
                t.row([
                    network.to_string(),
                    count.to_string(),
                    name.clone(),
                    format!("{:.3}", at8.min_fde),
                    format!("{:.3}", at8.miss_rate),
                    format!("{:.3}", at8.map),
                    format!("{:.3}", r.mean.map),
                ]);
            }
        }
        print!("{}", t.render());
    }
    let smooth: Vec<String> = jerk.iter().map(|(name, j)| format!("{name} {j:.2}")).collect();
    println!(
        "\n|jerk| p95, m/s³ (0.5 s differences, all K pairs): ground truth {truth_jerk:.2}; {}",
        smooth.join("; ")
    );
    let apart: Vec<String> = self_overlap.iter().map(|(name, r)| format!("{name} {r:.3}")).collect();
    println!(
        "\nthe top pair's two predictions overlap each other (0.5–8 s): {}",
        apart.join("; ")
    );
    for (spec, ci) in &intervals {
        println!(
            "\n95% paired-bootstrap intervals of {spec} ({} resamples):",
            args.resamples
        );
        let mut t = Table::new(["horizon", "minADE", "minFDE", "MR", "Overlap", "mAP"]);
        if let Some(per_step) = ci.as_object() {
            for (horizon, metrics) in per_step {
                let cell = |m: &str| {
                    metrics[m]
                        .as_array()
                        .map(|v| {
                            format!(
                                "[{:+.3}, {:+.3}]",
                                v[0].as_f64().unwrap_or(0.0),
                                v[1].as_f64().unwrap_or(0.0)
                            )
                        })
                        .unwrap_or_default()
                };
                t.row([
                    horizon.clone(),
                    cell("minADE"),
                    cell("minFDE"),
                    cell("miss_rate"),
                    cell("overlap_rate"),
                    cell("mAP"),
                ]);
            }
        }
        print!("{}", t.render());
    }
    Ok(())
}

#[derive(Args)]
pub struct CeilingArgs {
    /// A dataset directory (its --split), or any scenario input with a future.
    #[arg(long)]
    data: PathBuf,
    #[arg(long, default_value = "test", value_parser = ["train", "val", "test"])]
    split: String,
    /// Print the table as JSON.
    #[arg(long)]
    json: bool,
}

/// `prospect ceiling`: joint minFDE / MR at 3, 5 and 8 s of the oracle methods of
/// `prospect_core::metrics::ceiling` — what the data lets K = 6 pairs reach.
pub fn ceiling(args: CeilingArgs) -> Result<(), CliError> {
    use prospect_core::metrics::ceiling::{CeilingMethod, PROFILES_MPS2, predict};
    let config = MetricsConfig::default();
    let scenarios = scenarios(&args.data, &args.split)?;
    if scenarios.is_empty() {
        return Err(CliError::Usage(format!(
            "{}: no scenarios to evaluate",
            args.data.display()
        )));
    }
    let progress = bar(
        (CeilingMethod::ALL.len() * scenarios.len()) as u64,
        "ceiling",
    );
    let mut rows = Vec::new();
    for method in CeilingMethod::ALL {
        let groups: Vec<Group> = scenarios
            .iter()
            .map(|s| {
                progress.inc(1);
                let record = predict(s, method)?;
                Ok(group_of(method.label(), s, &record)?)
            })
            .collect::<Result<_, CliError>>()?;
        rows.push((
            method,
            MethodScores::score(&groups, &config).report(&config),
        ));
    }
    progress.finish_and_clear();
    if args.json {
        let report: serde_json::Map<String, serde_json::Value> = rows
            .iter()
            .map(|(m, r)| {
                (
                    m.label().to_string(),
                    serde_json::to_value(&r.steps).expect("serialisable"),
                )
            })
            .collect();
        println!(
            "{}",
            serde_json::to_string_pretty(&report).expect("serialisable")
        );
        return Ok(());
    }
    println!(
        "{} scenarios from {}; K = 6 joint pairs: A's profile i with B's profile 5 − i, accelerations {:?} m/s²",
        scenarios.len(),
        args.data.display(),
        PROFILES_MPS2
    );
    let mut t = Table::new([
        "method",
        "minFDE 3 s",
        "minFDE 5 s",
        "minFDE 8 s",
        "MR 3 s",
        "MR 5 s",
        "MR 8 s",
    ]);
    for (method, r) in &rows {
        let get = |h: &str, f: fn(&prospect_core::metrics::eval::MetricValues) -> f64| {
            r.steps
                .get(h)
                .map_or("-".to_string(), |v| format!("{:.3}", f(v)))
        };
        t.row([
            method.label().to_string(),
            get("3", |v| v.min_fde),
            get("5", |v| v.min_fde),
            get("8", |v| v.min_fde),
            get("3", |v| v.miss_rate),
            get("5", |v| v.miss_rate),
            get("8", |v| v.miss_rate),
        ]);
    }
    print!("{}", t.render());
    Ok(())
}
