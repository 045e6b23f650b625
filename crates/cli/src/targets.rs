//! `prospect targets`: how close the target candidates come to where agents end up
//! (best-mode displacement) for several sampling parameter sets, as in the paper's
//! Appendix A.

use crate::CliError;
use crate::table::{Table, bar};
use clap::Args;
use prospect_core::features::{
    FeatureConfig, PolylineSelection, TargetConfig, best_mode_displacement, endpoint_on_kept_lanes,
    polylines, targets,
};
use prospect_data::dataset::{Dataset, Split};
use prospect_data::files::{InputKind, read_scenarios};
use std::path::PathBuf;

#[derive(Args)]
pub struct TargetsArgs {
    /// A dataset (its --split) or any scenario input.
    #[arg(long)]
    data: PathBuf,
    #[arg(long, default_value = "val", value_parser = ["train", "val", "test"])]
    split: String,
    /// The polyline cap whose coverage of the road ahead is measured (default: the
    /// default config's).
    #[arg(long)]
    max_polylines: Option<usize>,
    /// A model (a weights file, `FILE:MODE`, or a built-in predictor; repeatable)
    /// whose N candidates' probability on turning is scored beside the turn cues.
    #[arg(long = "model")]
    models: Vec<String>,
    #[command(flatten)]
    run: crate::run::RunArgs,
}

/// The parameter sets compared: (targets, [x_min, x_max, y_min, y_max], lane radius).
pub const PARAMETER_SETS: &[(usize, [f64; 4], f64)] = &[
    (250, [-60.0, 200.0, -100.0, 100.0], 200.0),
    (500, [-60.0, 200.0, -100.0, 100.0], 200.0),
    (1000, [-30.0, 120.0, -60.0, 60.0], 120.0),
    (1000, [-60.0, 200.0, -100.0, 100.0], 80.0),
    (1000, [-60.0, 200.0, -100.0, 100.0], 200.0),
    (1000, [-100.0, 300.0, -150.0, 150.0], 300.0),
    (2000, [-60.0, 200.0, -100.0, 100.0], 200.0),
    (4000, [-60.0, 200.0, -100.0, 100.0], 200.0),
];

fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((q * (sorted.len() - 1) as f64).round() as usize).min(sorted.len() - 1)]
}

pub fn run(args: TargetsArgs) -> Result<(), CliError> {
    // The features whose cap of polylines is measured: the default config's, at the given cap.
    let mut default = prospect_core::model::config::ModelConfig::default().features;
    match args.max_polylines {
        Some(0) => return Err(CliError::Usage("--max-polylines 0: the cap keeps at least one polyline".into())),
        Some(p) => default.max_polylines = p,
        None => {}
    }
    let scenarios = if InputKind::detect(&args.data)? == InputKind::Dataset {
        Dataset::open(&args.data)?
            .load(Split::parse(&args.split).expect("clap checked the value"))?
    } else {
        read_scenarios(&args.data)?
    };
    let mut table = Table::new([
        "set",
        "targets",
        "range",
        "lane r",
        "used",
        "BMD A mean",
        "median",
        "75%",
        "90%",
        "BMD B mean",
        "median",
        "75%",
        "90%",
    ]);
    let progress = bar(PARAMETER_SETS.len() as u64, "sets");
    for (i, &(count, range, lane_radius_m)) in PARAMETER_SETS.iter().enumerate() {
        progress.inc(1);
        let config = TargetConfig {
            count,
            range,
            lane_radius_m,
            ..TargetConfig::default()
        };
        let mut bmd = [Vec::new(), Vec::new()];
        let mut used = 0usize;
        for s in &scenarios {
            for (slot, &agent) in s.interactive_pair.iter().enumerate() {
                let t: Vec<[f32; 2]> = targets(s, agent, &config)?.iter().map(|t| t.point).collect();
                used += t.len();
                if let Some(d) = best_mode_displacement(s, agent, &t) {
                    bmd[slot].push(d);
                }
            }
        }
        let mut row = vec![
            format!("#{}", i + 1),
            count.to_string(),
            format!("[{}, {}, {}, {}]", range[0], range[1], range[2], range[3]),
            format!("{lane_radius_m}"),
            format!("{:.0}", used as f64 / (2 * scenarios.len().max(1)) as f64),
        ];
        for values in &mut bmd {
            values.sort_by(f64::total_cmp);
            let mean = values.iter().sum::<f64>() / values.len().max(1) as f64;
            row.extend(
                [
                    mean,
                    quantile(values, 0.5),
                    quantile(values, 0.75),
                    quantile(values, 0.9),
                ]
                .map(|v| format!("{v:.2}")),
            );
        }
        table.row(row);
    }
    progress.finish_and_clear();
    println!(
        "best-mode displacement (m) over {} scenarios of {}",
        scenarios.len(),
        args.data.display()
    );
    print!("{}", table.render());
    // What the map cap of the model's polylines leaves of the road ahead.
    let variants = [
        (PolylineSelection::Nearest, default.lane_spacing_m),
        (PolylineSelection::RouteFirst, default.lane_spacing_m),
        (PolylineSelection::RouteFirst, 2.0 * default.lane_spacing_m),
    ];
    for (selection, lane_spacing_m) in variants {
        let features = FeatureConfig {
            polyline_selection: selection,
            lane_spacing_m,
            ..default.clone()
        };
        let (mut covered, mut agents, mut objects) = (0usize, 0usize, 0usize);
        for s in &scenarios {
            for &agent in &s.interactive_pair {
                let kept = polylines(s, agent, &features)?;
                objects += kept.object_count();
                if let Some(on) = endpoint_on_kept_lanes(s, agent, &kept, 2.0) {
                    agents += 1;
                    covered += usize::from(on);
                }
            }
        }
        println!(
            "8 s endpoint within 2 m of a kept lane polyline ({} polylines, {selection:?}, lanes every {lane_spacing_m} m): {:.1}% of {agents} agents; {:.1} object polylines kept per agent",
            features.max_polylines,
            100.0 * covered as f64 / agents.max(1) as f64,
            objects as f64 / (2 * scenarios.len().max(1)) as f64
        );
    }
    print!("{}", own_lane_table(&scenarios)?.render());
    turn_cue_table(&scenarios, &args.models, &args.run)
}

/// [`crate::turn_cues`]' table: what tells a turn at the junction ahead from going
/// straight on through it.
fn turn_cue_table(scenarios: &[prospect_core::Scenario], models: &[String], run: &crate::run::RunArgs) -> Result<(), CliError> {
    use crate::turn_cues::{branch_table, candidate_branches, order_table, samples, speed_table, tables};
    let all = samples(scenarios)?;
    let mut masses = Vec::new();
    for spec in models {
        let records = crate::run::predict_model(spec, *run, scenarios)?;
        let by_id: std::collections::HashMap<&str, _> = records.iter().map(|r| (r.scenario_id.as_str(), r)).collect();
        let mass = all
            .iter()
            .map(|s| {
                let scenario = &scenarios[s.scenario];
                let record = by_id.get(scenario.scenario_id.as_str()).ok_or_else(|| {
                    prospect_core::metrics::eval::EvalError::MissingPrediction {
                        method: spec.clone(),
                        scenario_id: scenario.scenario_id.clone(),
                    }
                })?;
                candidate_branches(scenario, s, record)
            })
            .collect::<Result<Vec<_>, CliError>>()?;
        masses.push((spec.clone(), mass));
    }
    let [turns, sides, turnarounds] = tables(&all, &masses);
    // The turn's questions and the tables below ask about those that turn or go
    // straight on; the turnaround's about every sample.
    let keep: Vec<bool> = all.iter().map(|s| s.turns_or_goes_straight()).collect();
    let samples: Vec<_> = all.iter().zip(&keep).filter(|&(_, &k)| k).map(|(s, _)| s.clone()).collect();
    let masses: Vec<_> = masses
        .into_iter()
        .map(|(name, read)| (name, read.into_iter().zip(&keep).filter(|&(_, &k)| k).map(|(r, _)| r).collect::<Vec<_>>()))
        .collect();
    let turning = samples.iter().filter(|s| s.turns).count();
    println!(
        "a junction ahead on the own lane: {turning} agents turn at it, {} go straight on through it; what tells them apart:",
        samples.len() - turning
    );
    print!("{}", turns.render());
    println!("of those that turn, {} turn left: what tells the side:", samples.iter().filter(|s| s.left).count());
    print!("{}", sides.render());
    println!(
        "of the {} that turn, go straight on or stop on the way, {} turn around (their last second more than {} rad off their heading now): what tells a turnaround:",
        all.len(),
        all.iter().filter(|s| s.turns_around).count(),
        crate::turn_cues::TURNED_AROUND_RAD
    );
    print!("{}", turnarounds.render());
    if !masses.is_empty() {
        println!("each model's N candidates by branch (left, straight on, right by the last second):");
        print!("{}", branch_table(&samples, &masses).render());
        println!("… and by who of the pair gets first to where their futures meet (within {} m):", crate::turn_cues::Order::MEET_M);
        print!("{}", order_table(&samples, &masses).render());
    }
    println!("how fast they go through it (the model's columns: the most probable candidate's place along the truth's path against the junction lane's limit):");
    print!("{}", speed_table(&samples, &masses).render());
    Ok(())
}

/// How far the lane an agent is on tells where it goes, by what its future does
/// (`Motion`): the default config's targets on the lanes it can reach changing lanes
/// anywhere (the targets' reachable feature) and on those its own lane leads to, lane
/// changes only after the first junction; whether the truth's target (the one nearest
/// its endpoint) lies on each; and the own lane's share of the reachable targets. A
/// cue worth a feature puts the truth there far more often than that share.
fn own_lane_table(scenarios: &[prospect_core::Scenario]) -> Result<Table, CliError> {
    use prospect_core::features::lanes_ahead;
    use prospect_core::lanes::{LaneChanges, reachable_with};
    use prospect_core::model::input::{AgentInput, Motion, state_speed};
    let config = prospect_core::model::config::ModelConfig::default();
    let mut by_motion = [OwnLaneCounts::default(); Motion::ALL.len()];
    for s in scenarios {
        for &agent in &s.interactive_pair {
            let input = AgentInput::new(s, agent, &config)?;
            let Some(truth) = &input.truth else { continue };
            let lane_targets = targets(s, agent, &config.features.targets)?;
            let Some(truth_lane) = lane_targets.get(truth.label).map(|t| t.lane) else { continue };
            // The reachable lanes of the targets' feature, and the own lane's within
            // the same reach.
            let ahead = lanes_ahead(s, agent)?;
            let anywhere = &ahead.driven;
            let (origin, heading) = (input.frame.origin, input.frame.heading);
            let own = reachable_with(&s.map.lanes, origin, heading, ahead.reach_m, LaneChanges::AfterFirstJunction);
            let motion = Motion::of(state_speed(&input.state), truth);
            let class = &mut by_motion[Motion::ALL.iter().position(|&m| m == motion).expect("a class")];
            class.agents += 1;
            class.truth_reachable += usize::from(anywhere.contains_key(&truth_lane));
            class.truth_on_own += usize::from(own.contains_key(&truth_lane));
            let on = |lanes: &std::collections::HashMap<usize, f64>| lane_targets.iter().filter(|t| lanes.contains_key(&t.lane)).count();
            let reachable_targets = on(anywhere);
            if reachable_targets > 0 {
                class.own_share_sum += on(&own) as f64 / reachable_targets as f64;
                class.with_reachable_targets += 1;
            }
        }
    }
    let mut table = Table::new([
        "the future",
        "agents",
        "truth's target on a reachable lane",
        "truth's target on a lane the own lane leads to",
        "own lane's share of the reachable targets",
    ]);
    for (motion, class) in Motion::ALL.iter().zip(&by_motion) {
        let of = |k: usize| format!("{:.1}%", 100.0 * k as f64 / class.agents.max(1) as f64);
        table.row([
            motion.name().to_string(),
            class.agents.to_string(),
            of(class.truth_reachable),
            of(class.truth_on_own),
            format!("{:.1}%", 100.0 * class.own_share_sum / class.with_reachable_targets.max(1) as f64),
        ]);
    }
    println!("the agent's own lane (lane changes only after the first junction) against every reachable lane:");
    Ok(table)
}

/// One class of future's counts in [`own_lane_table`].
#[derive(Debug, Clone, Copy, Default)]
struct OwnLaneCounts {
    agents: usize,
    /// Agents whose truth's target lies on a reachable lane.
    truth_reachable: usize,
    /// Agents whose truth's target lies on a lane their own lane leads to.
    truth_on_own: usize,
    /// The own lane's share of the reachable targets, summed over the agents with any.
    own_share_sum: f64,
    with_reachable_targets: usize,
}
